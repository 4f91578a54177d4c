"""A printed target's corners (``pose/target.py``): after a frame whose pose rested on them, the
next frame's pose is polished from that pose on this frame's corners (``CornerFollow``: the
heatmaps of a periodic pattern in a close-up can put the estimate a square off, the board cannot
move by a square between frames); else the estimate is polished on the corners it puts in view
(``CornerPolish``), the pixels picking among it, its twin and their shifts by a square."""

from __future__ import annotations

from dataclasses import dataclass

from oovpipe.geometry import Pose
from oovpipe.pose.steps import FilterStep
from oovpipe.pose.target import MIN_CORNERS, corner_follow, corner_polish


@dataclass(frozen=True)
class CornerFollow(FilterStep):
    name: str = "corners"

    def __call__(self, filt, ctx, pose: Pose) -> Pose | None:
        if not filt.locked or ctx.reinit or filt.last is None:
            return None
        followed, used = corner_follow(ctx.frame.image, filt.camera, filt.obj, filt.last)
        if used < MIN_CORNERS:
            return None
        ctx.locked = ctx.settled = True   # the corners decide; no heatmap polish needed
        return followed


@dataclass(frozen=True)
class CornerPolish(FilterStep):
    name: str = "corners"

    def __call__(self, filt, ctx, pose: Pose) -> Pose | None:
        if ctx.settled:
            return None
        polished, used = corner_polish(ctx.frame.image, filt.camera, filt.obj, pose)
        ctx.locked = used >= MIN_CORNERS
        return polished   # (``pose`` itself where too few corners are found)
