"""End-to-end fps of `track` on recordings/chair.mcap with the lite model, per stage, with and
without Rerun logging; and particle-filter step time for 100 / 1,000 / 10,000 particles.
Prints JSON. Usage: python benchmarks/track.py [MODEL.onnx] [--frames N]"""

import argparse
import json
import tempfile
import time
from pathlib import Path

from oovpipe.evaluate.tracking import summarise
from oovpipe.heatmaps.onnx import OnnxHeatmapper
from oovpipe.heatmaps.oracle import OracleHeatmapper
from oovpipe.heatmaps.switching import SwitchingConfig, SwitchingHeatmapper
from oovpipe.io.mcap_source import McapSource
from oovpipe.io.rerun_log import RerunLogger, open_recording
from oovpipe.objects import load_object
from oovpipe.pose.particle_filter import ParticleConfig, ParticleFilter
from oovpipe.pose.registry import make_stage
from oovpipe.tracking import run_track

ap = argparse.ArgumentParser()
ap.add_argument("model", nargs="?", default="models/chair_s0.5.onnx")
ap.add_argument("--frames", type=int, default=300, help="the whole recording: its close-ups start near frame 160")
ap.add_argument("--in-view-model", default="models/chair_s1.onnx",
                help="the second network of track's default (--in-view-model auto) for the 'particle + in-view' rows")
a = ap.parse_args()

obj = load_object("chair")
frames = list(McapSource("recordings/chair.mcap", max_frames=a.frames))
hm = OnnxHeatmapper(a.model, threads=2) if Path(a.model).exists() else OracleHeatmapper(obj)
in_view = OnnxHeatmapper(a.in_view_model, threads=2) if Path(a.in_view_model).exists() else None
out = {"model": a.model if Path(a.model).exists() else "oracle (model not found)", "frames": len(frames), "runs": []}
# warm-up (ONNX Runtime's first runs, the page cache), so that the first timed row is not penalised
run_track(McapSource("recordings/chair.mcap", max_frames=60), hm, make_stage("particle"), obj)
rows = [("particle", None, "object", None, 0.0), ("particle", None, "centre", None, 0.0),
        ("particle", False, "object", None, 0.0), ("optimise", None, "object", None, 0.0), ("pnp", None, "object", None, 0.0)]
if in_view is not None:   # track's default: s1 while 4+ keypoints are in the frame, beside s0.5 in the close-ups
    rows[1:1] = [("particle", None, "object", in_view, 2.0), ("particle", None, "object", in_view, 0.0)]
for tracker, refine, crop, second, support in rows:
    for log in (False, True):
        if (refine is False or crop == "centre") and log:
            continue
        logger = None
        with tempfile.TemporaryDirectory() as d:
            if log:
                logger = RerunLogger(open_recording("save", str(Path(d) / "b.rrd")), obj)
            composed = SwitchingHeatmapper(hm, obj, second, SwitchingConfig(crop, obj.in_view_points, support))
            settings = {} if refine is None else {"refine": refine}
            t, c = time.perf_counter(), time.process_time()
            # end to end: MCAP reading and JPEG decoding are inside the timing
            rs = run_track(McapSource("recordings/chair.mcap", max_frames=a.frames), composed, make_stage(tracker, **settings),
                           obj, sinks=[logger] if logger else [])
            wall, cpu = time.perf_counter() - t, time.process_time() - c
        s = summarise(rs)
        name = tracker + (" --no-refine" if refine is False else "") + (" --crop centre" if crop == "centre" else "")
        if second is not None:
            name += " + in-view s1" + (" (the default)" if support else " --close-up-weight 0")
        out["runs"].append({"tracker": name, "logging": log, "fps_end_to_end": len(frames) / wall,
                            "fps_per_cpu_s": len(frames) / cpu,
                            "ms_per_frame": s["ms_per_frame"], "tracked": s["all"].get("tracked")})
f = frames[len(frames) // 2]
heat = hm(f)
steps = {}
for P in (100, 1000, 10000):
    pf = ParticleFilter(ParticleConfig(particles=P, refine=False))  # the filter alone
    pf.reset(f.camera, obj, f.gt)
    pf(f, heat)
    t = time.perf_counter()
    for _ in range(10):
        pf(f, heat)
    steps[str(P)] = 1000 * (time.perf_counter() - t) / 10
out["particle_step_ms"] = steps
print(json.dumps(out, indent=1))
