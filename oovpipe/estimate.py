"""What a pose stage returns for a frame (``Estimate``) and what it tells beyond the pose
(``Diagnostics``): below the pose stages and the sinks alike, so that a sink (the Rerun log, the
scoring) reads them without depending on any stage."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from oovpipe.geometry import Pose, rotation_deg


@dataclass(frozen=True)
class Particles:
    """A particle filter's cloud after weighing: ``t`` [P x 3] m and ``q`` [P x 4] (x, y, z, w), each
    a T_cam_obj; ``weights`` [P] summing to 1; ``ess`` their effective sample size."""

    t: np.ndarray
    q: np.ndarray
    weights: np.ndarray
    ess: float


@dataclass(frozen=True)
class PeakFit:
    """PnP on the heatmap peaks: ``peaks`` [n x 2] frame px and their ``confidence`` [n] (peak
    values), ``used`` [n] bool (confident enough), ``inliers`` (indices of the points the pose
    rests on, or None without a pose), ``corners`` (a target's corners it rests on, 0 if none)."""

    peaks: np.ndarray
    confidence: np.ndarray
    used: np.ndarray
    inliers: np.ndarray | None = None
    corners: int = 0


@dataclass(frozen=True)
class Step:
    """An object-specific step that ran on a frame's estimate (``polish``, ``tilt``, ``corners``,
    ``redetect``, ...) and how far it moved the pose: ``rot_deg``, ``trans_m``."""

    name: str
    rot_deg: float
    trans_m: float

    @staticmethod
    def between(name: str, before: Pose, after: Pose) -> Step:
        return Step(name, rotation_deg(after.R, before.R), float(np.linalg.norm(after.t - before.t)))


@dataclass(frozen=True)
class SurfacePoints:
    """Points on the mesh's surface followed from the last frame (``pose.points``): ``followed``
    [k x 2] where they are in this frame (px), ``kept`` [k] bool the inliers of their pose, ``used``:
    whether the pose they gave was taken."""

    followed: np.ndarray
    kept: np.ndarray
    used: bool


@dataclass(frozen=True)
class Diagnostics:
    """What a stage tells about a frame beyond its pose, for logging and scoring: the particles,
    the PnP fit on the peaks, the optimiser's final cost, the steps that ran."""

    particles: Particles | None = None
    peaks: PeakFit | None = None
    cost: float | None = None
    steps: tuple[Step, ...] = ()
    points: SurfacePoints | None = None


@dataclass(frozen=True)
class Estimate:
    """``pose``: T_cam_obj or None (no pose this frame); ``score``: the stage's own confidence;
    ``lost``: the stage gave the track up this frame (the next frame starts afresh, from the centre
    square); ``reinit``: it started afresh this frame; ``collapsed``: its evidence fell away (the
    object may have jumped out of the square it looked in); ``diagnostics``: what else the stage
    tells (``Diagnostics``: particles, the peaks' fit, cost, the steps that ran). The loop fills ``fresh`` (False: the pose
    is the previous frame's, carried over) and ``timings`` (seconds per part)."""

    pose: Pose | None
    score: float
    diagnostics: Diagnostics = Diagnostics()
    lost: bool = False
    reinit: bool = False
    collapsed: bool = False
    fresh: bool = True
    timings: dict = field(default_factory=dict)
