"""Renders per second at 256x256 on one core (chair, screen, keyboard), full renderer and the
training path (cached full view + warpAffine composite). Prints JSON."""

import json
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from oovpipe.geometry import Camera  # noqa: E402
from oovpipe.objects import load_object  # noqa: E402
from oovpipe.synth.render import render  # noqa: E402
from oovpipe.synth.views import make_view, random_viewpoint, render_full_views  # noqa: E402

cv2.setNumThreads(1)


def rate(fn, n):
    """Calls per second of CPU time (robust to other load on a shared machine) and of wall time."""
    fn()
    t, c = time.perf_counter(), time.process_time()
    for _ in range(n):
        fn()
    return {"per_cpu_s": n / (time.process_time() - c), "per_wall_s": n / (time.perf_counter() - t)}


out = {"threads": 1}
rng = np.random.default_rng(0)
cam = Camera.from_fov(256, 256, 60)
for name in ("chair", "screen", "keyboard"):
    obj = load_object(name)
    poses = [random_viewpoint(obj, rng, cam) for _ in range(50)]
    it = iter(range(10**9))
    out[f"{name}_renders_per_s_256"] = rate(lambda: render(obj, cam, poses[next(it) % 50], rng), 100)
fulls = render_full_views(load_object("chair"), 20, 0)
out["chair_training_views_per_s_128"] = rate(lambda: make_view(fulls, int(rng.integers(20)), 128, rng, "train",
                                                               target_vis=rng.uniform(0.25, 1)), 300)
print(json.dumps(out, indent=1))
