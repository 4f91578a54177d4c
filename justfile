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
    {{bin}}ruff check oovpipe tests benchmarks scripts

# track the shipped chair recording and write runs/chair-particle-s0.5+s1.rrd
demo:
    {{bin}}oovpipe track recordings/chair.mcap

# the shipped recordings
recordings:
    {{bin}}oovpipe synth chair --out recordings/chair.mcap --trajectory approach --frames 300 --seed 1 --overwrite
    {{bin}}oovpipe synth screen --out recordings/screen.mcap --trajectory approach --frames 300 --seed 1 --overwrite
    {{bin}}oovpipe synth keyboard --out recordings/keyboard.mcap --trajectory approach --frames 300 --seed 0 --overwrite
    {{bin}}oovpipe synth chessboard --out recordings/chessboard.mcap --trajectory approach --frames 300 --seed 1 --closest 0.2 --overwrite

# The shipped models: one `oovpipe train` command each, then `oovpipe export`, in queues of two
# side by side on the two cores (1 torch thread each), over 6000 cached full views, 60% of them
# from close range. --precision auto picks bf16 autocast where the CPU has AVX512-BF16 / AMX, fp32
# elsewhere. `just train-all` runs all four queues, two at a time, with the chair s0.5 before them
# and the keyboard's last stages after them, each alone. Each model's metadata says the steps and
# time of every run behind it (provenance); the figures of the runs are in docs/experiments.md.
views := "--full-views 6000 --close-fraction 0.6 --threads 1"
tune := views + " --steps 3000 --lr 1e-3"
views3 := "--full-views 6000 --close-fraction 0.3 --threads 1"

train-all:
    rm -f checkpoints/.*.done
    just train-chair-s05
    just train-q1 & just train-q2 & wait
    just train-q3 & just train-q4 & wait
    just train-keyboard

# chair s0.5 in three runs of the same recipe: 10000 steps from scratch alone on both cores, then
# 6000 more at lr 1e-3 twice (the last on 1 thread)
train-chair-s05:
    {{bin}}oovpipe train chair --s 0.5 --steps 10000 --full-views 6000 --close-fraction 0.6 --threads 2 --out checkpoints/chair_s0.5_10k.pt
    {{bin}}oovpipe train chair --s 0.5 --steps 6000 --lr 1e-3 --full-views 6000 --close-fraction 0.6 --threads 2 --init-from checkpoints/chair_s0.5_10k.pt --out checkpoints/chair_s0.5_16k.pt
    {{bin}}oovpipe train chair --s 0.5 --steps 6000 --lr 1e-3 --full-views 6000 --close-fraction 0.6 --threads 1 --init-from checkpoints/chair_s0.5_16k.pt --out checkpoints/chair_s0.5.pt
    {{bin}}oovpipe export checkpoints/chair_s0.5.pt models/chair_s0.5.onnx --recipe train-chair-s05 && touch checkpoints/.chair_s0.5.done

train-q1:
    {{bin}}oovpipe train chair --s 0.25 {{tune}} --init-from checkpoints/chair_s0.5.pt --out checkpoints/chair_s0.25.pt
    {{bin}}oovpipe export checkpoints/chair_s0.25.pt models/chair_s0.25.onnx --recipe train-q1
    {{bin}}oovpipe train chair --s 0.33 {{tune}} --init-from checkpoints/chair_s0.5.pt --out checkpoints/chair_s0.33.pt
    {{bin}}oovpipe export checkpoints/chair_s0.33.pt models/chair_s0.33.onnx --recipe train-q1

train-q2:
    {{bin}}oovpipe train chair --s 1 --steps 7000 {{views}} --out checkpoints/chair_s1.pt
    {{bin}}oovpipe export checkpoints/chair_s1.pt models/chair_s1.onnx --recipe train-q2
    {{bin}}oovpipe train chair --s 0.5 --arch hourglass --steps 1800 {{views}} --out checkpoints/chair_hourglass_s0.5.pt
    {{bin}}oovpipe export checkpoints/chair_hourglass_s0.5.pt models/chair_hourglass_s0.5.onnx --recipe train-q2

# screen: close fraction 0.3 (more views of the whole screen than 0.6)
train-q3:
    {{bin}}oovpipe train screen --s 0.5 --steps 6000 {{views3}} --out checkpoints/screen_s0.5.pt
    {{bin}}oovpipe export checkpoints/screen_s0.5.pt models/screen_s0.5.onnx --recipe train-q3
    {{bin}}oovpipe train screen --s 0.25 --steps 2500 --lr 1e-3 {{views3}} --init-from checkpoints/screen_s0.5.pt --out checkpoints/screen_s0.25.pt
    {{bin}}oovpipe export checkpoints/screen_s0.25.pt models/screen_s0.25.onnx --recipe train-q3
    {{bin}}oovpipe train screen --s 1 --steps 2000 --lr 1e-3 {{views3}} --init-from checkpoints/screen_s0.5.pt --out checkpoints/screen_s1.pt
    {{bin}}oovpipe export checkpoints/screen_s1.pt models/screen_s1.onnx --recipe train-q3

# keyboard (9 points): s0.5's first 6000 steps from scratch, and the first two stages of its s1
# (both finished by train-keyboard): the s1 model of its 4 corners (recipes/keyboard_corners.toml),
# from which the keyboard's s1 tracks the keyboard recordings better than from the 9-point s0.5
train-q4:
    {{bin}}oovpipe train keyboard --s 0.5 --steps 6000 {{views}} --out checkpoints/keyboard_s0.5_6k.pt
    {{bin}}oovpipe train recipes/keyboard_corners.toml --s 0.5 --steps 6000 {{views}} --out checkpoints/keyboard_corners_s0.5.pt
    {{bin}}oovpipe train recipes/keyboard_corners.toml --s 1 --steps 2000 --lr 1e-3 {{views}} --init-from checkpoints/keyboard_corners_s0.5.pt --out checkpoints/keyboard_corners_s1.pt

# the keyboard's last stages after train-q4: s0.5 another 6000 steps from its first 6000, s1 6000
# steps from its corners' s1, then 5000 more on 1 thread
train-keyboard:
    {{bin}}oovpipe train keyboard --s 0.5 --steps 6000 --lr 1e-3 --full-views 6000 --close-fraction 0.6 --threads 2 --init-from checkpoints/keyboard_s0.5_6k.pt --out checkpoints/keyboard_s0.5.pt
    {{bin}}oovpipe export checkpoints/keyboard_s0.5.pt models/keyboard_s0.5.onnx --recipe train-keyboard
    {{bin}}oovpipe train keyboard --s 1 --steps 6000 --lr 1e-3 --full-views 6000 --close-fraction 0.6 --threads 2 --init-from checkpoints/keyboard_corners_s1.pt --out checkpoints/keyboard_s1_6k.pt
    {{bin}}oovpipe train keyboard --s 1 --steps 5000 --lr 1e-3 --full-views 6000 --close-fraction 0.6 --threads 1 --init-from checkpoints/keyboard_s1_6k.pt --out checkpoints/keyboard_s1.pt
    {{bin}}oovpipe export checkpoints/keyboard_s1.pt models/keyboard_s1.onnx --recipe train-keyboard

# the screen and keyboard s0.5 another 3000 steps from the files shipped before (at commit 6911dfb;
# --init-from reads a ReNet .onnx when its checkpoint is gone), at close fraction 0.6, side by side
# on 1 thread each
train-s05-more:
    mkdir -p checkpoints/before && for o in screen keyboard; do git show 6911dfb:models/${o}_s0.5.onnx > checkpoints/before/${o}_s0.5.onnx; done
    for o in screen keyboard; do {{bin}}oovpipe train $o --s 0.5 --steps 3000 --lr 1e-3 --full-views 6000 --close-fraction 0.6 --threads 1 --init-from checkpoints/before/${o}_s0.5.onnx --out checkpoints/${o}_s0.5_more.pt & done; wait
    for o in screen keyboard; do {{bin}}oovpipe export checkpoints/${o}_s0.5_more.pt models/${o}_s0.5.onnx --recipe train-s05-more; done

# the chair's s0.5 trained on from its file shipped before, on new views (seed 1) with more of
# them close and the close band reaching out to 1.3 diameters (the recordings' approach frames
# between the close-ups and the full views)
train-s05-wide:
    mkdir -p checkpoints/before && git show 2d1bd17:models/chair_s0.5.onnx > checkpoints/before/chair_s0.5.onnx
    {{bin}}oovpipe train chair --s 0.5 --steps 3000 --lr 1e-3 --full-views 6000 --close-fraction 0.7 --close-distance 0.45 1.3 --seed 1 --threads 1 --init-from checkpoints/before/chair_s0.5.onnx --out checkpoints/chair_s0.5_wide.pt
    {{bin}}oovpipe export checkpoints/chair_s0.5_wide.pt models/chair_s0.5.onnx --recipe train-s05-wide

# the figures in the notes: keypoint accuracy of every model, tracking on every recording, compare
eval-all:
    for m in s0.5 s1 s0.33 s0.25 hourglass_s0.5; do [ -f models/chair_$m.onnx ] && {{bin}}oovpipe evaluate-heatmaps $m --views 500 --json runs/eval-chair_$m.json || true; done
    for o in screen keyboard; do for m in s0.5 s1 s0.25; do [ -f models/${o}_$m.onnx ] && {{bin}}oovpipe evaluate-heatmaps $m --object $o --views 500 --json runs/eval-${o}_$m.json || true; done; done
    for o in chair screen keyboard; do {{bin}}oovpipe evaluate-heatmaps s0.5 --recording recordings/$o.mcap --json runs/eval-rec-$o-s0.5.json || true; done
    for o in chair screen keyboard; do {{bin}}oovpipe track recordings/$o.mcap --summary-json runs/track-$o-default.json || true; done
    for o in chair screen keyboard; do for m in s1 s0.25; do [ -f models/${o}_$m.onnx ] && {{bin}}oovpipe track recordings/$o.mcap --model $m --summary-json runs/track-$o-$m.json || true; done; done
    for o in chair screen keyboard; do {{bin}}oovpipe track recordings/$o.mcap --in-view-model none --summary-json runs/track-$o-s0.5-alone.json; done
    for o in chair screen keyboard; do for m in s1 s0.5 s0.25; do {{bin}}oovpipe track recordings/$o.mcap --oracle --model $m --no-log --summary-json runs/track-$o-oracle-$m.json; done; done
    for t in particle optimise pnp; do {{bin}}oovpipe track recordings/chair.mcap --oracle --tracker $t --no-log --summary-json runs/track-chair-oracle-$t.json; done
    {{bin}}oovpipe compare s1 s0.5 s0.33 s0.25 hourglass_s0.5

# Tracks the chair recording's first 150 frames and opens the run in the native viewer on a
# virtual screen (Xvfb, Mesa's software Vulkan; apt-get installs them when missing): see
# scripts/screenshot.sh.
# the README's picture of the Rerun viewer (docs/viewer.png)
screenshot png="docs/viewer.png" frames="150":
    BIN={{bin}} scripts/screenshot.sh {{png}} {{frames}}

# a fleet of the shipped recordings (twice) in one process, with --workers 2 and on a local Ray
bench-fleet:
    {{bin}}python benchmarks/fleet.py

bench:
    {{bin}}python benchmarks/render.py
    {{bin}}python benchmarks/inference.py
    {{bin}}python benchmarks/track.py
    {{bin}}python benchmarks/pose_stage.py
    {{bin}}python benchmarks/train_step.py

# the pose stage against another checkout's (e.g. `git worktree add /tmp/before COMMIT`), pass for pass in one process
bench-pose-against dir:
    {{bin}}python benchmarks/pose_stage.py --against {{dir}}
    {{bin}}python benchmarks/pose_stage.py --against {{dir}} --no-refine

# (compare --photos --polish, the photos as one recording, and a zoom into each photo tracked by default)
# the chessboard's real-photo figures as JSON, from photos that are not in the repository
bench-real-photos photos calib:
    {{bin}}python benchmarks/real_photos.py --photos {{photos}} --calib {{calib}} --models s0.5 --zooms 13

# chessboard (9 points, a planar printed target): s0.5 and s1 from scratch side by side on the 2
# cores, on synthetic renders only, with a real camera's look on every sample (--camera-look)
chess := "--full-views 6000 --close-fraction 0.5 --threads 1 --camera-look --val-every 500"

train-chessboard:
    {{bin}}oovpipe train chessboard --s 0.5 --steps 7000 {{chess}} --out checkpoints/chessboard_s0.5.pt --picture runs/chessboard-batch.png
    {{bin}}oovpipe export checkpoints/chessboard_s0.5.pt models/chessboard_s0.5.onnx --recipe train-chessboard

train-chessboard-s1:
    {{bin}}oovpipe train chessboard --s 1 --steps 6000 {{chess}} --out checkpoints/chessboard_s1.pt
    {{bin}}oovpipe export checkpoints/chessboard_s1.pt models/chessboard_s1.onnx --recipe train-chessboard-s1

# the paper's way (it trained on ~250 labelled webcam photos): fine-tune the synthetic chessboard s0.5
# on photos labelled by `oovpipe label DIR --calib CAL --out L.json --split 0.8` (L-train.json: 80% of
# the photos), then compare it with the synthetic-only model on the held-out 20% (L-test.json).
# Not shipped: the shipped models stay synthetic-only.
finetune-chessboard labels calib:
    {{bin}}oovpipe train chessboard --s 0.5 --data {{labels}}-train.json --init-from checkpoints/chessboard_s0.5.pt --steps 1500 --lr 5e-4 --full-views 6000 --threads 1 --camera-look --val-every 500 --out checkpoints/chessboard_s0.5_photos.pt
    {{bin}}oovpipe export checkpoints/chessboard_s0.5_photos.pt runs/chessboard_s0.5_photos.onnx --recipe finetune-chessboard
    {{bin}}oovpipe compare s0.5 runs/chessboard_s0.5_photos.onnx --object chessboard --photos {{labels}}-test.json --calib {{calib}} --views 350 --polish --no-references --out runs/compare-chessboard-heldout-photos

# Issue 29 item 8: what made the cube's networks transfer, applied to the chessboard's s0.5 and
# measured from its peaks alone on held-out photos (not shipped: the photos have no licence).
# (a) the board's look baked from the training photos, then renders of it; (b) the photos
# themselves; each 2000 / 1500 steps on from the shipped s0.5; then compare without the polish.
chessboard-transfer photos calib:
    mkdir -p runs/chess/train-photos
    {{bin}}oovpipe label {{photos}} --calib {{calib}} --out runs/chess/labels.json --split 0.8
    {{bin}}python -c "import json, os; [os.path.lexists(d := 'runs/chess/train-photos/' + os.path.basename(i['file_name'])) or os.symlink(i['file_name'], d) for i in json.load(open('runs/chess/labels-train.json'))['images']]"
    {{bin}}oovpipe record --images runs/chess/train-photos --calib {{calib}} --object chessboard --ground-truth --out runs/chess/train-photos.mcap
    {{bin}}oovpipe texture chessboard runs/chess/train-photos.mcap --out runs/chess/tex
    {{bin}}oovpipe train runs/chess/tex/chessboard.toml --s 0.5 --init-from models/chessboard_s0.5.onnx --steps 2000 --lr 5e-4 --full-views 3000 --close-fraction 0.5 --camera-look --threads 1 --val-every 500 --out checkpoints/chess/s0.5_baked.pt
    {{bin}}oovpipe export checkpoints/chess/s0.5_baked.pt runs/chess/s0.5_baked.onnx --recipe chessboard-transfer
    {{bin}}oovpipe train chessboard --s 0.5 --data runs/chess/labels-train.json --init-from models/chessboard_s0.5.onnx --steps 1500 --lr 5e-4 --threads 1 --camera-look --val-every 500 --out checkpoints/chess/s0.5_photos.pt
    {{bin}}oovpipe export checkpoints/chess/s0.5_photos.pt runs/chess/s0.5_photos.onnx --recipe chessboard-transfer
    {{bin}}oovpipe compare s0.5 runs/chess/s0.5_baked.onnx runs/chess/s0.5_photos.onnx --object chessboard --photos runs/chess/labels-test.json --calib {{calib}} --views 350 --threads 1 --out runs/compare-chess-transfer

# Issue 37: the chessboard's s0.5 by leave-photos-out with the ImageNet-pretrained encoder: trained on
# the labels of 10 photos alone (chessboard-transfer's split: test 02 09 12), 1000 + 1500 + 2000 steps,
# measured on the other 3 after each (not shipped: the photos have no licence)
chessboard-leave-out photos calib:
    test -f runs/chess/labels-train.json || {{bin}}oovpipe label {{photos}} --calib {{calib}} --out runs/chess/labels.json --split 0.8
    {{bin}}oovpipe train chessboard --s 0.5 --arch effnet-lite0 --data runs/chess/labels-train.json --val-data runs/chess/labels-test.json --steps 1000 --lr 1e-3 --camera-look --threads 1 --val-every 250 --out checkpoints/chess/effnet_s0.5_photos.pt
    {{bin}}oovpipe train chessboard --s 0.5 --arch effnet-lite0 --data runs/chess/labels-train.json --val-data runs/chess/labels-test.json --steps 1500 --lr 5e-4 --camera-look --threads 1 --val-every 500 --init-from checkpoints/chess/effnet_s0.5_photos.pt --out checkpoints/chess/effnet_s0.5_photos2.pt
    {{bin}}oovpipe train chessboard --s 0.5 --arch effnet-lite0 --data runs/chess/labels-train.json --val-data runs/chess/labels-test.json --steps 2000 --lr 5e-4 --camera-look --threads 1 --val-every 500 --init-from checkpoints/chess/effnet_s0.5_photos2.pt --out checkpoints/chess/effnet_s0.5_photos3.pt
    for k in "" 2 3; do {{bin}}oovpipe export checkpoints/chess/effnet_s0.5_photos$k.pt runs/chess/effnet_s0.5_photos$k.onnx --recipe chessboard-leave-out; done
    {{bin}}oovpipe compare s0.5 runs/chess/effnet_s0.5_photos.onnx runs/chess/effnet_s0.5_photos2.onnx runs/chess/effnet_s0.5_photos3.onnx --object chessboard --photos runs/chess/labels-test.json --calib {{calib}} --views 350 --threads 1 --out runs/compare-chess-leaveout3
    # a second fold, the same three runs fixed beforehand (label --split 0.8 --seed 1: test photos 04 07 12)
    bash scripts/chess_fold.sh {{photos}} {{calib}} 1
    # the three folds again with perspective warps of the board's photos (planar: exact labels; --perspective 0.3 fixed beforehand)
    for k in 0 1 2; do OOVPIPE_THREADS=1 bash scripts/chess_fold.sh {{photos}} {{calib}} $k persp --perspective 0.3; done
    # a fourth run (2000 steps more) for each fold, added after their 4500-step figures were seen
    for k in 0 1 2; do {{bin}}oovpipe train chessboard --s 0.5 --arch effnet-lite0 --data runs/chess/fold$k/labels-train.json --val-data runs/chess/fold$k/labels-test.json --camera-look --threads 1 --perspective 0.3 --steps 2000 --lr 5e-4 --val-every 500 --init-from checkpoints/chess/fold$k/s0.5_persp_c.pt --out checkpoints/chess/fold$k/s0.5_persp_d.pt; {{bin}}oovpipe export checkpoints/chess/fold$k/s0.5_persp_d.pt runs/chess/fold$k/s0.5_persp_d.onnx --recipe chessboard-leave-out; {{bin}}oovpipe compare s0.5 runs/chess/fold$k/s0.5_persp_c.onnx runs/chess/fold$k/s0.5_persp_d.onnx --object chessboard --photos runs/chess/fold$k/labels-test.json --calib {{calib}} --views 350 --threads 1 --out runs/compare-chess-fold$k-persp-d; done
    # the four runs fixed as the recipe, once on a fold whose test photos (01 08 11) no fold had tested
    OOVPIPE_FOURTH=1 OOVPIPE_THREADS=1 bash scripts/chess_fold.sh {{photos}} {{calib}} 11 persp --perspective 0.3
    # then, after seeing it (not blind): 1000 steps more with the samples turned by up to 90 deg
    {{bin}}oovpipe train chessboard --s 0.5 --arch effnet-lite0 --data runs/chess/fold11/labels-train.json --val-data runs/chess/fold11/labels-test.json --camera-look --threads 2 --perspective 0.3 --turn 90 --steps 1000 --lr 5e-4 --val-every 500 --init-from checkpoints/chess/fold11/s0.5_persp_d.pt --out checkpoints/chess/fold11/s0.5_persp_turn.pt
    {{bin}}oovpipe export checkpoints/chess/fold11/s0.5_persp_turn.pt runs/chess/fold11/s0.5_persp_turn.onnx --recipe chessboard-leave-out
    {{bin}}oovpipe compare s0.5 runs/chess/fold11/s0.5_persp_d.onnx runs/chess/fold11/s0.5_persp_turn.onnx --object chessboard --photos runs/chess/fold11/labels-test.json --calib {{calib}} --views 350 --threads 2 --out runs/compare-chess-fold11-turn
    # the four runs with --turn 90 from the start, fixed before any figure, on a fold testing photos 03 06 13 (never tested)
    OOVPIPE_FOURTH=1 OOVPIPE_THREADS=2 bash scripts/chess_fold.sh {{photos}} {{calib}} 216 turn --perspective 0.3 --turn 90
    # and on the first seed after it whose test photos hold photo10, the one photo no fold had tested (01 08 10)
    OOVPIPE_FOURTH=1 OOVPIPE_THREADS=2 bash scripts/chess_fold.sh {{photos}} {{calib}} 217 turn --perspective 0.3 --turn 90
    # then, after seeing it (not blind): a fifth run, 2000 steps more, to see whether the length still pays
    {{bin}}oovpipe train chessboard --s 0.5 --arch effnet-lite0 --data runs/chess/fold217/labels-train.json --val-data runs/chess/fold217/labels-test.json --camera-look --threads 2 --perspective 0.3 --turn 90 --steps 2000 --lr 5e-4 --val-every 500 --init-from checkpoints/chess/fold217/s0.5_turn_d.pt --out checkpoints/chess/fold217/s0.5_turn_e.pt
    {{bin}}oovpipe export checkpoints/chess/fold217/s0.5_turn_e.pt runs/chess/fold217/s0.5_turn_e.onnx --recipe chessboard-leave-out
    {{bin}}oovpipe compare s0.5 runs/chess/fold217/s0.5_turn_d.onnx runs/chess/fold217/s0.5_turn_e.onnx --object chessboard --photos runs/chess/fold217/labels-test.json --calib {{calib}} --views 350 --threads 2 --out runs/compare-chess-fold217-turn-e
    # the next seed (218: test photos 04 07 09, a set no fold had tested), fixed before any figure: the
    # three runs (4500 steps) of the built-in board, then the same three of the board with every inner corner a
    # keypoint (recipes/chessboard_corners.toml, 54 points, not 9), to see whether more points per view hold the pose better
    OOVPIPE_THREADS=2 bash scripts/chess_fold.sh {{photos}} {{calib}} 218 turn --perspective 0.3 --turn 90
    OOVPIPE_OBJECT=recipes/chessboard_corners.toml OOVPIPE_THREADS=2 bash scripts/chess_fold.sh {{photos}} {{calib}} 218 turn --perspective 0.3 --turn 90
    # fold 218's fourth run (2000 steps more at 5e-4, as 216's and 217's), then every blind fold's networks with their
    # maps averaged over 2 and 4 quarter turns of each view (compare --turns; tried first on 218's run c)
    {{bin}}oovpipe train chessboard --s 0.5 --arch effnet-lite0 --data runs/chess/fold218/labels-train.json --val-data runs/chess/fold218/labels-test.json --camera-look --threads 1 --perspective 0.3 --turn 90 --steps 2000 --lr 5e-4 --val-every 500 --init-from checkpoints/chess/fold218/s0.5_turn_c.pt --out checkpoints/chess/fold218/s0.5_turn_d.pt
    {{bin}}oovpipe export checkpoints/chess/fold218/s0.5_turn_d.pt runs/chess/fold218/s0.5_turn_d.onnx --recipe chessboard-leave-out
    for k in 216 217 218; do for t in 1 2 4; do {{bin}}oovpipe compare s0.5 runs/chess/fold$k/s0.5_turn_{a,b,c,d}.onnx --object chessboard --photos runs/chess/fold$k/labels-test.json --calib {{calib}} --views 350 --threads 1 --turns $t --out runs/compare-chess-fold$k-turn; done; done
    # fold 218's run d: PCK with and without the averaging (its twins aligned)
    for t in 1 4; do {{bin}}oovpipe evaluate-heatmaps runs/chess/fold218/s0.5_turn_d.onnx --object chessboard --photos runs/chess/fold218/labels-test.json --calib {{calib}} --views 350 --turns $t; done
    # and the folds whose networks were trained turned by up to 30 deg (turns show them views they never saw)
    for k in 0 1 2; do {{bin}}oovpipe compare runs/chess/fold$k/s0.5_persp_d.onnx --object chessboard --photos runs/chess/fold$k/labels-test.json --calib {{calib}} --views 350 --threads 2 --turns 4 --out runs/compare-chess-fold$k-persp-d; done
    {{bin}}oovpipe compare runs/chess/fold11/s0.5_persp_d.onnx runs/chess/fold11/s0.5_persp_turn.onnx --object chessboard --photos runs/chess/fold11/labels-test.json --calib {{calib}} --views 350 --threads 2 --turns 4 --out runs/compare-chess-fold11-turn
    # the three blind folds again with the canvas decoder (train --decoder canvas), the same four runs fixed
    # before any figure of it on the board; compared plain and with turns 4 (a run stopped midway resumes)
    for k in 216 217 218; do OOVPIPE_FOURTH=1 OOVPIPE_TURNS=4 OOVPIPE_THREADS=2 bash scripts/chess_fold.sh {{photos}} {{calib}} $k canvas --perspective 0.3 --turn 90 --decoder canvas; done

# Issue 29 item 8 from the networks' peaks alone: each row's pose looked at again, keypoint by
# keypoint, in close-ups by the chessboard's s1 (pose/closer.py), its settings chosen on the renders
# of the shipped recording only, then measured once on the photos.
# the chessboard's compare --closer s1 rows on its renders and on real photos (not in the repository)
chessboard-closer photos calib:
    rm -rf runs/compare-chess-synth-closer runs/compare-chess-photos-closer   # cached poses do not know the code changed
    {{bin}}oovpipe compare s0.5 s1 --object chessboard --photos recordings/chessboard.mcap --views 350 --no-references --closer s1 --out runs/compare-chess-synth-closer
    {{bin}}oovpipe compare s0.5 s1 --object chessboard --photos {{photos}} --calib {{calib}} --views 350 --no-references --closer s1 --polish --out runs/compare-chess-photos-closer

# Equal budgets (the paper's findings c and d): a ReNet and an hourglass s0.5 for the chair from
# scratch with the same recipe, data and steps, side by side on 1 thread each; then s0.33, s0.25
# and (the control) s0.5 itself, each the same 1000 steps on from that ReNet. Not shipped: compare
# reads them from runs/eq/.
eq := "--full-views 6000 --close-fraction 0.6 --threads 1"

train-eq-renet:
    {{bin}}oovpipe train chair --s 0.5 --steps 2500 {{eq}} --out checkpoints/eq/chair_s0.5_2500.pt
    {{bin}}oovpipe export checkpoints/eq/chair_s0.5_2500.pt runs/eq/chair_s0.5.onnx --recipe train-eq-renet
    for s in 0.33 0.25 0.5; do {{bin}}oovpipe train chair --s $s --steps 1000 --lr 1e-3 {{eq}} --init-from checkpoints/eq/chair_s0.5_2500.pt --out checkpoints/eq/chair_s${s}_+1000.pt && {{bin}}oovpipe export checkpoints/eq/chair_s${s}_+1000.pt runs/eq/chair_s${s}_+1000.onnx --recipe train-eq-renet; done

# the s1 of finding (a) and (b): the ReNet s0.5 recipe and budget at s = 1
train-eq-s1:
    {{bin}}oovpipe train chair --s 1 --steps 2500 {{eq}} --out checkpoints/eq/chair_s1_2500.pt
    {{bin}}oovpipe export checkpoints/eq/chair_s1_2500.pt runs/eq/chair_s1.onnx --recipe train-eq-s1

train-eq-hourglass:
    {{bin}}oovpipe train chair --s 0.5 --arch hourglass --steps 2500 {{eq}} --out checkpoints/eq/chair_hourglass_s0.5_2500.pt
    {{bin}}oovpipe export checkpoints/eq/chair_hourglass_s0.5_2500.pt runs/eq/chair_hourglass_s0.5.onnx --recipe train-eq-hourglass

# The paper's 4-corner screen at the s that keeps its corners on the canvas in the recording's
# closest frames (perfect heatmaps track it there at s0.25, not at s0.5): from scratch, 1 thread.
# Not shipped: the 11-point screen stays the built-in.
train-screen-corners:
    {{bin}}oovpipe train recipes/screen_corners.toml --s 0.25 --steps 6000 {{views3}} --out checkpoints/eq/screen_corners_s0.25.pt
    {{bin}}oovpipe export checkpoints/eq/screen_corners_s0.25.pt runs/corners/screen_corners_s0.25.onnx --recipe train-screen-corners

# the provenance of the models shipped before export kept it, written into their metadata
# (reconstructed from the recipes above and the commits; the chessboard's from its checkpoints)
stamp-provenance:
    {{bin}}python scripts/stamp_provenance.py

# ViSP's cube (14 points) on synthetic renders only: the cube textured from its real frames 0-79
# (oovpipe/objects/data/cube, `oovpipe texture`; GPL-2, and so are these models: models/README.md)
# in its widened envelope, with a real camera's look on every sample; s0.5 from scratch, then s1
# from it, 1 thread (the machine is shared). Issue 29 item 4 (a). These models were trained on
# textures/cube/cube.toml, the same mesh and look as the built-in cube has had since.
cube := "--full-views 6000 --close-fraction 0.6 --threads 1 --camera-look --val-every 500"

train-cube-synth:
    {{bin}}oovpipe train cube --s 0.5 --steps 3000 {{cube}} --out checkpoints/cube_s0.5.pt
    {{bin}}oovpipe export checkpoints/cube_s0.5.pt models/cube_s0.5.onnx --recipe train-cube-synth
    {{bin}}oovpipe train cube --s 1 --steps 1500 --lr 1e-3 {{cube}} --init-from checkpoints/cube_s0.5.pt --out checkpoints/cube_s1.pt
    {{bin}}oovpipe export checkpoints/cube_s1.pt models/cube_s1.onnx --recipe train-cube-synth

# ViSP's real cube sequence as a recording, with ViSP's reference poses on frames 0-109, and its
# frames 0-79 labelled by those poses (development data, never in the repository: Debian's
# visp-images-data, GPL-2; the poses in ../shared/data/visp-cube)
visp := "/usr/share/visp-images-data/ViSP-images/mbt"

# The recording is made from a folder that links frames 0-163 only: frames 164-217 are never read
# (docs/experiments.md, "the cube's frames' roles"). Labels: 0-79 train and 80-109 validate; for the
# split by viewpoint, 0-54 train and 55-109 validate.
cube-recording:
    test -d {{visp}} || (apt-get update -q && apt-get install -y -q visp-images-data)
    mkdir -p runs/cube/frames-0-163 && for i in $(seq -f %04g 0 163); do ln -sf {{visp}}/cube/image$i.pgm runs/cube/frames-0-163/; done
    test -f runs/cube/cube.mcap || {{bin}}oovpipe record --images runs/cube/frames-0-163 --calib {{visp}}/cube.xml --poses ../shared/data/visp-cube/reference_0-109.txt --object cube --out runs/cube/cube.mcap
    for r in 0-79 80-109 0-54 55-109 0-109; do test -f runs/cube/labels-$r.json || {{bin}}oovpipe label --from-poses runs/cube/cube.mcap --frames $r --out runs/cube/labels-$r.json; done

# Issue 29 item 4 (b), the paper's way: train-cube-synth's s0.5 and s1 fine-tuned on the labelled
# real frames 0-79 (the same turns, zooms and crops as the synthetic views), 1 thread; frames
# 80-109 stay apart (python scripts/cube_heldout.py MODEL tracks them from frame 80's pose). Each
# starts from train-cube-synth's export of the same weights as its checkpoint; run it once, after
# train-cube-synth, and then train-cube-real-on.
train-cube-real: cube-recording
    {{bin}}oovpipe train cube --s 0.5 --data runs/cube/labels-0-79.json --init-from checkpoints/cube_s0.5.pt --steps 1500 --lr 1e-3 --threads 1 --val-every 250 --out checkpoints/cube_s0.5_real.pt
    {{bin}}oovpipe export checkpoints/cube_s0.5_real.pt models/cube_s0.5.onnx --recipe train-cube-real
    {{bin}}oovpipe train cube --s 1 --data runs/cube/labels-0-79.json --init-from checkpoints/cube_s1.pt --steps 1500 --lr 1e-3 --threads 1 --val-every 250 --out checkpoints/cube_s1_real.pt
    {{bin}}oovpipe export checkpoints/cube_s1_real.pt models/cube_s1.onnx --recipe train-cube-real

# ... then 2000 steps more of each on the same frames at half the rate, validated on the held-apart
# frames 80-109 (--val-data), each from train-cube-real's export under its checkpoint's name: the
# shipped models/cube_s0.5.onnx and cube_s1.onnx (run once, after train-cube-real)
train-cube-real-on: cube-recording
    cp models/cube_s0.5.onnx runs/cube/cube_s0.5_real.onnx
    cp models/cube_s1.onnx runs/cube/cube_s1_real.onnx
    {{bin}}oovpipe train cube --s 0.5 --data runs/cube/labels-0-79.json --val-data runs/cube/labels-80-109.json --init-from runs/cube/cube_s0.5_real.onnx --steps 2000 --lr 5e-4 --threads 1 --val-every 500 --out checkpoints/cube_s0.5_real2.pt
    {{bin}}oovpipe export checkpoints/cube_s0.5_real2.pt models/cube_s0.5.onnx --recipe train-cube-real-on
    {{bin}}oovpipe train cube --s 1 --data runs/cube/labels-0-79.json --val-data runs/cube/labels-80-109.json --init-from runs/cube/cube_s1_real.onnx --steps 2000 --lr 5e-4 --threads 1 --val-every 500 --out checkpoints/cube_s1_real2.pt
    {{bin}}oovpipe export checkpoints/cube_s1_real2.pt models/cube_s1.onnx --recipe train-cube-real-on

# Issue 29's figures on the cube's real frames (docs/experiments.md, 2026-12-19): the default track
# of the recording, the held-apart frames 80-109, seven real-pixel approaches into frames, the
# paper's views cut from frames 80-109, and the frame rate beside the chair's
cube-figures: cube-recording
    {{bin}}oovpipe track runs/cube/cube.mcap --no-log --seed 0 --threads 1
    {{bin}}python scripts/cube_heldout.py models/cube_s0.5.onnx --preset default --init pnp
    mkdir -p runs/cube/zoom
    for k in 0 20 40 60 80 90 100; do {{bin}}oovpipe zoom runs/cube/cube.mcap --frame $k --out runs/cube/zoom/zoom$k.mcap --overwrite && {{bin}}oovpipe track runs/cube/zoom/zoom$k.mcap --no-log --seed 0 --threads 1; done
    rm -rf runs/compare-cube runs/compare-cube700   # their cached poses do not know the code changed
    {{bin}}oovpipe compare s0.5 s1 --photos runs/cube/cube.mcap --frames 80-109 --views 210 --polish --threads 1 --out runs/compare-cube
    {{bin}}oovpipe compare s0.5 s1 --photos runs/cube/cube.mcap --frames 80-109 --views 700 --polish --threads 1 --out runs/compare-cube700
    {{bin}}python benchmarks/recordings.py runs/cube/cube.mcap --passes 2

# Issue 37 item 1: the ImageNet-pretrained EfficientNet-Lite0 against the lite ReNet at an equal
# wall-clock budget (side by side on the 2 cores, 1 thread each: steps chosen so both take ~40 min),
# both trained with the labels of the cube's frames 0-54 only and validated on 55-109 (a split by
# viewpoint); the ReNet from scratch, as no ReNet start holds no other labels.
split := "--data runs/cube/labels-0-54.json --val-data runs/cube/labels-55-109.json --threads 1 --val-every 200"

train-cube-split: cube-recording
    {{bin}}oovpipe train cube --s 0.5 --arch effnet-lite0 --steps 1600 --lr 1e-3 {{split}} --out checkpoints/split/cube_effnet-lite0_s0.5.pt & \
    {{bin}}oovpipe train cube --s 0.5 --arch renet --steps 2800 {{split}} --out checkpoints/split/cube_s0.5.pt & wait
    {{bin}}oovpipe export checkpoints/split/cube_effnet-lite0_s0.5.pt runs/split/cube_effnet-lite0_s0.5.onnx --recipe train-cube-split
    {{bin}}oovpipe export checkpoints/split/cube_s0.5.pt runs/split/cube_s0.5.onnx --recipe train-cube-split

# the effnet s1 of the same split, from the effnet s0.5 (for the paper's s0.5 against s1 on real views)
train-cube-split-s1: cube-recording
    {{bin}}oovpipe train cube --s 1 --arch effnet-lite0 --steps 800 --lr 1e-3 {{split}} --init-from checkpoints/split/cube_effnet-lite0_s0.5.pt --out checkpoints/split/cube_effnet-lite0_s1.pt
    {{bin}}oovpipe export checkpoints/split/cube_effnet-lite0_s1.pt runs/split/cube_effnet-lite0_s1.onnx --recipe train-cube-split-s1

# the split's figures: the paper's compare on frames 55-109 (no polish: the networks' own poses), PCK
cube-split-figures:
    {{bin}}oovpipe compare s0.5 effnet-lite0_s0.5 effnet-lite0_s1 --models runs/split --photos runs/cube/cube.mcap --frames 55-109 --views 210 --workers 2 --out runs/compare-split
    for m in s0.5 effnet-lite0_s0.5 effnet-lite0_s1; do {{bin}}oovpipe evaluate-heatmaps $m --object cube --models runs/split --photos runs/cube/labels-55-109.json --calib {{visp}}/cube.xml --views 350 --json runs/split/pck-$m.json; done

# the split's effnet s0.5 as train-cube-split's, each sample seen by the camera turned about its
# centre by up to 15 deg (--rotate 15, fixed beforehand), measured on frames 55-109, then adapted
train-cube-split-rotate: cube-recording
    {{bin}}oovpipe train cube --s 0.5 --arch effnet-lite0 --steps 1600 --lr 1e-3 {{split}} --rotate 15 --calib {{visp}}/cube.xml --out checkpoints/split/cube_effnet-lite0_s0.5_rot.pt
    mkdir -p runs/split-rot && {{bin}}oovpipe export checkpoints/split/cube_effnet-lite0_s0.5_rot.pt runs/split-rot/rotate_s0.5.onnx --recipe train-cube-split-rotate
    {{bin}}oovpipe compare runs/split-rot/rotate_s0.5.onnx --object cube --photos runs/cube/cube.mcap --frames 55-109 --views 210 --workers 2 --out runs/compare-split-rot
    # then adapted as adapt-cube-split's (a second start for the issue's first measure)
    test -f runs/split/tex/cube.toml || {{bin}}oovpipe texture cube runs/cube/cube.mcap --out runs/split/tex --frames 0-54
    {{bin}}oovpipe adapt runs/cube/cube.mcap --object runs/split/tex/cube.toml --frames 110-163 --net checkpoints/split/cube_effnet-lite0_s0.5_rot.pt --labels runs/cube/labels-0-54.json --val runs/cube/labels-55-109.json --set in_view_model=none --rounds 2 --steps 400 --threads 1 --out runs/adapt-split-rot
    {{bin}}oovpipe compare runs/adapt-split-rot/round1/cube_effnet-lite0_s0.5.onnx runs/adapt-split-rot/round2/cube_effnet-lite0_s0.5.onnx --object cube --photos runs/cube/cube.mcap --frames 55-109 --views 210 --workers 2 --out runs/compare-adapt-split-rot

# the split's effnet s0.5 trained on: the same labels (0-54) with 30% of each batch rendered from
# the cube's look baked from frames 0-54 alone (runs/split/tex), with a camera's look
train-cube-split-mix: cube-recording
    test -f runs/split/tex/cube.toml || {{bin}}oovpipe texture cube runs/cube/cube.mcap --out runs/split/tex --frames 0-54
    {{bin}}oovpipe train runs/split/tex/cube.toml --s 0.5 --arch effnet-lite0 --steps 1200 --lr 5e-4 {{split}} --mix-synth 0.3 --camera-look --init-from checkpoints/split/cube_effnet-lite0_s0.5.pt --out checkpoints/split/cube_effnet-lite0_s0.5_mix.pt
    mkdir -p runs/split/mix && {{bin}}oovpipe export checkpoints/split/cube_effnet-lite0_s0.5_mix.pt runs/split/mix/cube_effnet-lite0_s0.5.onnx --recipe train-cube-split-mix

# the split's effnet s0.5 as train-cube-split's, its views turned by up to 90 deg (for maps averaged over
# quarter turns, `turns = 4`), then adapted as adapt-cube-split's with `turns = 4`; its rows with and
# without `compare --turns 4` (docs/experiments.md, "the twelfth session")
train-cube-split-turn: cube-recording
    {{bin}}oovpipe train cube --s 0.5 --arch effnet-lite0 --steps 1600 --lr 1e-3 {{split}} --turn 90 --out checkpoints/split/cube_effnet-lite0_s0.5_turn.pt
    test -f runs/split/tex/cube.toml || {{bin}}oovpipe texture cube runs/cube/cube.mcap --out runs/split/tex --frames 0-54
    {{bin}}oovpipe adapt runs/cube/cube.mcap --object runs/split/tex/cube.toml --frames 110-163 --net checkpoints/split/cube_effnet-lite0_s0.5_turn.pt --labels runs/cube/labels-0-54.json --val runs/cube/labels-55-109.json --set in_view_model=none --set turns=4 --rounds 2 --steps 400 --threads 1 --out runs/adapt-split-turn
    for t in 1 4; do {{bin}}oovpipe compare runs/adapt-split-turn/start/cube_effnet-lite0_s0.5_turn.onnx runs/adapt-split-turn/round1/cube_effnet-lite0_s0.5.onnx runs/adapt-split-turn/round2/cube_effnet-lite0_s0.5.onnx --object cube --photos runs/cube/cube.mcap --frames 55-109 --views 210 --turns $t --out runs/compare-adapt-split-turn; done

# the split's effnet s0.5 as train-cube-split's with labels of sigma 2 (the object's blobs as sharp as
# s1's at sigma 4: eq. 2 halves the object on the canvas), adapted as adapt-cube-split's (twelfth session)
train-cube-split-sharp: cube-recording
    {{bin}}oovpipe train cube --s 0.5 --arch effnet-lite0 --steps 1600 --lr 1e-3 {{split}} --sigma 2 --out checkpoints/split/cube_effnet-lite0_s0.5_sharp.pt
    test -f runs/split/tex/cube.toml || {{bin}}oovpipe texture cube runs/cube/cube.mcap --out runs/split/tex --frames 0-54
    {{bin}}oovpipe adapt runs/cube/cube.mcap --object runs/split/tex/cube.toml --frames 110-163 --net checkpoints/split/cube_effnet-lite0_s0.5_sharp.pt --labels runs/cube/labels-0-54.json --val runs/cube/labels-55-109.json --set in_view_model=none --rounds 2 --steps 400 --threads 2 --out runs/adapt-split-sharp
    {{bin}}oovpipe compare runs/adapt-split-sharp/start/cube_effnet-lite0_s0.5_sharp.onnx runs/adapt-split-sharp/round1/cube_effnet-lite0_s0.5.onnx runs/adapt-split-sharp/round2/cube_effnet-lite0_s0.5.onnx --object cube --photos runs/cube/cube.mcap --frames 55-109 --views 210 --workers 2 --out runs/compare-adapt-split-sharp

# the split's s0.5 with heatmaps of 2N (train --maps 2), its blob 4 px there (--sigma 2 at 128 px): its
# object on as many map px as an s1's; then adapted and compared as train-cube-split-sharp's
train-cube-split-fine: cube-recording
    {{bin}}oovpipe train cube --s 0.5 --arch effnet-lite0 --steps 1600 --lr 1e-3 {{split}} --threads 2 --maps 2 --sigma 2 --out checkpoints/split/cube_effnet-lite0_s0.5_fine.pt
    test -f runs/split/tex/cube.toml || {{bin}}oovpipe texture cube runs/cube/cube.mcap --out runs/split/tex --frames 0-54
    {{bin}}oovpipe adapt runs/cube/cube.mcap --object runs/split/tex/cube.toml --frames 110-163 --net checkpoints/split/cube_effnet-lite0_s0.5_fine.pt --labels runs/cube/labels-0-54.json --val runs/cube/labels-55-109.json --set in_view_model=none --rounds 2 --steps 400 --threads 2 --out runs/adapt-split-fine
    {{bin}}oovpipe compare runs/adapt-split-fine/start/cube_effnet-lite0_s0.5_fine.onnx runs/adapt-split-fine/round1/cube_effnet-lite0_s0.5.onnx runs/adapt-split-fine/round2/cube_effnet-lite0_s0.5.onnx --object cube --photos runs/cube/cube.mcap --frames 55-109 --views 210 --workers 2 --out runs/compare-adapt-split-fine

# the split's s0.5 with the canvas decoder (train --decoder canvas: decoded on eq. 2's canvas, so a
# point in view peaks where its feature is); then adapted and compared as train-cube-split-fine's
train-cube-split-canvas: cube-recording
    {{bin}}oovpipe train cube --s 0.5 --arch effnet-lite0 --steps 1600 --lr 1e-3 {{split}} --threads 2 --decoder canvas --out checkpoints/split/cube_effnet-lite0_s0.5_canvas.pt
    test -f runs/split/tex/cube.toml || {{bin}}oovpipe texture cube runs/cube/cube.mcap --out runs/split/tex --frames 0-54
    {{bin}}oovpipe adapt runs/cube/cube.mcap --object runs/split/tex/cube.toml --frames 110-163 --net checkpoints/split/cube_effnet-lite0_s0.5_canvas.pt --labels runs/cube/labels-0-54.json --val runs/cube/labels-55-109.json --set in_view_model=none --rounds 2 --steps 400 --threads 2 --out runs/adapt-split-canvas
    {{bin}}oovpipe compare runs/adapt-split-canvas/start/cube_effnet-lite0_s0.5_canvas.onnx runs/adapt-split-canvas/round1/cube_effnet-lite0_s0.5.onnx runs/adapt-split-canvas/round2/cube_effnet-lite0_s0.5.onnx --object cube --photos runs/cube/cube.mcap --frames 55-109 --views 210 --workers 2 --out runs/compare-adapt-split-canvas
    # the paper's s0.5 against s1 with the same labels: an s1 (U-Net) from the canvas start, as train-cube-split-s1
    {{bin}}oovpipe train cube --s 1 --arch effnet-lite0 --steps 800 --lr 1e-3 {{split}} --threads 2 --init-from checkpoints/split/cube_effnet-lite0_s0.5_canvas.pt --out checkpoints/split/cube_effnet-lite0_s1_canvas.pt
    {{bin}}oovpipe export checkpoints/split/cube_effnet-lite0_s1_canvas.pt runs/split/cube_effnet-lite0_s1_canvas.onnx --recipe train-cube-split-canvas
    {{bin}}oovpipe compare runs/adapt-split-canvas/start/cube_effnet-lite0_s0.5_canvas.onnx runs/split/cube_effnet-lite0_s1_canvas.onnx --object cube --photos runs/cube/cube.mcap --frames 55-109 --views 210 --workers 2 --out runs/compare-split-canvas-s1

# Issue 37 item 2 on the split by viewpoint: the split's effnet s0.5 (train-cube-split: labels of
# frames 0-54 only) adapted on the images of frames 110-163 (the user's video, no poses), tracked with
# no in-view network (the shipped s1 has seen 55-109) and the cube's look baked from frames 0-54
# alone; then the networks' own poses on views cut from 55-109, before and after each round
adapt-cube-split: cube-recording
    test -f runs/split/tex/cube.toml || {{bin}}oovpipe texture cube runs/cube/cube.mcap --out runs/split/tex --frames 0-54
    {{bin}}oovpipe export checkpoints/split/cube_effnet-lite0_s0.5.pt runs/split/cube_effnet-lite0_s0.5.onnx --recipe train-cube-split
    {{bin}}oovpipe adapt runs/cube/cube.mcap --object runs/split/tex/cube.toml --frames 110-163 --net checkpoints/split/cube_effnet-lite0_s0.5.pt --labels runs/cube/labels-0-54.json --val runs/cube/labels-55-109.json --set in_view_model=none --rounds 2 --steps 400 --threads 1 --out runs/adapt-split
    # the control: the same 400 steps on the labels of 0-54 alone
    {{bin}}oovpipe train cube --s 0.5 --arch effnet-lite0 --data runs/cube/labels-0-54.json --val-data runs/cube/labels-55-109.json --steps 400 --lr 5e-4 --threads 1 --val-every 400 --init-from checkpoints/split/cube_effnet-lite0_s0.5.pt --out checkpoints/split/cube_effnet-lite0_s0.5_control.pt
    # the paper's finding with the same labels: an s1 from round 2's s0.5, on round 2's labels
    {{bin}}oovpipe train cube --s 1 --arch effnet-lite0 --data runs/adapt-split/round2/train.json --val-data runs/cube/labels-55-109.json --steps 800 --lr 1e-3 --threads 1 --val-every 400 --init-from runs/adapt-split/round2/cube_effnet-lite0_s0.5.pt --out checkpoints/split/cube_effnet-lite0_s1_adapted.pt
    mkdir -p runs/adapt-split-rows && cp runs/split/cube_effnet-lite0_s0.5.onnx runs/adapt-split-rows/start_s0.5.onnx
    for r in 1 2; do cp runs/adapt-split/round$r/cube_effnet-lite0_s0.5.onnx runs/adapt-split-rows/round${r}_s0.5.onnx; done
    {{bin}}oovpipe export checkpoints/split/cube_effnet-lite0_s0.5_control.pt runs/adapt-split-rows/control_s0.5.onnx --recipe adapt-cube-split
    {{bin}}oovpipe export checkpoints/split/cube_effnet-lite0_s1_adapted.pt runs/adapt-split-rows/round2_s1.onnx --recipe adapt-cube-split
    for fr in 55-109 55-82 83-109; do {{bin}}oovpipe compare runs/adapt-split-rows/start_s0.5.onnx runs/adapt-split-rows/control_s0.5.onnx runs/adapt-split-rows/round1_s0.5.onnx runs/adapt-split-rows/round2_s0.5.onnx runs/adapt-split-rows/round2_s1.onnx --object cube --photos runs/cube/cube.mcap --frames $fr --views 210 --workers 2 --out runs/compare-adapt-split-all-$fr; done

# Issue 37 item 2 for the shipped cube: its s0.5 (labels 0-79) adapted on the images of frames
# 110-163 with the labels of 0-109, tracked by default (the shipped s1 in view). It starts from
# train-cube-real-on's s0.5: its checkpoint, or else that commit's export under the checkpoint's
# name, so that the provenance is one chain.
# the ReNet s0.5 shipped before cube-effnet's, adapted on frames 110-163 (and the look with any face it filled)
adapt-cube: cube-recording
    mkdir -p runs/adapt-cube-start && test -f checkpoints/cube_s0.5_real2.pt || git show 2b766b6:models/cube_s0.5.onnx > runs/adapt-cube-start/cube_s0.5_real2.onnx
    {{bin}}oovpipe adapt runs/cube/cube.mcap --frames 110-163 --net $(ls checkpoints/cube_s0.5_real2.pt 2>/dev/null || echo runs/adapt-cube-start/cube_s0.5_real2.onnx) --labels runs/cube/labels-0-109.json --val runs/cube/labels-80-109.json --rounds 1 --steps 600 --threads 1 --out runs/adapt-cube
    {{bin}}oovpipe export runs/adapt-cube/round1/cube_renet_s0.5.pt runs/adapt-cube/cube_s0.5.onnx --recipe adapt-cube
    test ! -f runs/adapt-cube/round1/object/cube.toml || cp runs/adapt-cube/round1/object/cube.png runs/adapt-cube/round1/object/cube.obj runs/adapt-cube/round1/object/cube.mtl oovpipe/objects/data/cube/

# the s1 shipped before cube-effnet's, an effnet-lite0: the split's s1 (train-cube-split-s1) trained on
# with the labels of every labelled frame (0-109), 600 steps at lr 5e-4
train-cube-effnet-s1: cube-recording
    {{bin}}oovpipe train cube --s 1 --arch effnet-lite0 --steps 600 --lr 5e-4 --data runs/cube/labels-0-109.json --val-data runs/cube/labels-80-109.json --threads 1 --val-every 200 --init-from checkpoints/split/cube_effnet-lite0_s1.pt --out checkpoints/cube_effnet-lite0_s1.pt
    {{bin}}oovpipe export checkpoints/cube_effnet-lite0_s1.pt runs/cube/cube_effnet-lite0_s1.onnx --recipe train-cube-effnet-s1

# Issue 37 item 1 for the shipped cube: both networks effnet-lite0 from ImageNet's weights, the s0.5 on
# the labels of frames 0-109, adapted on the images of frames 110-163 (tracked by default), then the
# s1 from the adapted s0.5 on the same labels and pseudo-labels (checks: docs/experiments.md, seventh session)
# the shipped models/cube_s0.5.onnx and cube_s1.onnx, both effnet-lite0, the s0.5 adapted on frames 110-163
cube-effnet: cube-recording
    {{bin}}oovpipe train cube --s 0.5 --arch effnet-lite0 --steps 1600 --lr 1e-3 --data runs/cube/labels-0-109.json --val-data runs/cube/labels-80-109.json --threads 1 --val-every 400 --out checkpoints/cube_effnet-lite0_s0.5.pt
    {{bin}}oovpipe adapt runs/cube/cube.mcap --frames 110-163 --net checkpoints/cube_effnet-lite0_s0.5.pt --labels runs/cube/labels-0-109.json --val runs/cube/labels-80-109.json --rounds 1 --steps 600 --threads 1 --out runs/adapt-cube-effnet
    {{bin}}oovpipe train cube --s 1 --arch effnet-lite0 --steps 800 --lr 1e-3 --data runs/adapt-cube-effnet/round1/train.json --val-data runs/cube/labels-80-109.json --threads 1 --val-every 400 --init-from runs/adapt-cube-effnet/round1/cube_effnet-lite0_s0.5.pt --out checkpoints/cube_effnet-lite0_s1_adapted.pt
    mkdir -p runs/cube-effnet
    {{bin}}oovpipe export runs/adapt-cube-effnet/round1/cube_effnet-lite0_s0.5.pt runs/cube-effnet/cube_s0.5.onnx --recipe cube-effnet
    {{bin}}oovpipe export checkpoints/cube_effnet-lite0_s1_adapted.pt runs/cube-effnet/cube_s1.onnx --recipe cube-effnet
    cp runs/cube-effnet/cube_s0.5.onnx runs/cube-effnet/cube_s1.onnx models/

# the shipped cube's s0.5 with the canvas decoder (train --decoder canvas): labels of frames 0-109,
# adapted once on the images of 110-163, as cube-effnet's s0.5; the shipped s1 stays cube-effnet's
cube-canvas: cube-recording
    {{bin}}oovpipe train cube --s 0.5 --arch effnet-lite0 --decoder canvas --steps 1600 --lr 1e-3 --data runs/cube/labels-0-109.json --val-data runs/cube/labels-80-109.json --threads 2 --val-every 400 --out checkpoints/cube_effnet-lite0_s0.5_canvas.pt
    {{bin}}oovpipe adapt runs/cube/cube.mcap --frames 110-163 --net checkpoints/cube_effnet-lite0_s0.5_canvas.pt --labels runs/cube/labels-0-109.json --val runs/cube/labels-80-109.json --rounds 1 --steps 600 --threads 2 --out runs/adapt-cube-canvas
    mkdir -p runs/cube-canvas
    {{bin}}oovpipe export runs/adapt-cube-canvas/round1/cube_effnet-lite0_s0.5.pt runs/cube-canvas/cube_s0.5.onnx --recipe cube-canvas
    cp runs/cube-canvas/cube_s0.5.onnx models/

# adapt-cube-split's rounds for the lite ReNet (train-cube-split's ReNet line: labels of frames 0-54,
# from scratch), to set the two architectures side by side after adapt
# the split's ReNet s0.5 adapted on frames 110-163 and compared on 55-109, as adapt-cube-split does the effnet
adapt-cube-split-renet: cube-recording
    test -f checkpoints/split/cube_s0.5.pt || {{bin}}oovpipe train cube --s 0.5 --arch renet --steps 2800 {{split}} --out checkpoints/split/cube_s0.5.pt
    test -f runs/split/tex/cube.toml || {{bin}}oovpipe texture cube runs/cube/cube.mcap --out runs/split/tex --frames 0-54
    {{bin}}oovpipe adapt runs/cube/cube.mcap --object runs/split/tex/cube.toml --frames 110-163 --net checkpoints/split/cube_s0.5.pt --labels runs/cube/labels-0-54.json --val runs/cube/labels-55-109.json --set in_view_model=none --rounds 2 --steps 400 --threads 1 --out runs/adapt-split-renet
    mkdir -p runs/adapt-split-renet-rows
    {{bin}}oovpipe export checkpoints/split/cube_s0.5.pt runs/adapt-split-renet-rows/start_s0.5.onnx --recipe train-cube-split
    for r in 1 2; do {{bin}}oovpipe export runs/adapt-split-renet/round$r/cube_renet_s0.5.pt runs/adapt-split-renet-rows/round${r}_s0.5.onnx --recipe adapt-cube-split-renet; done
    {{bin}}oovpipe compare runs/adapt-split-renet-rows/start_s0.5.onnx runs/adapt-split-renet-rows/round1_s0.5.onnx runs/adapt-split-renet-rows/round2_s0.5.onnx --object cube --photos runs/cube/cube.mcap --frames 55-109 --views 210 --threads 1 --out runs/compare-adapt-split-renet
