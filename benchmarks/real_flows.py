"""Speed of ``track`` on the real flows beside the synthetic chair, through the CLI as a user runs
it, printed as JSON: ms per frame of each part (heatmaps, pose, frame) and frames/s of

1. the shipped chair recording (the reference);
2. a real-pixel chessboard approach: ``oovpipe zoom`` of a photo (``--photos DIR --calib CAL``,
   e.g. ../shared/data/chessboard-photos), or ``recordings/chessboard.mcap`` without photos;
3. jumps: the photos as one recording (``record --images --ground-truth``: every frame a jump), or
   every 25th frame of ``recordings/chessboard.mcap`` without photos;

with the ratios the issue asks for (approach fps / chair fps, jump frame time / chair frame
time). ``--against DIR`` runs the same commands on another checkout (a git worktree of an older
commit) in turn with this one, so that the ratios compare on a noisy machine.

    python benchmarks/real_flows.py [--photos DIR --calib CAL] [--against DIR] [--passes 2]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def oovpipe(checkout: Path, *args) -> None:
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    r = subprocess.run([sys.executable, "-m", "oovpipe", *map(str, args)], capture_output=True, text=True, env=env,
                       cwd=checkout)
    if r.returncode != 0:
        sys.exit(f"oovpipe {' '.join(map(str, args))} ({checkout}) failed:\n{r.stderr[-2000:]}")


def jumps_recording(out: Path, every: int = 25) -> Path:
    """Every ``every``-th frame of the shipped chessboard recording: each frame a jump."""
    from oovpipe.io.mcap_sink import RecordingWriter
    from oovpipe.io.mcap_source import McapSource

    src = McapSource(ROOT / "recordings" / "chessboard.mcap")
    with RecordingWriter(out, {"object": "chessboard", "generator": "benchmarks/real_flows.py"}) as w:
        for k, f in enumerate(src):
            if k % every:
                continue
            if k == 0:
                w.calibration(f.camera, f.timestamp)
            w.image(f.image, f.timestamp)
            if f.gt is not None:
                w.pose(f.gt, f.timestamp)
    return out


def timed(checkout: Path, rec: Path, tmp: Path, extra: list[str]) -> dict:
    out = tmp / "summary.json"
    oovpipe(checkout, "track", rec, "--no-log", "--seed", "0", "--summary-json", out, *extra)
    s = json.loads(out.read_text())
    ms = s["ms_per_frame"]
    return {"frames": s["all"]["frames"], "tracked": s["all"].get("tracked"), "fps": round(1000 / ms["frame"], 2),
            **{f"ms_{k}": round(v, 2) for k, v in ms.items() if k in ("heatmaps", "pose", "frame")}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--photos", type=Path, help="a folder of chessboard photos (with --calib)")
    ap.add_argument("--calib", type=Path)
    ap.add_argument("--against", type=Path, help="another checkout to time in turn with this one")
    ap.add_argument("--passes", type=int, default=1)
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="oovpipe-flows-"))
    if a.photos is not None:
        photo = sorted(p for p in a.photos.iterdir() if p.suffix.lower() in (".jpg", ".png"))[0]
        approach = tmp / "approach.mcap"
        oovpipe(ROOT, "zoom", photo, "--calib", a.calib, "--out", approach)
        jumps = tmp / "photos.mcap"
        oovpipe(ROOT, "record", "--images", a.photos, "--calib", a.calib, "--object", "chessboard", "--ground-truth",
                "--out", jumps)
    else:
        approach, jumps = ROOT / "recordings" / "chessboard.mcap", jumps_recording(tmp / "jumps.mcap")
    flows = {"chair": (ROOT / "recordings" / "chair.mcap", []), "approach": (approach, []), "jumps": (jumps, [])}
    checkouts = {"this": ROOT, **({"against": a.against.resolve()} if a.against else {})}
    runs: dict = {name: {flow: [] for flow in flows} for name in checkouts}
    for _ in range(a.passes):
        for flow, (rec, extra) in flows.items():
            for name, checkout in checkouts.items():   # in turn: the same load on both
                runs[name][flow].append(timed(checkout, rec, tmp, extra))
    report: dict = {"approach": str(approach), "jumps": str(jumps), "machine": os.uname().machine,
                    "cpus": os.cpu_count(), "load": os.getloadavg()[0]}
    for name, by_flow in runs.items():
        best = {flow: min(rs, key=lambda r: r["ms_frame"]) for flow, rs in by_flow.items()}
        report[name] = {"flows": best,
                        "approach_fps_over_chair": round(best["approach"]["fps"] / best["chair"]["fps"], 3),
                        "jump_frame_over_chair_frame": round(best["jumps"]["ms_frame"] / best["chair"]["ms_frame"], 2)}
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
