"""A long run of `track`: does it leak? Synthesises a 10,000-frame chair recording into runs/ (once;
it is not shipped), tracks it with track's defaults (the shipped s0.5 model with s1 in view,
particle filter, Rerun logging to runs/), and samples the process's resident memory and the fps
every --every frames. Prints JSON: the samples, and the memory growth and fps drift between the
first and the last part of the run.

Usage: python benchmarks/long_track.py [--frames 10000] [--no-log] [--every 250]
Run it on a quiet machine: another job on the cores moves both curves."""

import argparse
import contextlib
import json
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
os.chdir(ROOT)   # runs/ is relative to the repository, as for `oovpipe track` (the models come from the package)

from oovpipe.commands.track_run import SinkOptions, SourceOptions, TrackOptions, run_track_command  # noqa: E402
from oovpipe.io.mcap_source import McapSource  # noqa: E402
from oovpipe.objects import load_object  # noqa: E402
from oovpipe.synth.sequence import synthesize  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--frames", type=int, default=10_000)
ap.add_argument("--trajectory", default="orbit", help="orbit: around the chair and in close, once over all frames")
ap.add_argument("--width", type=int, default=640)
ap.add_argument("--height", type=int, default=480)
ap.add_argument("--every", type=int, default=250, help="frames between samples")
ap.add_argument("--log", action=argparse.BooleanOptionalAction, default=True, help="log to Rerun (runs/*.rrd)")
ap.add_argument("--model", default="s0.5")
ap.add_argument("--tracker", default="particle")
a = ap.parse_args()


def rss_mb() -> float:
    """Resident memory of this process now (Linux: /proc/self/status VmRSS), MB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


rec = Path("runs") / f"long-chair-{a.trajectory}-{a.frames}-{a.width}x{a.height}.mcap"
synth_s = None   # the recording of an earlier run is reused
if not rec.exists():
    t = time.perf_counter()
    rec.parent.mkdir(parents=True, exist_ok=True)
    synthesize(load_object("chair"), rec, a.trajectory, a.frames, seed=3, width=a.width, height=a.height)
    synth_s = round(time.perf_counter() - t, 1)
assert len(McapSource(rec)) == a.frames


class Probe:
    """Stands in for track's progress bar, which it advances once per frame: samples memory and fps."""

    def __init__(self, every: int):
        self.every, self.n, self.samples = every, 0, []

    def __call__(self):
        return self

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def add_task(self, *args, **kwargs):   # the models are loaded, the first frame comes next
        self.t0 = self.last = time.perf_counter()
        self.samples.append({"frame": 0, "t_s": 0.0, "rss_mb": round(rss_mb(), 1), "fps": None})
        return 0

    def update(self, task, advance: int = 0, **kwargs):
        self.n += advance
        if advance and self.n % self.every == 0:
            now = time.perf_counter()
            self.samples.append({"frame": self.n, "t_s": round(now - self.t0, 2), "rss_mb": round(rss_mb(), 1),
                                 "fps": round(self.every / (now - self.last), 2)})
            self.last = now


probe = Probe(a.every)
rrd = Path("runs") / f"long-chair-{a.frames}.rrd"
with contextlib.redirect_stdout(sys.stderr):   # track's table and messages: stdout is the JSON's
    summary = run_track_command(TrackOptions(SourceOptions(rec), settings={"model": a.model, "tracker": a.tracker},
                                             sinks=SinkOptions(rrd, a.log)), probe)
s = probe.samples[1:]
k = max(1, len(s) // 5)   # the first and the last fifth of the run
frames = np.array([x["frame"] for x in s], float)
mem = np.array([x["rss_mb"] for x in s])
half = slice(len(s) // 2, None)   # the growth after the warm-up: slope over the second half
slope = float(np.polyfit(frames[half], mem[half], 1)[0] * 1000) if len(s) >= 4 else float("nan")
out = {"recording": str(rec), "frames": a.frames, "trajectory": a.trajectory, "size": f"{a.width}x{a.height}",
       "model": summary["model"], "tracker": a.tracker, "logging": a.log, "synth_s": synth_s,
       "rrd_mb": round(rrd.stat().st_size / 1e6, 1) if a.log and rrd.exists() else None,
       "tracked": summary["all"].get("tracked"), "fps_total": summary["fps"]["total"],
       "rss_mb_start": probe.samples[0]["rss_mb"], "rss_mb_first_part": float(mem[:k].mean()),
       "rss_mb_last_part": float(mem[-k:].mean()), "rss_mb_peak": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
       "rss_growth_mb_per_1000_frames_second_half": slope,
       "fps_first_part": float(np.mean([x["fps"] for x in s[:k]])), "fps_last_part": float(np.mean([x["fps"] for x in s[-k:]])),
       "samples": probe.samples}
print(json.dumps(out, indent=1))
