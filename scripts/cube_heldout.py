"""The cube's held-out real frames: tracking of frames 80-109 of the ViSP cube recording
(``just cube-recording``), started from the reference pose of frame 80 (``--init pnp``: from the
first frame's heatmaps), printed as JSON. By default s0.5 alone with MODEL; ``--preset default
--set in_view_model=S1.onnx`` for the default composition, ``--set edges=false`` without the edge polish,
``--object OBJ.toml`` for another object of the recording's (the default: the built-in cube).

    python scripts/cube_heldout.py MODEL.onnx [--preset P] [--set NAME=VALUE ...] [--first 80] [--last 109] [--object O]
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
    ap.add_argument("--preset", default="s0.5-alone")
    ap.add_argument("--init", default="gt", choices=("gt", "pnp"))
    ap.add_argument("--object", default="cube")
    ap.add_argument("--set", dest="settings", action="append", default=[], metavar="NAME=VALUE")
    a = ap.parse_args()
    frames = [f for f in oovpipe.open(a.rec, max_frames=a.last + 1) if f.index >= a.first]
    settings = {"model": a.model, "init": a.init, **dict(s.split("=", 1) for s in a.settings)}
    tracker = oovpipe.Tracker(a.object, a.preset, settings)
    s = summarise(tracker.run(frames))["all"]
    print(json.dumps({"model": a.model, "object": a.object, "preset": a.preset, "settings": settings, "frames": f"{a.first}-{a.last}",
                      "tracked": s.get("tracked"), "rot_median_deg": s.get("rot_median_deg"),
                      "trans_median_pct": s.get("trans_median_pct"), "n": int(np.sum(s["frames"]))}))


if __name__ == "__main__":
    main()
