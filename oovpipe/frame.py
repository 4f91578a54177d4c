"""The unit of data that sources yield."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oovpipe.geometry import Camera, Pose


@dataclass(frozen=True)
class Frame:
    """One image. ``image``: [H x W x 3] uint8 RGB; ``timestamp``: ns; ``gt``: T_cam_obj or None;
    ``jpeg``: the source's JPEG bytes of exactly these pixels, or None (a logger sends them as
    they are instead of encoding the image again; whatever changes the pixels drops them)."""

    index: int
    timestamp: int
    image: np.ndarray
    camera: Camera
    gt: Pose | None = None
    jpeg: bytes | None = None
