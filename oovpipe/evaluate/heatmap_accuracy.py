"""``oovpipe evaluate-heatmaps``: PCK per visibility bin on test-pool views (in- and out-of-view
points separately) and the peak-value calibration; or the same on the frames of a recording with
ground truth, i.e. on what the tracker sees."""

from __future__ import annotations

import time

import numpy as np

from oovpipe.evaluate.bins import FRAMES
from oovpipe.evaluate.pck import on_canvas, pck_table, peak_errors
from oovpipe.evaluate.views import make_test_views
from oovpipe.geometry import apply_affine, in_image, project
from oovpipe.heatmaps.switching import SwitchingHeatmapper
from oovpipe.objects import load_object
from oovpipe.pose.symmetry import canonical, symmetrized


def run_network(model: SwitchingHeatmapper, images: np.ndarray, batch: int = 32, progress=None) -> np.ndarray:
    """[V x N x N x 3] uint8 -> [V x n x M x M] float32, in batches."""
    out = []
    for i in range(0, len(images), batch):
        out.append(model.run_views(images[i:i + batch]))
        if progress:
            progress(min(i + batch, len(images)))
    return np.concatenate(out)


def evaluate_heatmaps(model: SwitchingHeatmapper, views: int = 500, seed: int = 0, progress=None, obj=None,
                      tv=None) -> dict:
    """PCK on ``views`` test views of ``obj`` (default: the model's built-in object), or on the
    given view set ``tv`` (e.g. views cut from photos)."""
    obj = obj or load_object(model.object_name)
    tv = tv if tv is not None else make_test_views(obj, views, model.N, seed)
    t0 = time.perf_counter()
    maps = run_network(model, tv.images, progress=progress)
    ms = 1000 * (time.perf_counter() - t0) / len(tv.images)
    cam = tv.camera
    # a symmetric object's network labels its points canonically (``pose.symmetry.canonical``): so does its score
    kp_in = np.stack([canonical(apply_affine(tv.A[i], project(cam, tv.pose(i), obj.keypoints)), obj.symmetry)
                      for i in range(len(tv.images))])
    rows, _, _ = _table(model, maps, kp_in, tv.visible)
    return {"model": str(model.path), "s": model.s, "views": len(tv.images), "ms_per_view": ms, "rows": rows}


def _table(model: SwitchingHeatmapper, maps: np.ndarray, kp_in: np.ndarray, vis: np.ndarray):
    """(rows of ``pck_table``, peak values [V x n], on-canvas mask [V x n]) for maps against the
    true input px of their points."""
    err, vals = peak_errors(maps, kp_in, model.s, model.N)
    inside = np.stack([in_image(k, model.N, model.N) for k in kp_in])
    canvas = on_canvas(kp_in, model.s, model.N, model.M)
    return pck_table(err, vals, inside, canvas, vis, model.N), vals, canvas


def evaluate_recording(model: SwitchingHeatmapper, src, progress=None, obj=None) -> dict:
    """The same table on every frame of a recording with ground truth (an ``McapSource``); the
    visible fraction is the frame's, "in" means inside the network's input square (the frame's
    centre crop). Per bin also ``gt_optimum_tracked``: the share of frames where minimising the
    heatmap cost (the optimiser's, coarse to fine) *from the true pose* ends within the tracked
    limits (5 deg, 5%): about the most a tracker can hold with these heatmaps. A bin low there is
    lost by the network; a bin high there but badly tracked, by the tracker. It is optimistic
    where the maps are weak: a flat cost holds any start, the truth included; and for coplanar
    keypoints (a keyboard's corners) seen whole the cost's minimum slides along the target's tilt,
    which is why the particle filter does not polish there: for those it is no bound."""
    from oovpipe.errors import UserError
    from oovpipe.evaluate.tracking import TRACKED_ROT_DEG, TRACKED_TRANS_PCT
    from oovpipe.geometry import pose_error, visible_fraction
    from oovpipe.pose.optimiser import refine
    from oovpipe.pose.registry import stage_config

    path = src.path
    obj = obj or load_object(model.object_name)
    maps, kp, vis, held = [], [], [], []
    cfg = stage_config("optimise", {})   # the optimise stage's config, as track builds it
    spent = 0.0   # in the network (and its crop), not in the cost minimisation
    for i, f in enumerate(src):
        if f.gt is None:
            raise UserError(f"{path}: frame {f.index} has no ground-truth pose; evaluate on a recording made by 'oovpipe synth'")
        t0 = time.perf_counter()
        h = model(f)
        spent += time.perf_counter() - t0
        g = project(f.camera, f.gt, obj.keypoints)
        maps.append(h.maps)
        kp.append(canonical(apply_affine(h.A, g), obj.symmetry))
        vis.append(visible_fraction(g, f.camera.width, f.camera.height))
        best, _ = refine(symmetrized(h, obj), f.camera, obj, f.gt, cfg, (3.0, 1.0))
        e = pose_error(best, f.gt, f.camera, obj.keypoints)
        held.append(e.rot_deg < TRACKED_ROT_DEG and e.trans_pct < TRACKED_TRANS_PCT)
        if progress:
            progress(i + 1)
    if not maps:
        raise UserError(f"{path}: no frames")
    ms = 1000 * spent / len(maps)
    vis, held = np.array(vis), np.array(held)
    rows, vals, canvas = _table(model, np.stack(maps), np.stack(kp), vis)
    off = ~canvas
    for row, (_, frames) in zip(rows, FRAMES.rows(vis)):
        sel = frames[:, None] & off
        # an off-canvas point's label is an empty map: how weak the network's map is there
        row["off_points"] = int(sel.sum())
        row["off_peak"] = float(vals[sel].mean()) if sel.any() else float("nan")
        row["gt_optimum_tracked"] = float(held[frames].mean()) if frames.any() else float("nan")
    return {"model": str(model.path), "s": model.s, "recording": str(path), "views": len(maps), "ms_per_view": ms,
            "rows": rows, "gt_optimum_tracked": float(held.mean())}
