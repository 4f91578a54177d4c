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
              on_result: Callable[[FrameResult], None] | None = None, overlap: bool = False) -> list[FrameResult]:
    """Track ``frames``; returns the scored result of each. ``heatmapper``: a composed one, or a
    single network (which then runs alone, on the square around the object under the last pose).
    ``init``: ``pnp`` (the stage starts from the first frame's heatmaps) or ``gt`` (from the first
    frame's ground truth; only when asked for). ``sinks``: e.g. the Rerun logger and the MCAP
    estimate writer, each timed under its ``name``; ``on_result`` sees each frame's result.
    ``overlap``: read frame k + 1 and run its networks in a second thread while the stage and the
    sinks work on frame k (two cores); its prior is then the pose of frame k - 1, one frame older."""
    if not isinstance(heatmapper, SwitchingHeatmapper):
        heatmapper = SwitchingHeatmapper(heatmapper, obj)
    if not stage.reads_support:
        heatmapper = heatmapper.without_support()
    scorer = Scorer(obj, on_result)
    last = None
    with _Ahead(frames, heatmapper, overlap) as ahead:
        for k, (frame, heat, t_heat) in enumerate(ahead):
            if k == 0:
                stage.reset(frame.camera, obj, frame.gt if init == "gt" else None)
            t1 = time.perf_counter()
            heat, est = _estimate(frame, heat, heatmapper, stage)
            timings = {"heatmaps": t_heat, "pose": time.perf_counter() - t1}
            est = replace(est, pose=est.pose if est.pose is not None else last, fresh=est.pose is not None,
                          timings=timings)
            for sink in (*sinks, scorer):
                t = time.perf_counter()
                sink(frame, heat, est)
                timings[sink.name] = time.perf_counter() - t
            last = est.pose
            ahead.prior = None if est.lost else last   # after a loss: the centre square
            timings["frame"] = ahead.tick()
    return scorer.results


class _Ahead:
    """The frames with their heatmaps, each under the prior pose set last (``prior``); with
    ``overlap`` the next frame is read and its heatmaps made in a worker thread meanwhile.
    ``tick()``: the wall time since the previous tick (the loop's time per frame)."""

    def __init__(self, frames: Iterable[Frame], heatmapper: SwitchingHeatmapper, overlap: bool):
        self.frames, self.heatmapper, self.overlap = iter(frames), heatmapper, overlap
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
        heat = self.heatmapper(frame, prior)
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
    second look at the centre square by a stage that can re-detect."""
    est = stage(frame, heat)
    if est.collapsed and hasattr(stage, "redetect"):
        centre = heatmapper.second_look(frame, heat)
        again = None if centre is None else stage.redetect(frame, centre, est)
        if again is not None:
            return centre, again
    return heat, est
