"""Writes the provenance of the models shipped before `oovpipe export` kept it into their ONNX
metadata: the training runs behind each one as the justfile recipes and the commit messages that
shipped them record them (steps, minutes, starting run), marked ``reconstructed``, the hashes of
starting checkpoints that are no longer on disk and the times nobody wrote down left out (None). A model whose checkpoint is on disk
(checkpoints/NAME.pt) gets the records from the checkpoint itself. Run once per shipped model:
python scripts/stamp_provenance.py [models/...onnx]"""

import sys
from pathlib import Path

from oovpipe.nn import provenance

ROOT = Path(__file__).resolve().parents[1]


def run(object, arch, s, steps, minutes, out, init=None, lr=2e-3, threads=1, precision="fp32"):
    """One run as the justfile and the commits record it, in ``provenance.run_record``'s form."""
    config = {"object": object, "arch": arch, "s": s, "data": "synth", "lr": lr, "threads": threads, "init_from": init}
    return provenance.run_record(config, steps, None if minutes is None else minutes * 60, out, precision)


chair10k = run("chair", "renet", 0.5, 10000, 53.1, "chair_s0.5_10k.pt", threads=2)
chair16k = run("chair", "renet", 0.5, 6000, 30.5, "chair_s0.5_16k.pt", "chair_s0.5_10k.pt", 1e-3, 2)
kb_corners = run("keyboard_corners", "renet", 0.5, 6000, 47.0, "keyboard_corners_s0.5.pt")
kb_corners_s1 = run("keyboard_corners", "renet", 1.0, 2000, 15.0, "keyboard_corners_s1.pt", "keyboard_corners_s0.5.pt", 1e-3)
screen = run("screen", "renet", 0.5, 6000, 52.3, "screen_s0.5.pt")
kb6k = run("keyboard", "renet", 0.5, 6000, 46.4, "keyboard_s0.5_6k.pt")
SHIPPED = {
    "chair_s0.5": ("train-chair-s05", [chair10k, chair16k,
                                       run("chair", "renet", 0.5, 6000, 55.9, "chair_s0.5.pt", "chair_s0.5_16k.pt", 1e-3)]),
    "chair_s1": ("train-q2", [run("chair", "renet", 1.0, 7000, 56.4, "chair_s1.pt")]),
    "chair_hourglass_s0.5": ("train-q2", [run("chair", "hourglass", 0.5, 1800, 41.0, "chair_hourglass_s0.5.pt",
                                              precision="bf16")]),
    # fine-tuned from the 10000-step bf16 chair s0.5 run that was shipped before chair_s0.5_10k
    "chair_s0.25": ("train-q1", [run("chair", "renet", 0.5, 10000, None, "chair_s0.5.pt (bf16, 10000 steps)", precision="bf16"),
                                 run("chair", "renet", 0.25, 3000, 21.5, "chair_s0.25.pt", "chair_s0.5.pt", 1e-3)]),
    "chair_s0.33": ("train-q1", [run("chair", "renet", 0.5, 10000, None, "chair_s0.5.pt (bf16, 10000 steps)", precision="bf16"),
                                 run("chair", "renet", 0.33, 3000, 19.0, "chair_s0.33.pt", "chair_s0.5.pt", 1e-3)]),
    "screen_s0.5": ("train-q3", [screen]),
    "screen_s0.25": ("train-q3", [screen, run("screen", "renet", 0.25, 2500, 21.0, "screen_s0.25.pt", "screen_s0.5.pt", 1e-3)]),
    "screen_s1": ("train-q3", [screen, run("screen", "renet", 1.0, 2000, 16.9, "screen_s1.pt", "screen_s0.5.pt", 1e-3)]),
    "keyboard_s0.5": ("train-keyboard", [kb6k, run("keyboard", "renet", 0.5, 6000, 30.1, "keyboard_s0.5.pt",
                                                   "keyboard_s0.5_6k.pt", 1e-3, 2)]),
    "keyboard_s1": ("train-keyboard", [kb_corners, kb_corners_s1,
                                       run("keyboard", "renet", 1.0, 6000, 28.5, "keyboard_s1_6k.pt", "keyboard_corners_s1.pt", 1e-3, 2),
                                       run("keyboard", "renet", 1.0, 5000, 40.7, "keyboard_s1.pt", "keyboard_s1_6k.pt", 1e-3)]),
    "chessboard_s0.5": ("train-chessboard", None),
    "chessboard_s1": ("train-chessboard-s1", None),
}

for path in [Path(p) for p in sys.argv[1:]] or sorted((ROOT / "models").glob("*.onnx")):
    recipe, runs = SHIPPED[path.stem]
    if runs is None:   # its checkpoint is on disk: the records it holds
        import torch

        ckpt = torch.load(ROOT / "checkpoints" / f"{path.stem}.pt", map_location="cpu", weights_only=False)
        prov = provenance.summary(provenance.runs_of(ckpt, f"{path.stem}.pt"), recipe)
    else:
        prov = provenance.summary(runs, recipe) | {"reconstructed": "from the justfile and the commits that shipped it"}
    provenance.stamp(path, prov)
    print(f"{path}: {prov['total_steps']} steps in {prov['runs']} runs, {prov['wall_s'] / 60:.0f} min ({recipe})")
