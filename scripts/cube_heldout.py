"""The cube's held-out real frames: a model's tracking of frames 80-109 of the ViSP cube recording
(``just cube-recording``), started from the reference pose of frame 80, s0.5 alone, printed as JSON.

    python scripts/cube_heldout.py MODEL.onnx [--rec runs/cube/cube.mcap] [--first 80] [--last 109]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

import oovpipe
from oovpipe.evaluate.tracking import summarise


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("model")
    ap.add_argument("--rec", default="runs/cube/cube.mcap")
    ap.add_argument("--first", type=int, default=80)
    ap.add_argument("--last", type=int, default=109)
    a = ap.parse_args()
    frames = [f for f in oovpipe.open(a.rec, max_frames=a.last + 1) if f.index >= a.first]
    tracker = oovpipe.Tracker("cube", "s0.5-alone", {"model": a.model, "init": "gt"})
    s = summarise(tracker.run(frames))["all"]
    print(json.dumps({"model": a.model, "frames": f"{a.first}-{a.last}", "tracked": s.get("tracked"),
                      "rot_median_deg": s.get("rot_median_deg"), "trans_median_pct": s.get("trans_median_pct"),
                      "n": int(np.sum(s["frames"]))}))


if __name__ == "__main__":
    main()
