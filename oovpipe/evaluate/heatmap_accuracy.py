"""``oovpipe evaluate-heatmaps``: PCK per visibility bin on test-pool views (in- and out-of-view
points separately) and the peak-value calibration."""

from __future__ import annotations

import time

import numpy as np

from oovpipe.evaluate.pck import on_canvas, pck_table, peak_errors
from oovpipe.evaluate.views import make_test_views
from oovpipe.geometry import apply_affine, in_image, project
from oovpipe.heatmaps.onnx import OnnxHeatmapper, images_to_input
from oovpipe.objects import load_object


def run_network(model: OnnxHeatmapper, images: np.ndarray, batch: int = 32, progress=None) -> np.ndarray:
    """[V x N x N x 3] uint8 -> [V x n x M x M] float32, in batches."""
    out = []
    for i in range(0, len(images), batch):
        out.append(model.run(images_to_input(images[i:i + batch])))
        if progress:
            progress(min(i + batch, len(images)))
    return np.concatenate(out)


def evaluate_heatmaps(model: OnnxHeatmapper, views: int = 500, seed: int = 0, progress=None) -> dict:
    obj = load_object(model.object_name)
    tv = make_test_views(obj, views, model.N, seed)
    t0 = time.perf_counter()
    maps = run_network(model, tv.images, progress=progress)
    ms = 1000 * (time.perf_counter() - t0) / len(tv.images)
    cam = tv.camera
    kp_in = np.stack([apply_affine(tv.A[i], project(cam, tv.pose(i), obj.keypoints)) for i in range(len(tv.images))])
    err, vals = peak_errors(maps, kp_in, model.s, model.N)
    inside = np.stack([in_image(k, model.N, model.N) for k in kp_in])
    canvas = on_canvas(kp_in, model.s, model.N, model.M)
    return {"model": str(model.path), "s": model.s, "views": len(tv.images), "ms_per_view": ms,
            "rows": pck_table(err, vals, inside, canvas, tv.visible, model.N)}
