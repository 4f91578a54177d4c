"""The contract every pose stage meets; what it returns is in ``oovpipe.estimate``."""

from __future__ import annotations

from typing import Protocol

from oovpipe.estimate import Estimate
from oovpipe.frame import Frame
from oovpipe.geometry import Camera, Pose
from oovpipe.heatmaps.base import Heatmaps
from oovpipe.objects import ObjectModel


class PoseStage(Protocol):
    reads_support: bool   # whether it weighs ``Heatmaps.support`` (through ``evidence``): the
                          # switching heatmapper runs the second network in the close-ups only then

    def reset(self, camera: Camera, obj: ObjectModel, init: Pose | None) -> None: ...

    def __call__(self, frame: Frame, heat: Heatmaps) -> Estimate: ...

    def redetect(self, frame: Frame, heat: Heatmaps, previous: Estimate) -> Estimate | None:
        """A second look at a frame whose estimate ``collapsed``, on other heatmaps of it (the
        centre square, or the search's best square): the re-detected estimate, or None (a stage
        that does not re-detect returns None)."""
        ...
