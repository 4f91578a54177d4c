"""Camera trajectories around an object, at 30 fps, with hand-held-like jitter.

Each returns a list of ``Pose`` (T_cam_obj). ``approach`` starts with the whole object in view and
ends close to it, looking at a part of it, so that most of the late frames see only part of it.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from oovpipe.geometry import Pose
from oovpipe.objects import ObjectModel


def _smooth_noise(rng: np.random.Generator, n: int, dims: int, period: float) -> np.ndarray:
    """Band-limited noise in [-1, 1]-ish: a sum of random sines with periods around ``period`` frames."""
    t = np.arange(n)[:, None]
    out = np.zeros((n, dims))
    for k in range(4):
        f = 1.0 / (period * rng.uniform(0.5, 2.0, dims) / (k + 1))
        out += np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi, dims)) / (k + 1)
    return out / 2.0


def _ease(x: np.ndarray) -> np.ndarray:
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(x, 0, 1))


def _jitter(poses: list[Pose], rng: np.random.Generator, scale: float, rot_deg: float) -> list[Pose]:
    n = len(poses)
    dt = _smooth_noise(rng, n, 3, 40) * scale + _smooth_noise(rng, n, 3, 6) * scale * 0.2
    dr = np.radians(rot_deg) * (_smooth_noise(rng, n, 3, 30) + 0.2 * _smooth_noise(rng, n, 3, 5))
    return [Pose(Rotation.from_rotvec(r).as_matrix() @ p.R, p.t + d) for p, r, d in zip(poses, dr, dt)]


def _elevation(x: float, lo: float, hi: float, obj: ObjectModel) -> float:
    """``x`` drawn from [lo, hi] rad, moved into the middle half of the object's elevation envelope
    when that range is not inside it (a board seen from above)."""
    env = np.radians(obj.view_elevation_deg)
    if env[0] <= lo and hi <= env[1]:
        return x
    a, b = env[0] + 0.25 * (env[1] - env[0]), env[1] - 0.25 * (env[1] - env[0])
    return a + (x - lo) / (hi - lo) * (b - a)


def approach(obj: ObjectModel, n: int, rng: np.random.Generator, closest: float = 0.5) -> list[Pose]:
    """``closest``: the final distance to the point looked at, in object diameters."""
    c, d = obj.centre, obj.diameter
    az0 = rng.uniform(-0.6, 0.6) - np.pi / 2          # start in front of the object (-y side)
    el0 = _elevation(rng.uniform(0.25, 0.55), 0.25, 0.55, obj)
    r0 = 1.5 * d
    focus = obj.keypoints[rng.integers(len(obj.keypoints))]
    focus = c + 0.6 * (focus - c)                      # look at a part of the object, not its centre
    az1 = az0 + rng.uniform(-0.5, 0.5)
    el1 = float(np.clip(el0 + rng.uniform(-0.15, 0.1), *np.radians(obj.view_elevation_deg)))
    r1 = closest * d
    s = _ease(np.linspace(0, 1, n) * 1.6)              # arrive at ~60% and stay close
    poses = []
    for x in s:
        az, el, r = az0 + x * (az1 - az0), el0 + x * (el1 - el0), r0 + x * (r1 - r0)
        target = c + x * (focus - c)
        eye = target + r * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        poses.append(Pose.look_at(eye, target))
    return _jitter(poses, rng, 0.01 * d, 1.0)


def orbit(obj: ObjectModel, n: int, rng: np.random.Generator, closest: float = 0.45) -> list[Pose]:
    """``closest``: the nearest distance, in object diameters."""
    c, d = obj.centre, obj.diameter
    az0 = rng.uniform(0, 2 * np.pi)
    poses = []
    for k, x in enumerate(np.linspace(0, 1, n)):
        az = az0 + 2 * np.pi * x
        r = d * (1.2 - (1.2 - closest) * np.sin(np.pi * x) ** 2)  # in and out again
        el = 0.4 + 0.15 * np.sin(2 * np.pi * x)
        target = c + (obj.keypoints[k * len(obj.keypoints) // n] - c) * 0.5 * np.sin(np.pi * x) ** 2
        eye = target + r * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        poses.append(Pose.look_at(eye, target))
    return _jitter(poses, rng, 0.01 * d, 1.0)


def handheld(obj: ObjectModel, n: int, rng: np.random.Generator, closest: float = 0.5) -> list[Pose]:
    """An approach with much stronger shake, as a person walking up with a phone."""
    poses = approach(obj, n, rng, closest)
    return _jitter(poses, rng, 0.03 * obj.diameter, 3.0)


GENERATORS = {"approach": approach, "orbit": orbit, "handheld": handheld}
