"""The pose stage alone: the default particle filter (Newton polish included, or not with
--no-refine) replayed over the heatmaps that track's default composition made of
recordings/chair.mcap, so that the networks and the frame decoding are out of the timing.
``--against DIR`` times another checkout's pose stage (DIR/oovpipe, e.g. a git worktree of an
older commit) on the same heatmaps in the same process, pass for pass in turn with this one, so
that the ratio holds on a noisy machine. Prints JSON: ms per frame of every pass, their medians,
the ratio this / other per pair of passes, and the share of frames tracked in the replay.
Usage: python benchmarks/pose_stage.py [--frames N] [--passes R] [--no-refine] [--against DIR]"""

import argparse
import importlib
import json
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from oovpipe.evaluate.tracking import TRACKED_ROT_DEG, TRACKED_TRANS_PCT, truth
from oovpipe.heatmaps.onnx import OnnxHeatmapper
from oovpipe.heatmaps.switching import SwitchingConfig, SwitchingHeatmapper
from oovpipe.io.mcap_source import McapSource
from oovpipe.models import resolve_model
from oovpipe.objects import load_object
from oovpipe.tracking import run_track

ap = argparse.ArgumentParser()
ap.add_argument("--frames", type=int, default=300)
ap.add_argument("--passes", type=int, default=6)
ap.add_argument("--no-refine", action="store_true", help="the filter alone, without the Newton polish")
ap.add_argument("--against", type=Path, help="a checkout whose pose stage to time beside this one")
a = ap.parse_args()


def package(name: str):
    """(make_stage, Heatmaps, load_object) of an importable package named ``name``."""
    return (importlib.import_module(f"{name}.pose.registry").make_stage,
            importlib.import_module(f"{name}.heatmaps.base").Heatmaps,
            importlib.import_module(f"{name}.objects").load_object)


def other_package(checkout: Path) -> str:
    """DIR/oovpipe copied as ``oovpipe_against`` (its own imports renamed), importable beside ours."""
    d = Path(tempfile.mkdtemp(prefix="oovpipe-against-"))
    shutil.copytree(checkout / "oovpipe", d / "oovpipe_against", ignore=shutil.ignore_patterns("__pycache__"))
    for f in (d / "oovpipe_against").rglob("*.py"):
        f.write_text(re.sub(r"\boovpipe(?=[. ])", "oovpipe_against", f.read_text()))
    sys.path.insert(0, str(d))
    return "oovpipe_against"


versions = {"this": package("oovpipe")}
if a.against is not None:
    versions["against"] = package(other_package(a.against))

obj = load_object("chair")
composed = SwitchingHeatmapper(OnnxHeatmapper(resolve_model("s0.5", "chair"), threads=2), obj,
                               OnnxHeatmapper(resolve_model("s1", "chair"), threads=2),
                               SwitchingConfig("object", obj.in_view_points, 2.0, obj.hand_over))
seen = []


class Keep:
    name = "keep"

    def __call__(self, frame, heat, est):
        seen.append((frame, heat))


run_track(McapSource("recordings/chair.mcap", max_frames=a.frames), composed, versions["this"][0]("particle"), obj,
          sinks=[Keep()])


def fresh(h, Heatmaps):
    """The same maps as that version's Heatmaps, without the framings cached by an earlier pass."""
    return Heatmaps(h.maps, h.s, h.N, h.A, tuple((fresh(m, Heatmaps), w) for m, w in h.support), h.role)


settings = {"refine": False} if a.no_refine else {}
times = {k: [] for k in versions}
tracked = {}
for _ in range(a.passes):
    for name, (make_stage, Heatmaps, load) in versions.items():
        stage, o = make_stage("particle", **settings), load("chair")
        stage.reset(seen[0][0].camera, o, None)
        heats = [fresh(h, Heatmaps) for _, h in seen]
        ok, t = [], time.perf_counter()
        for (frame, _), heat in zip(seen, heats):
            ok.append(stage(frame, heat).pose)
        times[name].append(1000 * (time.perf_counter() - t) / len(seen))
        errs = [truth(f, p, obj)[0] for (f, _), p in zip(seen, ok)]
        tracked[name] = float(np.mean([e is not None and e.rot_deg < TRACKED_ROT_DEG and e.trans_pct < TRACKED_TRANS_PCT
                                       for e in errs]))
out = {"frames": len(seen), "refine": not a.no_refine,
       **{f"{k}_ms_per_frame": v for k, v in times.items()},
       **{f"{k}_median_ms": float(np.median(v)) for k, v in times.items()},
       **{f"{k}_tracked_in_replay": v for k, v in tracked.items()}}
if a.against is not None:
    ratios = np.array(times["this"]) / np.array(times["against"])
    out.update({"against": str(a.against), "this_over_against": ratios.tolist(),
                "this_over_against_median": float(np.median(ratios))})
print(json.dumps(out, indent=1))
