"""A fleet's wall time: 8 recordings (the shipped four, twice) through ``oovpipe track`` in one
process, with ``--workers 2`` and with ``--ray`` (a new local Ray), in one run on the same load;
printed as JSON with each way's wall time, frames per second over the fleet and its speed-up over
one process. ``--no-log`` unless ``--log`` (then every recording writes its .rrd too).

    python benchmarks/fleet.py [--max-frames 300] [--workers 2] [--log] [--no-ray] [--set NAME=VALUE ...]

``--set`` goes to every track (e.g. ``--set overlap=false --set threads=1``: one core a recording,
where a fleet's workers are what spreads the work).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ("chair", "screen", "keyboard", "chessboard")


def run(recs: list[Path], out: Path, extra: list[str], a) -> dict:
    args = ["track", *map(str, recs), "--seed", "0", "--rrd", str(out), *extra]
    for setting in a.settings:
        args += ["--set", setting]
    if a.max_frames:
        args += ["--max-frames", str(a.max_frames)]
    if not a.log:
        args.append("--no-log")
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "oovpipe", *args], capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        sys.exit(f"oovpipe {' '.join(args)} failed ({r.returncode}):\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}")
    fleet = json.loads((out / "fleet.json").read_text())
    return {"wall_s": round(wall, 2), "fleet_wall_s": round(fleet["wall_s"], 2), "frames": fleet["frames"],
            "fps": round(fleet["frames"] / wall, 2),
            "tracked": {row["label"]: row["summary"]["all"].get("tracked") for row in fleet["recordings"]}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--max-frames", type=int, default=None, help="frames per recording [default: all 300]")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--log", action="store_true", help="log each recording to its .rrd as well")
    ap.add_argument("--no-ray", action="store_true", help="leave the Ray row out")
    ap.add_argument("--set", dest="settings", action="append", default=[], help="a track setting for every run")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="oovpipe-fleet-"))
    recs = []
    for copy in ("a", "b"):
        (tmp / copy).mkdir()
        for name in SHIPPED:
            shutil.copy(ROOT / "recordings" / f"{name}.mcap", tmp / copy / f"{name}.mcap")
            recs.append(tmp / copy / f"{name}.mcap")
    ways = {"one process": [], f"--workers {a.workers}": ["--workers", str(a.workers)]}
    if not a.no_ray:
        ways["--ray"] = ["--ray"]
    report = {"machine": os.uname().machine, "cpus": os.cpu_count(), "load_before": os.getloadavg()[0],
              "recordings": len(recs), "log": a.log, "settings": a.settings, "ways": {}}
    for i, (name, extra) in enumerate(ways.items()):
        report["ways"][name] = run(recs, tmp / f"out{i}", extra, a)
    one = report["ways"]["one process"]["wall_s"]
    report["speed_up_over_one_process"] = {name: round(one / w["wall_s"], 3) for name, w in report["ways"].items()
                                           if name != "one process"}
    tracked = {name: w["tracked"] for name, w in report["ways"].items()}
    report["same_tracked_shares"] = all(t == tracked["one process"] for t in tracked.values())
    print(json.dumps(report, indent=1))
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
