"""Files written whole or not at all: each to a temporary name beside it, then renamed, so that a
run stopped while it writes leaves the old file or none (caches and reports are trusted by name)."""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np


@contextmanager
def whole(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (``NAME.PID.part.EXT``: its suffix kept for writers that pick
    a format by it, the process's id for two writers at once), renamed to ``path`` when the block
    ends and removed if it raises; ``path``'s folder is made if need be."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.part{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_json(path: Path, data: dict) -> None:
    """``data`` as indented JSON, whole (values JSON does not know, as their ``str``)."""
    with whole(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1, default=str))


def write_png(path: Path, rgb: np.ndarray) -> None:
    """An RGB (or grey) image as a PNG, whole; a folder it cannot write to is the user's to fix."""
    import cv2

    from oovpipe.errors import UserError

    with whole(path) as tmp:
        img = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR) if rgb.ndim == 3 else rgb
        if not cv2.imwrite(str(tmp), img):
            raise UserError(f"{path}: cannot write the image; check the folder and its free space")
