"""The tracking pipeline: source -> heatmapper -> pose stage -> sinks, and its summary."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace

import numpy as np

from oovpipe.frame import Frame
from oovpipe.geometry import Pose, PoseError, in_image, pose_error, project, visible_fraction
from oovpipe.heatmaps.base import Heatmapper, object_crop
from oovpipe.io.mcap_sink import TOPIC_ESTIMATE
from oovpipe.objects import ObjectModel
from oovpipe.pose.base import PoseStage

TRACKED_ROT_DEG = 5.0
TRACKED_TRANS_PCT = 5.0
CROPS = ("object", "centre")
VIS_BINS = ((0.8, 1.01, "0.8-1.0"), (0.6, 0.8, "0.6-0.8"), (0.4, 0.6, "0.4-0.6"), (0.2, 0.4, "0.2-0.4"),
            (0.0, 0.2, "<0.2"))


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
    in_view_model: bool = False  # the heatmaps came from the in-view model (``run_track``'s ``in_view``)
    support: bool = False        # the in-view model's maps supported --model's (``support_weight``)

    @property
    def tracked(self) -> bool:
        e = self.error
        return e is not None and e.rot_deg < TRACKED_ROT_DEG and e.trans_pct < TRACKED_TRANS_PCT


def run_track(frames: Iterable[Frame], heatmapper: Heatmapper, stage: PoseStage, obj: ObjectModel,
              init: str = "pnp", logger=None, writer=None, on_frame: Callable[[FrameResult], None] | None = None,
              crop: str = "object", in_view: Heatmapper | None = None, in_view_points: int = 4,
              support_weight: float = 0.0) -> list[FrameResult]:
    """Run the pipeline over ``frames``. ``init``: ``pnp`` (from the first frame's heatmap peaks)
    or ``gt`` (ground truth of the first frame; only when asked for explicitly).
    ``crop``: the network's input square: ``object`` (around the object under the previous pose
    while it is whole in the frame, and for the in-view network around its part in the frame, see
    ``object_crop``; the centre square otherwise, on the first frame and after a loss) or ``centre``.
    ``in_view``: a second network (an s = 1 model) that replaces ``heatmapper`` on the frames where
    at least ``in_view_points`` keypoints lie in the frame under the previous pose: s = 1 places
    the points it sees more precisely, s < 1 predicts the ones it does not. ``support_weight`` > 0:
    on the other frames (the close-ups, where fewer points lie in the frame) after the first, both
    run, and the in-view network's maps ride along as the heatmaps' ``support``, counting that many
    times in the evidence (the particle filter's weights; for a stage whose ``reads_support`` is
    False the second network does not run). On the chair recording (particle, 3 seeds, switch at
    4 points, the 10000-step chair s0.5) 1: 83.7-85.0% of the frames tracked, 2: 85.3-86.0%, 4:
    86.7-88.0%, against 70.3-72.0% without; the held-out keyboard recording 84.7-85.0 / 88.0-91.0 /
    64.7-74.7% against 81.0-81.7%.
    ``logger``: a RerunLogger or None; ``writer``: a RecordingWriter for estimates, or None."""
    if crop not in CROPS:
        raise ValueError(f"crop must be one of {CROPS}")
    results: list[FrameResult] = []
    last: Pose | None = None
    started = lost = False
    for frame in frames:
        if not started:
            stage.reset(frame.camera, obj, frame.gt if init == "gt" else None)
            started = True
        t0 = time.perf_counter()
        A, net, support = None, heatmapper, None
        if last is not None and not lost and (in_view is not None or crop == "object"):
            cam = frame.camera
            ahead = last.apply(obj.keypoints)[:, 2] > 0   # a point behind the camera: not in view (NaN)
            uv = np.where(ahead[:, None], project(cam, last, obj.keypoints), np.nan)
            if in_view is not None and in_image(uv, cam.width, cam.height).sum() >= in_view_points:
                net = in_view
            elif in_view is not None and support_weight > 0 and stage.reads_support:
                support = in_view
            if crop == "object":
                A = object_crop(uv, cam.width, cam.height, net.N, part=net is in_view)
        heat = net(frame, A)
        if support is not None:
            A_support = A if A is None or support.N == net.N else object_crop(uv, cam.width, cam.height, support.N)
            heat = replace(heat, support=support(frame, A_support), support_weight=support_weight)
        t1 = time.perf_counter()
        est = stage(frame, heat)
        if A is not None and est.extras.get("collapsed") and hasattr(stage, "redetect"):
            # the object may have jumped out of the square around its last pose: look at the centre
            heat_c = net(frame, None)
            again = stage.redetect(frame, heat_c, est)
            if again is not None:
                heat, est = heat_c, again
        t2 = time.perf_counter()
        pose = est.pose if est.pose is not None else last
        err = vis = None
        if frame.gt is not None:
            vis = visible_fraction(project(frame.camera, frame.gt, obj.keypoints), frame.camera.width, frame.camera.height)
            if pose is not None:
                err = pose_error(pose, frame.gt, frame.camera, obj.keypoints)
        timings = {"heatmaps": t1 - t0, "pose": t2 - t1}
        if logger is not None:
            logger.log_frame(frame, heat, pose, est.extras, err, vis, timings)
            timings["log"] = time.perf_counter() - t2
        if writer is not None and pose is not None:
            writer.pose(pose, frame.timestamp, topic=TOPIC_ESTIMATE)
        r = FrameResult(frame.index, frame.timestamp, pose, est.pose is not None, err, vis, est.score,
                        est.extras.get("ess"), timings, bool(est.extras.get("reinit")), bool(est.extras.get("lost")),
                        net is in_view, support is not None)
        results.append(r)
        last, lost = pose, r.lost
        if on_frame:
            on_frame(r)
    return results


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
    """Frames, fps per stage and in total, and with ground truth the error statistics and the
    share of frames tracked, overall and per visible-fraction bin."""
    total = {k: sum(r.timings.get(k, 0.0) for r in results) for k in ("heatmaps", "pose", "log")}
    wall = sum(total.values())
    n = max(len(results), 1)
    out = {"all": _stats(results),
           "fps": {"heatmaps": n / total["heatmaps"] if total["heatmaps"] else None,
                   "pose": n / total["pose"] if total["pose"] else None,
                   "log": n / total["log"] if total["log"] else None,
                   "total": n / wall if wall else None},
           "ms_per_frame": {k: 1000 * v / n for k, v in total.items()},
           "reinits": int(sum(r.reinit for r in results)), "lost": int(sum(r.lost for r in results)),
           "in_view_model_frames": int(sum(r.in_view_model for r in results)),
           "support_frames": int(sum(r.support for r in results)),
           "bins": []}
    for lo, hi, label in VIS_BINS:
        rs = [r for r in results if r.visible is not None and lo <= r.visible < hi]
        if rs:
            out["bins"].append({"visible": label, **_stats(rs)})
    return out
