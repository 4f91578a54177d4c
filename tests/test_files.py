"""Files written whole or not at all (``oovpipe/io/files.py``)."""

import json

import cv2
import numpy as np
import pytest

from oovpipe.io.files import whole, write_json, write_png


def test_a_write_that_fails_leaves_the_old_file_and_no_part(tmp_path):
    path = tmp_path / "sub" / "report.json"
    write_json(path, {"round": 1})
    with pytest.raises(RuntimeError), whole(path) as tmp:
        tmp.write_text('{"round": 2, "half')
        raise RuntimeError("stopped mid-write")
    assert json.loads(path.read_text()) == {"round": 1}
    assert sorted(p.name for p in path.parent.iterdir()) == ["report.json"]


def test_png_round_trips_rgb(tmp_path):
    rgb = np.zeros((4, 5, 3), np.uint8)
    rgb[..., 0] = 200                                   # red
    write_png(tmp_path / "f.png", rgb)
    back = cv2.imread(str(tmp_path / "f.png"))          # BGR
    assert back.shape == (4, 5, 3) and (back[..., 2] == 200).all() and (back[..., 0] == 0).all()
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]
