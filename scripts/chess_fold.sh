#!/usr/bin/env bash
# One fold of the chessboard's leave-photos-out (just chessboard-leave-out): PHOTOS CALIB SEED [TAG ARGS...].
# The photos split 10 / 3 by `oovpipe label --split 0.8 --seed SEED`; an effnet-lite0 s0.5 trained on
# the 10 in three runs (1000 steps at lr 1e-3, then 1500 and 2000 at 5e-4), each measured on the 3.
# With TAG, ARGS go to every training run and the files are named by TAG (e.g. persp --perspective 0.3).
# OOVPIPE_FOURTH=1 adds a fourth run (2000 steps more at 5e-4) and measures it beside the others;
# OOVPIPE_FIFTH=1 a fifth after it (2000 more again). OOVPIPE_OBJECT=FILE.toml: another object with the
# board's [target] (its own labels, in runs/chess/foldSEED-STEM). OOVPIPE_TURNS=4: the comparison again
# with each network's maps averaged over quarter turns of the views (for --turn 90).
set -euo pipefail
photos=$1; calib=$2; seed=$3; tag=${4:-}; extra=("${@:5}")
bin=${OOVPIPE_BIN:-.venv/bin/}
threads=${OOVPIPE_THREADS:-2}
obj=${OOVPIPE_OBJECT:-chessboard}
stem=$(basename "$obj" .toml); [ "$obj" = chessboard ] && stem=
F=runs/chess/fold$seed${stem:+-$stem}; C=checkpoints/chess/fold$seed${stem:+-$stem}; n=s0.5${tag:+_$tag}
mkdir -p "$F" "$C"
test -f "$F/labels-train.json" || "${bin}oovpipe" label "$photos" --calib "$calib" --object "$obj" --out "$F/labels.json" --split 0.8 --seed "$seed"
A=(--data "$F/labels-train.json" --val-data "$F/labels-test.json" --camera-look --threads "$threads" "${extra[@]}")
"${bin}oovpipe" train "$obj" --s 0.5 --arch effnet-lite0 "${A[@]}" --steps 1000 --lr 1e-3 --val-every 250 --out "$C/${n}_a.pt"
"${bin}oovpipe" train "$obj" --s 0.5 --arch effnet-lite0 "${A[@]}" --steps 1500 --lr 5e-4 --val-every 500 --init-from "$C/${n}_a.pt" --out "$C/${n}_b.pt"
"${bin}oovpipe" train "$obj" --s 0.5 --arch effnet-lite0 "${A[@]}" --steps 2000 --lr 5e-4 --val-every 500 --init-from "$C/${n}_b.pt" --out "$C/${n}_c.pt"
runs=(a b c)
if [ "${OOVPIPE_FOURTH:-0}" = 1 ]; then
    "${bin}oovpipe" train "$obj" --s 0.5 --arch effnet-lite0 "${A[@]}" --steps 2000 --lr 5e-4 --val-every 500 --init-from "$C/${n}_c.pt" --out "$C/${n}_d.pt"
    runs+=(d)
fi
if [ "${OOVPIPE_FIFTH:-0}" = 1 ]; then
    "${bin}oovpipe" train "$obj" --s 0.5 --arch effnet-lite0 "${A[@]}" --steps 2000 --lr 5e-4 --val-every 500 --init-from "$C/${n}_d.pt" --out "$C/${n}_e.pt"
    runs+=(e)
fi
nets=()
for k in "${runs[@]}"; do "${bin}oovpipe" export "$C/${n}_$k.pt" "$F/${n}_$k.onnx" --recipe chessboard-leave-out; nets+=("$F/${n}_$k.onnx"); done
ref=(s0.5); [ -n "$stem" ] && ref=()   # the shipped s0.5 has the built-in's keypoints
for turns in 1 ${OOVPIPE_TURNS:-}; do
    "${bin}oovpipe" compare "${ref[@]}" "${nets[@]}" --object "$obj" --photos "$F/labels-test.json" \
        --calib "$calib" --views 350 --threads 1 --turns "$turns" --out "runs/compare-chess-fold$seed${stem:+-$stem}${tag:+-$tag}"
done
