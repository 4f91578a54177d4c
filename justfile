# Everyday recipes. `just setup` once, then `just test`, `just demo`.
set shell := ["bash", "-cu"]

venv := ".venv"
bin := venv + "/bin/"

# a fresh venv with everything (torch from the CPU build 2.13.0)
setup:
    python3 -m venv {{venv}}
    {{bin}}pip install -q --upgrade pip
    {{bin}}pip install -q torch==2.13.0 -e '.[dev]'

test:
    {{bin}}pytest

lint:
    {{bin}}ruff check oovpipe tests benchmarks

# track the shipped chair recording and write chair-particle-s0.5.rrd
demo:
    {{bin}}oovpipe track recordings/chair.mcap

# the shipped recordings
recordings:
    {{bin}}oovpipe synth chair --out recordings/chair.mcap --trajectory approach --frames 300 --seed 1 --overwrite
    {{bin}}oovpipe synth screen --out recordings/screen.mcap --trajectory approach --frames 300 --seed 1 --overwrite
    {{bin}}oovpipe synth keyboard --out recordings/keyboard.mcap --trajectory approach --frames 300 --seed 0 --overwrite

# The shipped models: one `oovpipe train` command each, then `oovpipe export`, in two queues side
# by side on the two cores (1 torch thread each: here ~0.34 s per step each side by side, ~1.2x the
# steps per second of one 2-thread run at 0.20 s), in bf16 autocast (--precision auto picks it
# on this CPU). Chair s0.5 and s1 from scratch, 10000 steps over 6000 full views, 60% of them from
# close range (57 min each, side by side); the hourglass from scratch, 1800 steps (41 min); the
# chair s0.25 and s0.33 3000 steps (19-22 min) from chair s0.5's weights (--init-from). ~1 h 40 min
# in all. The screen and keyboard models come from the earlier, staged fp32 recipe: `just train-legacy`.
views := "--full-views 6000 --close-fraction 0.6 --threads 1"
tune := views + " --steps 3000 --lr 1e-3"

train-all:
    rm -f checkpoints/.*.done
    just train-q1 & just train-q2 & wait

train-q1:
    {{bin}}oovpipe train chair --s 0.5 --steps 10000 {{views}} --out checkpoints/chair_s0.5.pt
    {{bin}}oovpipe export checkpoints/chair_s0.5.pt models/chair_s0.5.onnx && touch checkpoints/.chair_s0.5.done
    {{bin}}oovpipe train chair --s 0.25 {{tune}} --init-from checkpoints/chair_s0.5.pt --out checkpoints/chair_s0.25.pt
    {{bin}}oovpipe export checkpoints/chair_s0.25.pt models/chair_s0.25.onnx
    {{bin}}oovpipe train chair --s 0.33 {{tune}} --init-from checkpoints/chair_s0.5.pt --out checkpoints/chair_s0.33.pt
    {{bin}}oovpipe export checkpoints/chair_s0.33.pt models/chair_s0.33.onnx

train-q2:
    {{bin}}oovpipe train chair --s 1 --steps 10000 {{views}} --out checkpoints/chair_s1.pt
    {{bin}}oovpipe export checkpoints/chair_s1.pt models/chair_s1.onnx
    {{bin}}oovpipe train chair --s 0.5 --arch hourglass --steps 1800 {{views}} --out checkpoints/chair_hourglass_s0.5.pt
    {{bin}}oovpipe export checkpoints/chair_hourglass_s0.5.pt models/chair_hourglass_s0.5.onnx

# The earlier recipe (fp32, one thread, ~4 h): each model in stages, each stage from the previous
# one's weights, the screen and keyboard from stages of an earlier chair s0.5 run (here under
# checkpoints/legacy/). Their one-command replacements (3000 steps from the new chair s0.5) came out
# worse this time (screen s0.5: in-view PCK@0.05 0.84 vs 0.89, tracking 35% vs 44-49% of frames;
# keyboard s0.5: 0.76 vs 0.84, 5-13% vs 27-28%).
train-legacy:
    {{bin}}oovpipe train chair --s 0.5 --steps 4000 --stop-at 2250 --full-circle --threads 1 --precision fp32 --out checkpoints/legacy/chair_s0.5_stage1.pt
    {{bin}}oovpipe train chair --s 0.5 --steps 2000 --threads 1 --precision fp32 --init-from checkpoints/legacy/chair_s0.5_stage1.pt --out checkpoints/legacy/chair_s0.5_stage2.pt
    {{bin}}oovpipe train chair --s 0.5 --steps 1000 --close-fraction 0.5 --threads 1 --precision fp32 --init-from checkpoints/legacy/chair_s0.5_stage2.pt --out checkpoints/legacy/chair_s0.5_stage3.pt
    {{bin}}oovpipe train chair --s 0.5 --steps 1000 --lr 1e-3 --close-fraction 0.5 --threads 1 --precision fp32 --init-from checkpoints/legacy/chair_s0.5_stage3.pt --out checkpoints/legacy/chair_s0.5_stage4.pt
    {{bin}}oovpipe train screen --s 0.5 --steps 800 --close-fraction 0.5 --threads 1 --precision fp32 --init-from checkpoints/legacy/chair_s0.5_stage2.pt --out checkpoints/legacy/screen_s0.5_stage1.pt
    {{bin}}oovpipe train screen --s 0.5 --steps 600 --lr 1e-3 --close-fraction 0.5 --threads 1 --precision fp32 --init-from checkpoints/legacy/screen_s0.5_stage1.pt --out checkpoints/legacy/screen_s0.5_stage2.pt
    {{bin}}oovpipe train screen --s 0.5 --steps 1000 --lr 1e-3 --close-fraction 0.5 --threads 1 --precision fp32 --init-from checkpoints/legacy/screen_s0.5_stage2.pt --out checkpoints/legacy/screen_s0.5_stage3.pt
    {{bin}}oovpipe train screen --s 0.5 --steps 1500 --lr 5e-4 --close-fraction 0.5 --threads 1 --precision fp32 --init-from checkpoints/legacy/screen_s0.5_stage3.pt --out checkpoints/legacy/screen_s0.5.pt
    {{bin}}oovpipe export checkpoints/legacy/screen_s0.5.pt models/screen_s0.5.onnx
    {{bin}}oovpipe train screen --s 1 --steps 1500 --lr 1e-3 --close-fraction 0.5 --threads 1 --precision fp32 --init-from checkpoints/legacy/screen_s0.5_stage3.pt --out checkpoints/legacy/screen_s1.pt
    {{bin}}oovpipe export checkpoints/legacy/screen_s1.pt models/screen_s1.onnx
    {{bin}}oovpipe train screen --s 0.25 --steps 1500 --lr 1e-3 --close-fraction 0.5 --threads 1 --precision fp32 --init-from checkpoints/legacy/screen_s0.5.pt --out checkpoints/legacy/screen_s0.25.pt
    {{bin}}oovpipe export checkpoints/legacy/screen_s0.25.pt models/screen_s0.25.onnx
    {{bin}}oovpipe train keyboard --s 0.5 --steps 2000 --close-fraction 0.5 --threads 1 --precision fp32 --init-from checkpoints/legacy/chair_s0.5_stage4.pt --out checkpoints/legacy/keyboard_s0.5_stage1.pt
    {{bin}}oovpipe train keyboard --s 0.5 --steps 800 --lr 1e-3 --close-fraction 0.5 --threads 1 --precision fp32 --init-from checkpoints/legacy/keyboard_s0.5_stage1.pt --out checkpoints/legacy/keyboard_s0.5_stage2.pt
    {{bin}}oovpipe train keyboard --s 0.5 --steps 1500 --lr 5e-4 --close-fraction 0.5 --threads 1 --precision fp32 --init-from checkpoints/legacy/keyboard_s0.5_stage2.pt --out checkpoints/legacy/keyboard_s0.5.pt
    {{bin}}oovpipe export checkpoints/legacy/keyboard_s0.5.pt models/keyboard_s0.5.onnx
    {{bin}}oovpipe train keyboard --s 1 --steps 1500 --lr 1e-3 --close-fraction 0.5 --threads 1 --precision fp32 --init-from checkpoints/legacy/keyboard_s0.5_stage2.pt --out checkpoints/legacy/keyboard_s1.pt
    {{bin}}oovpipe export checkpoints/legacy/keyboard_s1.pt models/keyboard_s1.onnx

# the figures in the notes: keypoint accuracy of every model, tracking on every recording, compare
eval-all:
    for m in s0.5 s1 s0.33 s0.25 hourglass_s0.5; do [ -f models/chair_$m.onnx ] && {{bin}}oovpipe evaluate-heatmaps $m --views 500 --json runs/eval-chair_$m.json || true; done
    for o in screen keyboard; do for m in s0.5 s1 s0.25; do [ -f models/${o}_$m.onnx ] && {{bin}}oovpipe evaluate-heatmaps $m --object $o --views 500 --json runs/eval-${o}_$m.json || true; done; done
    for o in chair screen keyboard; do {{bin}}oovpipe evaluate-heatmaps s0.5 --recording recordings/$o.mcap --json runs/eval-rec-$o-s0.5.json || true; done
    for o in chair screen keyboard; do {{bin}}oovpipe track recordings/$o.mcap --summary-json runs/track-$o-s0.5.json || true; done
    for o in chair screen keyboard; do for m in s1 s0.25; do [ -f models/${o}_$m.onnx ] && {{bin}}oovpipe track recordings/$o.mcap --model $m --summary-json runs/track-$o-$m.json || true; done; done
    for o in chair screen keyboard; do for m in s1 s0.5 s0.25; do {{bin}}oovpipe track recordings/$o.mcap --oracle --model $m --no-log --summary-json runs/track-$o-oracle-$m.json; done; done
    for t in particle optimise pnp; do {{bin}}oovpipe track recordings/chair.mcap --oracle --tracker $t --no-log --summary-json runs/track-chair-oracle-$t.json; done
    {{bin}}oovpipe compare s1 s0.5 s0.33 s0.25 hourglass_s0.5

# render the Rerun viewer headless (software Vulkan) to a PNG, as a user would see track's output
# of a short run: the headless viewer takes its picture before a larger file has loaded (300 frames:
# empty views; 40: no 2D overlays; 20: everything)
screenshot rrd="runs/screenshot.rrd" png="runs/screenshot.png" frames="20":
    command -v apt-get >/dev/null && (dpkg -s mesa-vulkan-drivers >/dev/null 2>&1 || (apt-get update -qq && apt-get install -y -qq mesa-vulkan-drivers))
    [ "{{rrd}}" != "runs/screenshot.rrd" ] || {{bin}}oovpipe track recordings/chair.mcap --max-frames {{frames}} --rrd {{rrd}} > /dev/null
    XDG_RUNTIME_DIR=/tmp {{bin}}rerun {{rrd}} --headless --window-size 1600x900 --screenshot-to {{png}}
    @echo "wrote {{png}}"

bench:
    {{bin}}python benchmarks/render.py
    {{bin}}python benchmarks/inference.py
    {{bin}}python benchmarks/track.py
    {{bin}}python benchmarks/train_step.py
