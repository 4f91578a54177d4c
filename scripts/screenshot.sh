#!/usr/bin/env bash
# A picture of the Rerun viewer showing a run of the shipped chair recording, for the README.
#
#   scripts/screenshot.sh [PNG] [FRAMES] [RRD]      (from the repository root; `just screenshot`)
#
# 1. installs what it needs beyond pip (Debian): Xvfb, Mesa's software Vulkan (lavapipe),
#    ImageMagick;
# 2. tracks FRAMES frames of recordings/chair.mcap into RRD (skipped when RRD is given and exists);
# 3. opens RRD in Rerun's native viewer on a virtual screen (Xvfb) with wgpu on lavapipe, and lets
#    the viewer write its own screenshot (--screenshot-to) once it has loaded and drawn the data;
# 4. shrinks it to PNG (1280 px wide, 256 colours, about 90 KB).
# Xvfb and the viewer are stopped on exit, whatever happens.
#
# --screenshot-to takes its picture a fixed while after start, not when the data has arrived: the
# 150 frames (4 MB) are in by then here (2 shared cores), 300 (8.6 MB) are not (loading dots, no
# heatmaps). For a larger run, rerun.experimental.ViewerClient can poll get_state().loading until
# it is empty and then save_screenshot(): complete at 300 frames, but at 1 px per point and with
# the viewer's "Software rasterizer" / "Docker" warnings in its top bar.
#
# What did not work here (rerun 0.41, Mesa 22.3 on Debian 12): `rerun --headless --screenshot-to`
# (egui_kittest: "PollError: The requested Wait timed out" on lavapipe, and it never exits);
# WGPU_BACKEND=gl on llvmpipe ("Adapter does not support drawing to texture format R32Float");
# grabbing the Xvfb screen with `import -window root` (black: lavapipe's frames never reach it).
set -euo pipefail

png=${1:-docs/viewer.png}
frames=${2:-150}
rrd=${3:-runs/screenshot.rrd}
bin=${BIN:-.venv/bin/}
window=1280x720          # points, and pixels on the screen; the viewer's screenshot is at 2 px per point
width=1280               # the PNG's width

need=()
command -v Xvfb >/dev/null || need+=(xvfb)
command -v convert >/dev/null || need+=(imagemagick)
dpkg -s mesa-vulkan-drivers >/dev/null 2>&1 || need+=(mesa-vulkan-drivers libvulkan1)
if ((${#need[@]})); then
    echo "installing ${need[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
fi

if [[ $# -lt 3 || ! -f $rrd ]]; then
    mkdir -p "$(dirname "$rrd")"
    echo "tracking $frames frames of recordings/chair.mcap -> $rrd"
    "${bin}oovpipe" track recordings/chair.mcap --rrd "$rrd" --max-frames "$frames" >/dev/null
fi

tmp=$(mktemp -d)
pids=()
cleanup() {
    for pid in "${pids[@]}"; do kill -- "-$pid" 2>/dev/null || true; done
    for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null || true; done
    rm -rf "$tmp"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# a virtual screen wider than twice the window, so that its pointer, which stays at the centre
# (xdotool could not move it), is not over the window at (0, 0): there it would open a hover
# tooltip; -displayfd picks a free display number
setsid Xvfb -displayfd 3 -screen 0 2800x800x24 -nolisten tcp 3>"$tmp/display" 2>"$tmp/xvfb.log" &
pids+=($!)
for _ in $(seq 50); do [[ -s $tmp/display ]] && break; sleep 0.1; done
[[ -s $tmp/display ]] || { cat "$tmp/xvfb.log" >&2; echo "Xvfb did not start" >&2; exit 1; }
export DISPLAY=:$(cat "$tmp/display")

# its own process group (the `rerun` script starts the viewer binary as its child), its own
# port (not the 9876 of a viewer the user has open), and no runtime dir warnings
echo "rendering $rrd in the Rerun viewer on $DISPLAY (lavapipe)"
XDG_RUNTIME_DIR=$tmp WGPU_BACKEND=vulkan setsid "${bin}rerun" "$rrd" --port 9891 \
    --window-size "$window" --screenshot-to "$tmp/full.png" >"$tmp/viewer.log" 2>&1 &
viewer=$!
pids+=($viewer)
deadline=$((SECONDS + 180))
# the viewer quits by itself once it has written the screenshot
while kill -0 "$viewer" 2>/dev/null && ((SECONDS < deadline)); do sleep 1; done
if [[ ! -s $tmp/full.png ]]; then
    grep -E 'WARN|ERROR' "$tmp/viewer.log" | tail -n 20 >&2 || true
    echo "the viewer wrote no screenshot" >&2
    exit 1
fi

mkdir -p "$(dirname "$png")"
# 256 colours without dithering: looks the same as full colour at a quarter of its size
convert "$tmp/full.png" -resize "${width}x" -strip -dither None -colors 256 \
    -define png:compression-level=9 "PNG8:$png"
echo "wrote $png ($(identify -format '%wx%h' "$png"), $(($(stat -c %s "$png") / 1024)) KB)"
