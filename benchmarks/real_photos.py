"""The real-photo measurements of the chessboard, through the CLI as a user runs it, printed as JSON:

1. ``oovpipe compare MODELS --photos DIR --calib CAL --polish`` (views cut from the labelled photos; the
   findchessboard-pnp, oracle and epnp-gt rows beside the models): success per visibility bin;
2. ``oovpipe record --images DIR --ground-truth`` then ``oovpipe track`` by default: the photos as
   one sequence, every photo a jump;
3. ``oovpipe zoom`` approaches into some of the photos, each tracked by default.

    python benchmarks/real_photos.py --photos DIR --calib CAL.yaml [--views 350] [--zooms 4] [--models s0.5 s1]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path


def oovpipe(*args) -> subprocess.CompletedProcess:
    r = subprocess.run([sys.executable, "-m", "oovpipe", *map(str, args)], capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"oovpipe {' '.join(map(str, args))} failed:\n{r.stderr}")
    return r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--photos", type=Path, required=True)
    ap.add_argument("--calib", type=Path, required=True)
    ap.add_argument("--object", default="chessboard")
    ap.add_argument("--models", nargs="+", default=["s0.5", "s1"])
    ap.add_argument("--views", type=int, default=350)
    ap.add_argument("--zooms", type=int, default=4, help="approach recordings, from every k-th photo")
    ap.add_argument("--out", type=Path, default=Path("runs/real-photos"))
    ap.add_argument("--track-args", default="", help="extra options for every track run, e.g. '--seed 1'")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    report: dict = {"photos": str(a.photos), "calib": str(a.calib), "object": a.object}

    cmp_out = a.out / "compare"
    oovpipe("compare", *a.models, "--object", a.object, "--photos", a.photos, "--calib", a.calib,
            "--views", a.views, "--polish", "--out", cmp_out)
    res = json.loads((cmp_out / "results.json").read_text())
    report["compare"] = {name: {r["visible"]: {"success": r["success"], "rot_deg": r["rot_deg"],
                                               "trans_pct": r["trans_pct"], "views": r["views"]} for r in m["rows"]}
                         for name, m in res["models"].items()}

    rec = a.out / "photos.mcap"
    oovpipe("record", "--images", a.photos, "--calib", a.calib, "--out", rec, "--object", a.object, "--ground-truth")
    summ = a.out / "track-photos.json"
    oovpipe("track", rec, "--no-log", "--summary-json", summ, *a.track_args.split())
    report["track_photos"] = json.loads(summ.read_text())["all"]

    photos = sorted(p for p in a.photos.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png"))
    step = max(1, len(photos) // max(a.zooms, 1))
    report["zoom"] = {}
    for k, p in enumerate(photos[::step][:a.zooms]):
        z = a.out / f"zoom-{p.stem}.mcap"
        oovpipe("zoom", p, "--calib", a.calib, "--object", a.object, "--out", z, "--seed", k, "--overwrite")
        summ = a.out / f"track-zoom-{p.stem}.json"
        oovpipe("track", z, "--no-log", "--summary-json", summ, *a.track_args.split())
        s = json.loads(summ.read_text())
        report["zoom"][p.stem] = {"tracked": s["all"].get("tracked"),
                                  "bins": {b["visible"]: b.get("tracked") for b in s["bins"]}}
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
