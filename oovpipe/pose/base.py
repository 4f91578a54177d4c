"""The contract every pose stage meets, and what it returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from oovpipe.frame import Frame
from oovpipe.geometry import Camera, Pose
from oovpipe.heatmaps.base import Heatmaps
from oovpipe.objects import ObjectModel


@dataclass(frozen=True)
class Estimate:
    """``pose``: T_cam_obj or None (no pose this frame); ``score``: the stage's own confidence;
    ``lost``: the stage gave the track up this frame (the next frame starts afresh, from the centre
    square); ``reinit``: it started afresh this frame; ``collapsed``: its evidence fell away (the
    object may have jumped out of the square it looked in); ``extras``: stage-specific data for
    logging only (particles, weights, ess, cost, peaks). The loop fills ``fresh`` (False: the pose
    is the previous frame's, carried over) and ``timings`` (seconds per part)."""

    pose: Pose | None
    score: float
    extras: dict = field(default_factory=dict)
    lost: bool = False
    reinit: bool = False
    collapsed: bool = False
    fresh: bool = True
    timings: dict = field(default_factory=dict)


class PoseStage(Protocol):
    reads_support: bool   # whether it weighs ``Heatmaps.support`` (through ``evidence``): the
                          # switching heatmapper runs the second network in the close-ups only then

    def reset(self, camera: Camera, obj: ObjectModel, init: Pose | None) -> None: ...

    def __call__(self, frame: Frame, heat: Heatmaps) -> Estimate: ...
