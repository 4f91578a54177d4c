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

# the shipped models: two queues side by side on the two cores (1 torch thread each), ~6.5 h on
# this 2-core machine. chair s0.5 in six stages, each from the previous one's weights: (1) views
# from all azimuths, stopped part-way through the schedule; (2) the object's viewing envelope
# ([views] in its TOML); (3-4) half of the views rendered from close range; (5) 3000 more steps at
# peak rate 1e-3; (6) 6000 full views, 60% of them close-range. chair s1 the same in three stages.
# The other models start from a stage of chair s0.5 (--init-from; screen and keyboard: all but the
# output layer): on a CPU budget that saves most of the steps; their s1 and s0.25 models start from
# their own s0.5 runs. Queue 2 waits for the stages it needs.
# The exact commands that made the shipped models: two queues on the two cores
train-all:
    rm -f checkpoints/.chair_s0.5_stage*.done
    just train-q1 & just train-q2 & wait

train-q1:
    {{bin}}oovpipe train chair --s 0.5 --steps 4000 --stop-at 2250 --full-circle --threads 1 --out checkpoints/chair_s0.5_stage1.pt
    {{bin}}oovpipe train chair --s 0.5 --steps 2000 --threads 1 --init-from checkpoints/chair_s0.5_stage1.pt --out checkpoints/chair_s0.5_stage2.pt
    touch checkpoints/.chair_s0.5_stage2.done
    {{bin}}oovpipe train chair --s 0.5 --steps 1000 --close-fraction 0.5 --threads 1 --init-from checkpoints/chair_s0.5_stage2.pt --out checkpoints/chair_s0.5_stage3.pt
    {{bin}}oovpipe train chair --s 0.5 --steps 1000 --lr 1e-3 --close-fraction 0.5 --threads 1 --init-from checkpoints/chair_s0.5_stage3.pt --out checkpoints/chair_s0.5_stage4.pt
    touch checkpoints/.chair_s0.5_stage4.done
    {{bin}}oovpipe train chair --s 0.5 --steps 3000 --lr 1e-3 --close-fraction 0.5 --threads 1 --init-from checkpoints/chair_s0.5_stage4.pt --out checkpoints/chair_s0.5_stage5.pt
    {{bin}}oovpipe train chair --s 0.5 --steps 2500 --lr 1e-3 --full-views 6000 --close-fraction 0.6 --threads 1 --init-from checkpoints/chair_s0.5_stage5.pt --out checkpoints/chair_s0.5.pt
    {{bin}}oovpipe export checkpoints/chair_s0.5.pt models/chair_s0.5.onnx
    {{bin}}oovpipe train chair --s 1 --steps 3500 --stop-at 1750 --full-circle --threads 1 --out checkpoints/chair_s1_stage1.pt
    {{bin}}oovpipe train chair --s 1 --steps 1200 --threads 1 --init-from checkpoints/chair_s1_stage1.pt --out checkpoints/chair_s1_stage2.pt
    {{bin}}oovpipe train chair --s 1 --steps 1000 --close-fraction 0.5 --threads 1 --init-from checkpoints/chair_s1_stage2.pt --out checkpoints/chair_s1.pt
    {{bin}}oovpipe export checkpoints/chair_s1.pt models/chair_s1.onnx
    {{bin}}oovpipe train chair --s 0.33 --steps 600 --close-fraction 0.5 --threads 1 --init-from checkpoints/chair_s0.5_stage3.pt --out checkpoints/chair_s0.33_stage1.pt
    {{bin}}oovpipe train chair --s 0.33 --steps 1500 --lr 1e-3 --close-fraction 0.5 --threads 1 --init-from checkpoints/chair_s0.33_stage1.pt --out checkpoints/chair_s0.33_stage2.pt
    {{bin}}oovpipe train chair --s 0.33 --steps 1500 --lr 1e-3 --close-fraction 0.5 --threads 1 --init-from checkpoints/chair_s0.33_stage2.pt --out checkpoints/chair_s0.33.pt
    {{bin}}oovpipe export checkpoints/chair_s0.33.pt models/chair_s0.33.onnx
    {{bin}}oovpipe train chair --s 0.25 --steps 600 --close-fraction 0.5 --threads 1 --init-from checkpoints/chair_s0.5_stage3.pt --out checkpoints/chair_s0.25_stage1.pt
    {{bin}}oovpipe train chair --s 0.25 --steps 1500 --lr 1e-3 --close-fraction 0.5 --threads 1 --init-from checkpoints/chair_s0.25_stage1.pt --out checkpoints/chair_s0.25_stage2.pt
    {{bin}}oovpipe train chair --s 0.25 --steps 1200 --lr 1e-3 --close-fraction 0.5 --threads 1 --init-from checkpoints/chair_s0.25_stage2.pt --out checkpoints/chair_s0.25.pt
    {{bin}}oovpipe export checkpoints/chair_s0.25.pt models/chair_s0.25.onnx

train-q2:
    while [ ! -f checkpoints/.chair_s0.5_stage2.done ]; do sleep 30; done
    {{bin}}oovpipe train screen --s 0.5 --steps 800 --close-fraction 0.5 --threads 1 --init-from checkpoints/chair_s0.5_stage2.pt --out checkpoints/screen_s0.5_stage1.pt
    {{bin}}oovpipe train screen --s 0.5 --steps 600 --lr 1e-3 --close-fraction 0.5 --threads 1 --init-from checkpoints/screen_s0.5_stage1.pt --out checkpoints/screen_s0.5_stage2.pt
    {{bin}}oovpipe train screen --s 0.5 --steps 1000 --lr 1e-3 --close-fraction 0.5 --threads 1 --init-from checkpoints/screen_s0.5_stage2.pt --out checkpoints/screen_s0.5_stage3.pt
    {{bin}}oovpipe train screen --s 0.5 --steps 1500 --lr 5e-4 --close-fraction 0.5 --threads 1 --init-from checkpoints/screen_s0.5_stage3.pt --out checkpoints/screen_s0.5.pt
    {{bin}}oovpipe export checkpoints/screen_s0.5.pt models/screen_s0.5.onnx
    {{bin}}oovpipe train screen --s 1 --steps 1500 --lr 1e-3 --close-fraction 0.5 --threads 1 --init-from checkpoints/screen_s0.5_stage3.pt --out checkpoints/screen_s1.pt
    {{bin}}oovpipe export checkpoints/screen_s1.pt models/screen_s1.onnx
    {{bin}}oovpipe train screen --s 0.25 --steps 1500 --lr 1e-3 --close-fraction 0.5 --threads 1 --init-from checkpoints/screen_s0.5.pt --out checkpoints/screen_s0.25.pt
    {{bin}}oovpipe export checkpoints/screen_s0.25.pt models/screen_s0.25.onnx
    {{bin}}oovpipe train chair --s 0.5 --arch hourglass --steps 600 --close-fraction 0.5 --threads 1 --out checkpoints/chair_hourglass_s0.5_stage1.pt
    {{bin}}oovpipe train chair --s 0.5 --arch hourglass --steps 2000 --close-fraction 0.5 --threads 1 --init-from checkpoints/chair_hourglass_s0.5_stage1.pt --out checkpoints/chair_hourglass_s0.5.pt
    {{bin}}oovpipe export checkpoints/chair_hourglass_s0.5.pt models/chair_hourglass_s0.5.onnx
    while [ ! -f checkpoints/.chair_s0.5_stage4.done ]; do sleep 30; done
    {{bin}}oovpipe train keyboard --s 0.5 --steps 2000 --close-fraction 0.5 --threads 1 --init-from checkpoints/chair_s0.5_stage4.pt --out checkpoints/keyboard_s0.5_stage1.pt
    {{bin}}oovpipe train keyboard --s 0.5 --steps 800 --lr 1e-3 --close-fraction 0.5 --threads 1 --init-from checkpoints/keyboard_s0.5_stage1.pt --out checkpoints/keyboard_s0.5_stage2.pt
    {{bin}}oovpipe train keyboard --s 0.5 --steps 1500 --lr 5e-4 --close-fraction 0.5 --threads 1 --init-from checkpoints/keyboard_s0.5_stage2.pt --out checkpoints/keyboard_s0.5.pt
    {{bin}}oovpipe export checkpoints/keyboard_s0.5.pt models/keyboard_s0.5.onnx
    {{bin}}oovpipe train keyboard --s 1 --steps 1500 --lr 1e-3 --close-fraction 0.5 --threads 1 --init-from checkpoints/keyboard_s0.5_stage2.pt --out checkpoints/keyboard_s1.pt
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
