"""End-to-end fps of `track` on recordings/chair.mcap, per part, with and without Rerun logging
and with and without --overlap (the default: the next frame's networks and the logging in threads
beside the pose stage); the network time per frame against a bare ONNX Runtime loop over the very
inputs the tracker fed it; and the particle-filter step for 100 / 1,000 / 10,000 particles.
Prints JSON. Usage: python benchmarks/track.py [MODEL.onnx] [--frames N] [--quick]"""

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
from oovpipe.models import resolve_model
from oovpipe.objects import load_object
from oovpipe.pose.particle_filter import ParticleConfig, ParticleFilter
from oovpipe.pose.registry import make_stage
from oovpipe.tracking import Background, run_track

ap = argparse.ArgumentParser()
ap.add_argument("model", nargs="?", default=str(resolve_model("s0.5", "chair")))
ap.add_argument("--frames", type=int, default=300, help="the whole recording: its close-ups start near frame 160")
ap.add_argument("--in-view-model", default=str(resolve_model("s1", "chair")),
                help="the second network of track's default (--preset default) for the 'particle + in-view' rows")
ap.add_argument("--quick", action="store_true", help="only the default command's four rows and the particle step")
a = ap.parse_args()

obj = load_object("chair")
REC = "recordings/chair.mcap"
hm = OnnxHeatmapper(a.model, threads=2) if Path(a.model).exists() else OracleHeatmapper(obj)
in_view = OnnxHeatmapper(a.in_view_model, threads=2) if Path(a.in_view_model).exists() else None
# with --overlap and logging track runs each network on 1 thread (the stage and the logger need the other core)
hm1 = OnnxHeatmapper(a.model, threads=1) if Path(a.model).exists() else hm
in_view1 = OnnxHeatmapper(a.in_view_model, threads=1) if in_view is not None else None
out = {"model": a.model if Path(a.model).exists() else "oracle (model not found)", "frames": a.frames, "runs": []}
# warm-up (ONNX Runtime's first runs, the page cache), so that the first timed row is not penalised
run_track(McapSource(REC, max_frames=60), SwitchingHeatmapper(hm, obj, in_view), make_stage("particle"), obj)

# (tracker, refine, crop, in-view network, close-up weight, overlap)
rows = [("particle", None, "object", in_view, 2.0, True), ("particle", None, "object", in_view, 2.0, False)]
if not a.quick:
    rows += [("particle", None, "object", in_view, 0.0, False), ("particle", None, "object", None, 0.0, False),
             ("particle", None, "centre", None, 0.0, False), ("particle", False, "object", None, 0.0, False),
             ("optimise", None, "object", None, 0.0, False), ("pnp", None, "object", None, 0.0, False)]
inputs = []   # what the default row without overlap fed each network: for the bare ONNX Runtime loop
for tracker, refine, crop, second, support, overlap in rows:
    for log in (False, True):
        if (refine is False or crop == "centre" or tracker != "particle") and log:
            continue
        spy = not overlap and second is not None and support and not log
        for net in (hm, second if not overlap else None):
            if spy and isinstance(net, OnnxHeatmapper):
                net.run = (lambda run, net: lambda x: (inputs.append((net, x.copy())), run(x))[1])(net.run, net)
        # as track chooses: 1 thread per network with --overlap and logging, else 2
        main, second = (hm1, in_view1 if second is not None else None) if overlap and log else (hm, in_view if second is not None else None)
        composed = SwitchingHeatmapper(main, obj, second, SwitchingConfig(crop, obj.in_view_points, support, obj.hand_over))
        settings = {} if refine is None else {"refine": refine}
        with tempfile.TemporaryDirectory() as d:
            sinks = []
            if log:
                logger = RerunLogger(open_recording("save", str(Path(d) / "b.rrd")), obj)
                sinks = [Background(logger) if overlap else logger]
            t, c = time.perf_counter(), time.process_time()
            # end to end: MCAP reading and JPEG decoding are inside the timing
            rs = run_track(McapSource(REC, max_frames=a.frames), composed, make_stage(tracker, **settings), obj,
                           sinks=sinks, overlap=overlap)
            if log and overlap:
                sinks[0].close()
            wall, cpu = time.perf_counter() - t, time.process_time() - c
        for net in (hm, second):
            if net is not None:
                net.__dict__.pop("run", None)
        s = summarise(rs)
        name = tracker + (" --no-refine" if refine is False else "") + (" --crop centre" if crop == "centre" else "")
        if second is not None:
            name += " + in-view s1" + (" (the default)" if support else " --close-up-weight 0")
        if not overlap and tracker == "particle" and second is not None and support:
            name += " --no-overlap"
        out["runs"].append({"tracker": name, "overlap": overlap, "logging": log, "fps_end_to_end": len(rs) / wall,
                            "fps_per_cpu_s": len(rs) / cpu, "ms_per_frame": s["ms_per_frame"],
                            "tracked": s["all"].get("tracked")})
        if spy:
            out["network_ms_per_frame_in_track"] = s["ms_per_frame"]["heatmaps"]

if inputs:   # the same inputs through the bare sessions, one after the other, as the tracker ran them
    for net, x in inputs[:20]:
        net.session.run(None, {net.input_name: x})
    t = time.perf_counter()
    for net, x in inputs:
        net.session.run(None, {net.input_name: x})
    bare = 1000 * (time.perf_counter() - t) / a.frames
    out["network_ms_per_frame_bare_onnxruntime"] = bare
    out["network_in_track_over_bare"] = out["network_ms_per_frame_in_track"] / bare

frames = list(McapSource(REC, max_frames=a.frames))
f = frames[len(frames) // 2]
heat = hm(f)
steps = {}
for P in (100, 1000, 10000):
    pf = ParticleFilter(ParticleConfig(particles=P, refine=False))  # the filter alone
    pf.reset(f.camera, obj, f.gt)
    pf(f, heat)
    t = time.perf_counter()
    for _ in range(20):
        pf(f, heat)
    steps[str(P)] = 1000 * (time.perf_counter() - t) / 20
out["particle_step_ms"] = steps
print(json.dumps(out, indent=1))
