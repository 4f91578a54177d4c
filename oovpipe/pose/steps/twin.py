"""A near-symmetric object's twin (``pose/symmetry.py``): a network may put a keypoint where its
twin is, so the filter weighs each point by its own map or its twin's, whichever holds more
(``maps``). Those maps hold a pose and its twin alike, so the track keeps its own twin: the
estimate, or its twin where that is nearer the last frame's pose in rotation (the pixels tell
the two apart where a step looks at them: a target's ``CornerPolish``)."""

from __future__ import annotations

from dataclasses import dataclass

from oovpipe.geometry import Pose
from oovpipe.heatmaps.base import Heatmaps
from oovpipe.pose.steps import FilterStep
from oovpipe.pose.symmetry import nearer, symmetrized


@dataclass(frozen=True)
class Twin(FilterStep):
    name: str = "twin"

    def maps(self, filt, heat: Heatmaps) -> Heatmaps:
        return symmetrized(heat, filt.obj)

    def __call__(self, filt, ctx, pose: Pose) -> Pose | None:
        if ctx.reinit or filt.last is None:
            return None
        return nearer(pose, filt.obj, filt.last)
