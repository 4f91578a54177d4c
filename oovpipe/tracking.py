"""The tracking loop: source -> heatmapper -> pose stage -> sinks. ``Tracker`` is the loop's
state and parts, for a user's own loop (``tracker(image, camera)`` per frame) and for ``track``
(``tracker.run(frames)``, with the next frame's networks in a thread beside the stage). Each
part is swappable: the heatmapper takes (frame, prior pose), the stage (frame, heatmaps), each
sink (frame, heatmaps, estimate); scoring against ground truth is the last sink."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import replace
from pathlib import Path

import numpy as np

from oovpipe.estimate import Estimate
from oovpipe.evaluate.tracking import FrameResult, Scorer
from oovpipe.frame import Frame
from oovpipe.geometry import Camera, Pose
from oovpipe.heatmaps.base import Heatmapper, Heatmaps
from oovpipe.heatmaps.switching import SwitchingHeatmapper
from oovpipe.io.undistort import Undistortion
from oovpipe.objects import ObjectModel
from oovpipe.pose.base import PoseStage


class Tracker:
    """Camera pose of a known object, frame by frame.

    ``Tracker("chair")``: the object (a built-in name, a TOML file or an ``ObjectModel``) with the
    preset's networks and pose stage; ``settings`` (and keyword arguments, for names without a dot)
    set any field as ``track --set NAME=VALUE`` does (``particles=500``, ``{"polish.iterations": 5}``);
    ``config``: a resolved ``TrackConfig`` instead of the three (``oovpipe.config.resolve``);
    ``models``: folders searched first for model names (then ``OOVPIPE_MODELS``, then the shipped
    models); ``sinks``: e.g. ``RerunSink("run.rrd")``,
    each called with every frame; ``networks``: networks loaded by earlier trackers, by (file,
    threads), shared and added to (``HeatmapperChoice.build``). ``tracker(image, camera)`` ->
    ``Estimate`` (``pose``: T_cam_obj or None, ``score``, ``lost``, ``reinit``: started afresh,
    i.e. (re-)detected, this frame).
    """

    def __init__(self, object: str | Path | ObjectModel = "chair", preset: str = "default",
                 settings: dict | None = None, *, config=None, models: str | Path | Iterable = (),
                 sinks: Iterable = (), where: str = "the input", networks: dict | None = None, **options):
        from oovpipe.config import resolve
        from oovpipe.heatmaps.switching import HeatmapperChoice
        from oovpipe.objects import load_object
        from oovpipe.pose.registry import TRACKERS

        obj = object if isinstance(object, ObjectModel) else load_object(object)
        cfg = config if config is not None else resolve(obj, preset, {**(settings or {}), **options})
        threads = cfg.threads or 2
        dirs = (Path(models),) if isinstance(models, (str, Path)) else tuple(Path(m) for m in models)
        heatmapper = HeatmapperChoice("default", cfg.model, cfg.in_view_model, cfg.oracle, threads, dirs, cfg.turns).build(
            obj, cfg.switching, where, networks=networks)
        self._setup(obj, heatmapper, TRACKERS[cfg.tracker][0](cfg.stage), cfg.init, sinks)
        self.config = cfg

    @classmethod
    def from_parts(cls, obj: ObjectModel, heatmapper: SwitchingHeatmapper | Heatmapper, stage: PoseStage,
                   init: str = "pnp", sinks: Iterable = ()) -> Tracker:
        """A tracker of ready parts; a single network runs alone, on the square around the object
        under the last pose."""
        self = cls.__new__(cls)
        self._setup(obj, heatmapper, stage, init, sinks)
        self.config = None
        return self

    def _setup(self, obj, heatmapper, stage, init, sinks) -> None:
        if not isinstance(heatmapper, SwitchingHeatmapper):
            heatmapper = SwitchingHeatmapper(heatmapper, obj)
        if not stage.reads_support:
            heatmapper = heatmapper.without_support()
        self.object, self.heatmapper, self.stage, self.init = obj, heatmapper, stage, init
        self.sinks = list(sinks)
        for sink in self.sinks:
            if hasattr(sink, "open"):
                sink.open(obj)
        self.count, self.last, self.prior = 0, None, None
        self._undistort = Undistortion()

    def heatmaps(self, frame: Frame, prior: Pose | None = None) -> Heatmaps:
        """The frame's heatmaps, the network and its input square chosen under ``prior``."""
        return self.heatmapper(frame, prior)

    def __call__(self, image: np.ndarray, camera: Camera, timestamp: int | None = None, gt: Pose | None = None) -> Estimate:
        """One frame: ``image`` [H x W x 3] uint8 RGB (or [H x W] gray), ``camera`` its pinhole or
        distorted camera (the image is undistorted first), ``timestamp`` ns (default: the frame count)."""
        image = np.asarray(image)
        if image.ndim == 2:
            image = np.repeat(image[:, :, None], 3, axis=2)
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f"image must be [H x W x 3] (or [H x W]) uint8, not {image.shape} {image.dtype}")
        frame = self._undistort(Frame(self.count, self.count if timestamp is None else int(timestamp), image, camera, gt))
        t = time.perf_counter()
        heat = self.heatmaps(frame, self.prior)
        return self._step(frame, heat, {"heatmaps": time.perf_counter() - t})

    def _step(self, frame: Frame, heat: Heatmaps, timings: dict, sinks: Iterable = ()) -> Estimate:
        if self.count == 0:
            self.stage.reset(frame.camera, self.object, frame.gt if self.init == "gt" else None)
        t1 = time.perf_counter()
        heat, est = _estimate(frame, heat, self.heatmapper, self.stage)
        timings["pose"] = time.perf_counter() - t1
        est = replace(est, pose=est.pose if est.pose is not None else self.last, fresh=est.pose is not None,
                      timings=timings)
        for sink in (*self.sinks, *sinks):
            t = time.perf_counter()
            sink(frame, heat, est)
            timings[sink.name] = time.perf_counter() - t
        self.count += 1
        self.last = est.pose
        self.prior = None if est.lost else est.pose   # after a loss: the centre square
        return est

    def run(self, frames: Iterable[Frame], sinks: Iterable = (), on_result: Callable[[FrameResult], None] | None = None,
            overlap: bool = False) -> list[FrameResult]:
        """Track ``frames`` (each with a pinhole camera: a source's undistorted frames); returns the
        scored result of each. ``sinks``: for this run, beside the tracker's own; ``on_result`` sees
        each frame's result. ``overlap``: read frame k + 1 and run its networks in a second thread
        while the stage and the sinks work on frame k (two cores); its prior is then the pose of
        frame k - 1, one frame older."""
        scorer = Scorer(self.object, on_result)
        with _Ahead(frames, self.heatmaps, overlap) as ahead:
            ahead.prior = self.prior
            for frame, heat, t_heat in ahead:
                est = self._step(frame, heat, {"heatmaps": t_heat}, (*sinks, scorer))
                ahead.prior = self.prior
                est.timings["frame"] = ahead.tick()
        return scorer.results

    def close(self) -> None:
        """Close the sinks that have a ``close`` (a Rerun file is finished then)."""
        for sink in self.sinks:
            if hasattr(sink, "close"):
                sink.close()

    def __enter__(self) -> Tracker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def run_track(frames: Iterable[Frame], heatmapper: SwitchingHeatmapper | Heatmapper, stage: PoseStage,
              obj: ObjectModel, init: str = "pnp", sinks: Iterable = (),
              on_result: Callable[[FrameResult], None] | None = None, overlap: bool = False) -> list[FrameResult]:
    """Track ``frames`` with ready parts (``Tracker.from_parts(...).run``). ``init``: ``pnp`` (the
    stage starts from the first frame's heatmaps) or ``gt`` (from the first frame's ground truth;
    only when asked for). ``sinks``: e.g. the Rerun logger and the MCAP estimate writer."""
    return Tracker.from_parts(obj, heatmapper, stage, init).run(frames, sinks, on_result, overlap)


class _Ahead:
    """The frames with their heatmaps, each under the prior pose set last (``prior``); with
    ``overlap`` the next frame is read and its heatmaps made in a worker thread meanwhile.
    ``tick()``: the wall time since the previous tick (the loop's time per frame)."""

    def __init__(self, frames: Iterable[Frame], heatmaps: Callable[[Frame, Pose | None], Heatmaps], overlap: bool):
        self.frames, self.heatmaps, self.overlap = iter(frames), heatmaps, overlap
        self.prior, self.pool, self.last_tick = None, None, None

    def __enter__(self) -> _Ahead:
        if self.overlap:   # (reading ahead in a third thread as well measured slower on 2 cores)
            from concurrent.futures import ThreadPoolExecutor

            self.pool = ThreadPoolExecutor(1, thread_name_prefix="oovpipe-heatmaps")
        return self

    def __exit__(self, *exc) -> None:
        if self.pool is not None:   # the worker finishes the frame it is on; nothing new starts
            self.pool.shutdown(wait=True, cancel_futures=True)

    def _next(self, prior):
        frame = next(self.frames, None)
        if frame is None:
            return None
        t = time.perf_counter()
        heat = self.heatmaps(frame, prior)
        return frame, heat, time.perf_counter() - t

    def tick(self) -> float:
        now = time.perf_counter()
        dt, self.last_tick = now - self.last_tick, now
        return dt

    def __iter__(self):
        self.last_tick = time.perf_counter()
        if self.pool is None:
            while (got := self._next(self.prior)) is not None:
                yield got
            return
        pending = self.pool.submit(self._next, self.prior)
        while (got := pending.result()) is not None:
            pending = self.pool.submit(self._next, self.prior)   # this frame's pose is not known yet
            yield got


class Background:
    """A sink run in its own thread (e.g. the Rerun logger: its image encoding then overlaps the
    next frame's work); ``close()`` waits until every frame handed to it is done. Its time per
    frame is added to the frame's timings under the sink's name when done."""

    def __init__(self, sink, depth: int = 4):
        import queue
        import threading

        self.sink, self.name = sink, sink.name + "_enqueue"
        self.queue: queue.Queue = queue.Queue(depth)
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, name=f"oovpipe-{sink.name}", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while (item := self.queue.get()) is not None:
            frame, heat, est = item
            t = time.perf_counter()
            try:
                if self.error is None:
                    self.sink(frame, heat, est)
            except BaseException as e:   # reported by the loop's thread, at the next frame or at close
                self.error = e
            est.timings[self.sink.name] = est.timings.get(self.sink.name, 0.0) + time.perf_counter() - t

    def __call__(self, frame: Frame, heat: Heatmaps, est: Estimate) -> None:
        if self.error is not None:
            raise self.error
        self.queue.put((frame, heat, est))

    def close(self) -> None:
        """Wait for the frames handed over, then close the sink itself where it has a ``close``."""
        self.queue.put(None)
        self.thread.join()
        if self.error is not None:
            raise self.error
        if hasattr(self.sink, "close"):
            self.sink.close()


def _estimate(frame: Frame, heat: Heatmaps, heatmapper: SwitchingHeatmapper, stage: PoseStage) -> tuple[Heatmaps, Estimate]:
    """The stage's estimate; where its evidence collapsed in the square around the prior pose, a
    second look (the centre square, or the search's best square), which the stage may re-detect on."""
    est = stage(frame, heat)
    if est.collapsed:
        centre = heatmapper.second_look(frame, heat, est.pose)
        again = None if centre is None else stage.redetect(frame, centre, est)
        if again is not None:
            return centre, again
    return heat, est
