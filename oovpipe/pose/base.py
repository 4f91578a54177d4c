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
    ``extras``: stage-specific data for logging (particles, weights, ess, cost, reinit)."""

    pose: Pose | None
    score: float
    extras: dict = field(default_factory=dict)


class PoseStage(Protocol):
    reads_support: bool   # whether it weighs ``Heatmaps.support`` (through ``evidence``); run_track
                          # runs the second network in the close-ups only for a stage that does

    def reset(self, camera: Camera, obj: ObjectModel, init: Pose | None) -> None: ...

    def __call__(self, frame: Frame, heat: Heatmaps) -> Estimate: ...
