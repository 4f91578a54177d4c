"""Frames/s of ``track`` (the default command, through the CLI) on each given recording beside the
shipped chair recording, in turn on the same load, best of ``--passes``; printed as JSON with each
recording's frame rate over the chair's (e.g. a real recording made by ``record --images ...
--poses ...``, whose frame rate the issue asks to be at least half the chair's), over all frames
and over those after the first (whose detection looks over the whole frame once); and each pass's
ratio of the two runs next to each other in time, with their median.

    python benchmarks/recordings.py runs/cube/cube.mcap [MORE.mcap ...] [--passes 2] [--set NAME=VALUE]
        [--object OBJECT]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def timed(rec: Path, out: Path, settings: list[str], obj: str | None = None) -> dict:
    args = ["track", str(rec), "--no-log", "--seed", "0", "--summary-json", str(out)] + (["--object", obj] if obj else [])
    for s in settings:
        args += ["--set", s]
    r = subprocess.run([sys.executable, "-m", "oovpipe", *args], capture_output=True, text=True, cwd=ROOT)
    if r.returncode != 0:
        sys.exit(f"oovpipe {' '.join(args)} failed:\n{r.stderr[-2000:]}")
    s = json.loads(out.read_text())
    ms, n = s["ms_per_frame"], s["all"]["frames"]
    rest = (ms["frame"] * n - s["ms_first_frame"]) / max(n - 1, 1)   # the frames after the first's detection
    return {"frames": n, "tracked": s["all"].get("tracked"), "fps": round(1000 / ms["frame"], 2),
            "fps_after_first": round(1000 / rest, 2), "ms_first_frame": round(s["ms_first_frame"], 1),
            **{f"ms_{k}": round(v, 2) for k, v in ms.items() if k in ("heatmaps", "pose", "frame")}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("recordings", nargs="+", type=Path)
    ap.add_argument("--passes", type=int, default=2)
    ap.add_argument("--set", dest="settings", action="append", default=[], help="passed to track for the recordings")
    ap.add_argument("--object", help="passed to track for the recordings (default: the recording's own)")
    a = ap.parse_args()
    out = Path(tempfile.mkdtemp(prefix="oovpipe-recordings-")) / "summary.json"
    flows = {"chair": (ROOT / "recordings" / "chair.mcap", [], None)} | {str(r): (r.resolve(), a.settings, a.object)
                                                                         for r in a.recordings}
    runs: dict = {name: [] for name in flows}
    for _ in range(a.passes):
        for name, (rec, settings, obj) in flows.items():
            runs[name].append(timed(rec, out, settings, obj))
    best = {name: min(rs, key=lambda r: r["ms_frame"]) for name, rs in runs.items()}
    per_pass = {name: [r["fps"] / c["fps"] for r, c in zip(rs, runs["chair"])] for name, rs in runs.items() if name != "chair"}
    report = {"machine": os.uname().machine, "cpus": os.cpu_count(), "load": os.getloadavg()[0], "flows": best,
              "fps_over_chair": {name: round(b["fps"] / best["chair"]["fps"], 3) for name, b in best.items()
                                 if name != "chair"},
              "fps_after_first_over_chair": {name: round(b["fps_after_first"] / best["chair"]["fps_after_first"], 3)
                                             for name, b in best.items() if name != "chair"},
              # each pass's ratio of runs next to each other in time, and their median: steadier than
              # the bests where the machine's speed drifts between passes
              "fps_over_chair_per_pass": {name: [round(x, 3) for x in r] for name, r in per_pass.items()},
              "fps_over_chair_median": {name: round(float(np.median(r)), 3) for name, r in per_pass.items()}}
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
