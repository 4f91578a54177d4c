"""Scoring a tracker against ground truth: the per-frame result, the sink that makes it, and the
summary (errors, the share of frames tracked, per visible-fraction bin) that ``track``, the
benchmarks and the tests print."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oovpipe.estimate import Estimate
from oovpipe.evaluate.bins import FRAMES
from oovpipe.frame import Frame
from oovpipe.geometry import TRACKED_ROT_DEG, TRACKED_TRANS_PCT, Pose, PoseError, pose_error, project, visible_fraction
from oovpipe.heatmaps.base import Heatmaps
from oovpipe.objects import ObjectModel


def truth(frame: Frame, pose: Pose | None, obj: ObjectModel) -> tuple[PoseError | None, float | None]:
    """(the error of ``pose`` against the frame's ground truth, the object's visible fraction
    there), each None without ground truth (or, the error, without a pose)."""
    if frame.gt is None:
        return None, None
    vis = visible_fraction(project(frame.camera, frame.gt, obj.keypoints), frame.camera.width, frame.camera.height)
    return (pose_error(pose, frame.gt, frame.camera, obj.keypoints) if pose is not None else None), vis


@dataclass(frozen=True)
class FrameResult:
    index: int
    timestamp: int
    pose: Pose | None          # the pipeline's pose (the previous one when the stage gave none)
    fresh: bool                # the stage produced this frame's pose itself
    error: PoseError | None
    visible: float | None      # ground-truth visible fraction
    score: float
    ess: float | None
    timings: dict              # seconds: heatmaps, pose, log
    reinit: bool
    lost: bool
    in_view_model: bool = False  # the heatmaps came from the in-view network (``SwitchingHeatmapper``)
    support: bool = False        # the in-view network's maps rode along as evidence

    @property
    def tracked(self) -> bool:
        e = self.error
        return e is not None and e.rot_deg < TRACKED_ROT_DEG and e.trans_pct < TRACKED_TRANS_PCT


class Scorer:
    """A sink: one ``FrameResult`` per frame in ``results``, scored against the frame's ground truth
    where it has one; ``on_result`` (e.g. a progress bar) sees each as it comes."""

    name = "score"

    def __init__(self, obj: ObjectModel, on_result=None):
        self.obj, self.on_result, self.results = obj, on_result, []

    def __call__(self, frame: Frame, heat: Heatmaps, est: Estimate) -> None:
        err, vis = truth(frame, est.pose, self.obj)
        r = FrameResult(frame.index, frame.timestamp, est.pose, est.fresh, err, vis, est.score,
                        est.diagnostics.particles.ess if est.diagnostics.particles is not None else None, est.timings, est.reinit, est.lost,
                        heat.role == "in_view", bool(heat.support))
        self.results.append(r)
        if self.on_result is not None:
            self.on_result(r)


def _stats(rs: list[FrameResult]) -> dict:
    errs = [r.error for r in rs if r.error is not None]
    n_gt = sum(r.visible is not None for r in rs)
    out = {"frames": len(rs)}
    if errs:
        rot = np.array([e.rot_deg for e in errs])
        tr = np.array([e.trans_pct for e in errs])
        rp = np.array([e.reproj_px for e in errs])
        out.update({"rot_median_deg": float(np.median(rot)), "rot_p95_deg": float(np.percentile(rot, 95)),
                    "trans_median_pct": float(np.median(tr)), "trans_p95_pct": float(np.percentile(tr, 95)),
                    "reproj_median_px": float(np.median(rp)), "reproj_p95_px": float(np.percentile(rp, 95))})
    if n_gt:
        out["tracked"] = float(sum(r.tracked for r in rs) / n_gt)
    return out


def summarise(results: list[FrameResult]) -> dict:
    """Frames, fps per part and in total, and with ground truth the error statistics and the
    share of frames tracked, overall and per visible-fraction bin (``bins.FRAMES``)."""
    parts = ("heatmaps", "pose", "log")
    total = {k: sum(r.timings.get(k, 0.0) for r in results) for k in parts}
    # the loop's own clock where it kept one (its parts may overlap in threads), else the parts' sum
    timed = all("frame" in r.timings for r in results) and results
    walls = [r.timings["frame"] if timed else sum(r.timings.get(k, 0.0) for k in parts) for r in results]
    wall = sum(walls)
    n = max(len(results), 1)
    out = {"all": _stats(results),
           "fps": {**{k: n / total[k] if total[k] else None for k in parts}, "total": n / wall if wall else None},
           "ms_per_frame": {**{k: 1000 * v / n for k, v in total.items()}, "frame": 1000 * wall / n},
           # the first frame's, which holds the detection over the whole frame (``heatmaps.search``)
           "ms_first_frame": 1000 * walls[0] if walls else 0.0,
           "reinits": int(sum(r.reinit for r in results)), "lost": int(sum(r.lost for r in results)),
           "in_view_model_frames": int(sum(r.in_view_model for r in results)),
           "support_frames": int(sum(r.support for r in results)),
           "bins": []}
    scored = [r for r in results if r.visible is not None]
    for label, sel in FRAMES.rows([r.visible for r in scored]):
        rs = [r for r, keep in zip(scored, sel) if keep]
        if rs:
            out["bins"].append({"visible": label, **_stats(rs)})
    return out
