"""The tracking loop: source -> heatmapper -> pose stage -> sinks. Each part is swappable: the
heatmapper takes (frame, prior pose), the stage (frame, heatmaps), each sink (frame, heatmaps,
estimate); scoring against ground truth is the last sink."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import replace

from oovpipe.evaluate.tracking import FrameResult, Scorer
from oovpipe.frame import Frame
from oovpipe.heatmaps.base import Heatmapper, Heatmaps
from oovpipe.heatmaps.switching import SwitchingHeatmapper
from oovpipe.objects import ObjectModel
from oovpipe.pose.base import Estimate, PoseStage


def run_track(frames: Iterable[Frame], heatmapper: SwitchingHeatmapper | Heatmapper, stage: PoseStage,
              obj: ObjectModel, init: str = "pnp", sinks: Iterable = (),
              on_result: Callable[[FrameResult], None] | None = None) -> list[FrameResult]:
    """Track ``frames``; returns the scored result of each. ``heatmapper``: a composed one, or a
    single network (which then runs alone, on the square around the object under the last pose).
    ``init``: ``pnp`` (the stage starts from the first frame's heatmaps) or ``gt`` (from the first
    frame's ground truth; only when asked for). ``sinks``: e.g. the Rerun logger and the MCAP
    estimate writer, each timed under its ``name``; ``on_result`` sees each frame's result."""
    if not isinstance(heatmapper, SwitchingHeatmapper):
        heatmapper = SwitchingHeatmapper(heatmapper, obj)
    if not stage.reads_support:
        heatmapper = heatmapper.without_support()
    scorer = Scorer(obj, on_result)
    prior = last = None
    for k, frame in enumerate(frames):
        if k == 0:
            stage.reset(frame.camera, obj, frame.gt if init == "gt" else None)
        t0 = time.perf_counter()
        heat = heatmapper(frame, prior)
        t1 = time.perf_counter()
        heat, est = _estimate(frame, heat, heatmapper, stage)
        timings = {"heatmaps": t1 - t0, "pose": time.perf_counter() - t1}
        est = replace(est, pose=est.pose if est.pose is not None else last, fresh=est.pose is not None, timings=timings)
        for sink in (*sinks, scorer):
            t = time.perf_counter()
            sink(frame, heat, est)
            timings[sink.name] = time.perf_counter() - t
        last = est.pose
        prior = None if est.lost else last   # after a loss the next frame starts from the centre square
    return scorer.results


def _estimate(frame: Frame, heat: Heatmaps, heatmapper: SwitchingHeatmapper, stage: PoseStage) -> tuple[Heatmaps, Estimate]:
    """The stage's estimate; where its evidence collapsed in the square around the prior pose, a
    second look at the centre square by a stage that can re-detect."""
    est = stage(frame, heat)
    if est.collapsed and hasattr(stage, "redetect"):
        centre = heatmapper.second_look(frame, heat)
        again = None if centre is None else stage.redetect(frame, centre, est)
        if again is not None:
            return centre, again
    return heat, est
