"""Reference poses from a text file, matched to a recording's frames (``record --poses``).

One pose a line, ``KEY tx ty tz qx qy qz qw``: ``T_cam_obj`` (the object in the camera frame,
OpenCV axes), metres, the quaternion in x, y, z, w order as TUM's trajectory format writes it.
``KEY`` is either a frame index (0, 1, 2, ... in the order the frames are read) or a stamp in
seconds (TUM's trajectory lines; a frame's stamp is its capture time). Lines starting with ``#``
and blank lines are skipped.

``auto`` reads the keys as indices when every one is a whole number written without a decimal
point or exponent (``0``, ``17``), as stamps otherwise (``1305031102.175304``). A stamp matches
the frame nearest to it within ``GT_MAX_DT_NS`` (20 ms, what the recording's reader allows
between an image and its pose, and TUM's ``associate.py`` default).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from oovpipe.errors import UserError
from oovpipe.geometry import Pose
from oovpipe.io.mcap_source import GT_MAX_DT_NS

_INDEX = re.compile(r"[+]?\d+")


@dataclass(frozen=True)
class ReferencePoses:
    """``keys``: [P] frame indices (``by`` index) or stamps in ns (``by`` stamp), sorted; ``poses``:
    the T_cam_obj of each."""

    path: Path
    by: Literal["index", "stamp"]
    keys: np.ndarray
    poses: tuple[Pose, ...]

    def at(self, index: int, stamp_ns: int) -> Pose | None:
        """The pose of the frame with this index and stamp, or None."""
        key = index if self.by == "index" else stamp_ns
        i = int(np.searchsorted(self.keys, key))
        near = [j for j in (i - 1, i) if 0 <= j < len(self.keys)]
        if not near:
            return None
        j = min(near, key=lambda j: abs(int(self.keys[j]) - key))
        tolerance = 0 if self.by == "index" else GT_MAX_DT_NS
        return self.poses[j] if abs(int(self.keys[j]) - key) <= tolerance else None


def read_poses(path: str | Path, by: str = "auto") -> ReferencePoses:
    """The file's poses, keys read as ``by`` (``auto``, ``index`` or ``stamp``); each problem is one
    ``UserError`` naming the file and line."""
    path = Path(path)
    what = ("give one pose a line: INDEX tx ty tz qx qy qz qw, or STAMP (seconds) tx ty tz qx qy qz qw "
            "(TUM), T_cam_obj in metres")
    if not path.is_file():
        raise UserError(f"{path}: poses file not found; check the path")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise UserError(f"{path}: cannot read the poses file ({type(e).__name__}); {what}") from None
    keys, rows = [], []
    for n, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        tokens = s.replace(",", " ").split()
        try:
            if len(tokens) != 8:
                raise ValueError
            values = np.array([float(t) for t in tokens[1:]])
            if not np.isfinite(values).all() or not np.isfinite(float(tokens[0])):
                raise ValueError
        except ValueError:
            raise UserError(f"{path}:{n}: cannot read {s[:60]!r} as a pose; {what}") from None
        q = values[3:]
        if not np.linalg.norm(q) > 1e-6:
            raise UserError(f"{path}:{n}: the quaternion is zero; write qx qy qz qw of a rotation")
        keys.append(tokens[0])
        rows.append(values)
    if not rows:
        raise UserError(f"{path}: no poses in the file; {what}")
    if by == "auto":
        by = "index" if all(_INDEX.fullmatch(k) for k in keys) else "stamp"
    try:
        if by == "index":
            k = np.array([int(x) for x in keys], np.int64)
        else:
            k = np.round(np.array([float(x) for x in keys]) * 1e9).astype(np.int64)
    except ValueError:
        raise UserError(f"{path}: a key is not a whole frame index; pass --poses-by stamp, or write indices "
                        "0, 1, 2, ...") from None
    order = np.argsort(k, kind="stable")
    k = k[order]
    if (np.diff(k) == 0).any():
        raise UserError(f"{path}: two poses for the same {by} {k[:-1][np.diff(k) == 0][0]}; keep one a frame")
    poses = tuple(Pose.from_quat(rows[i][3:] / np.linalg.norm(rows[i][3:]), rows[i][:3]) for i in order)
    return ReferencePoses(path, str(by), k, poses)


def stamps_from_names(files: list[Path]) -> list[int] | None:
    """Frame stamps (ns) from image names that are stamps in seconds (``1305031102.175304.png``, as
    TUM's datasets name them), or None when not every name is one."""
    stems = [f.stem for f in files]
    if not stems or not all(re.fullmatch(r"\d+\.\d+", s) for s in stems):
        return None
    return [int(round(float(s) * 1e9)) for s in stems]
