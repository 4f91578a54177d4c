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
# by side on the two cores (1 torch thread each: on this 2-core Xeon two 1-thread runs train ~1.5x
# more steps per second in all than one 2-thread run), bf16 autocast (--precision auto picks it on
# this CPU). Chair s0.5 and s1 from scratch, 10000 steps over 6000 full views, 60% of them from close
# range (~60 min each, side by side); every other model 3000 steps (~18 min) from the weights of
# chair s0.5 (--init-from; screen and keyboard: all but the output layer) or of its object's s0.5.
# Queue 2 waits for the checkpoints it starts from. ~2 h 40 min in all.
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
    {{bin}}oovpipe train screen --s 0.5 {{tune}} --init-from checkpoints/chair_s0.5.pt --out checkpoints/screen_s0.5.pt
    {{bin}}oovpipe export checkpoints/screen_s0.5.pt models/screen_s0.5.onnx
    {{bin}}oovpipe train screen --s 0.25 {{tune}} --init-from checkpoints/screen_s0.5.pt --out checkpoints/screen_s0.25.pt
    {{bin}}oovpipe export checkpoints/screen_s0.25.pt models/screen_s0.25.onnx
    {{bin}}oovpipe train screen --s 1 {{tune}} --init-from checkpoints/screen_s0.5.pt --out checkpoints/screen_s1.pt
    {{bin}}oovpipe export checkpoints/screen_s1.pt models/screen_s1.onnx
    {{bin}}oovpipe train chair --s 0.33 {{tune}} --init-from checkpoints/chair_s0.5.pt --out checkpoints/chair_s0.33.pt
    {{bin}}oovpipe export checkpoints/chair_s0.33.pt models/chair_s0.33.onnx

train-q2:
    {{bin}}oovpipe train chair --s 1 --steps 10000 {{views}} --out checkpoints/chair_s1.pt
    {{bin}}oovpipe export checkpoints/chair_s1.pt models/chair_s1.onnx
    {{bin}}oovpipe train chair --s 0.5 --arch hourglass --steps 2500 {{views}} --out checkpoints/chair_hourglass_s0.5.pt
    {{bin}}oovpipe export checkpoints/chair_hourglass_s0.5.pt models/chair_hourglass_s0.5.onnx
    while [ ! -f checkpoints/.chair_s0.5.done ]; do sleep 30; done
    {{bin}}oovpipe train keyboard --s 0.5 {{tune}} --init-from checkpoints/chair_s0.5.pt --out checkpoints/keyboard_s0.5.pt
    {{bin}}oovpipe export checkpoints/keyboard_s0.5.pt models/keyboard_s0.5.onnx
    {{bin}}oovpipe train keyboard --s 1 {{tune}} --init-from checkpoints/keyboard_s0.5.pt --out checkpoints/keyboard_s1.pt
    {{bin}}oovpipe export checkpoints/keyboard_s1.pt models/keyboard_s1.onnx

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
