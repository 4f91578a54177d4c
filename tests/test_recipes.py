"""The recipes' own objects (recipes/*.toml): each loads as a user's object file does."""

import numpy as np
import pytest
from conftest import ROOT

from oovpipe.objects import load_object

RECIPES = sorted((ROOT / "recipes").glob("*.toml"))


@pytest.mark.parametrize("path", RECIPES, ids=lambda p: p.stem)
def test_recipe_objects_load(path):
    obj = load_object(path)
    assert len(obj.keypoints) >= 4 and obj.mesh.vertices.size


def test_the_corners_board_has_every_inner_corner_and_each_corner_its_half_turn_twin():
    board, corners = load_object("chessboard"), load_object(ROOT / "recipes" / "chessboard_corners.toml")
    assert np.allclose(corners.keypoints, board.target_grid())    # in cv2.findChessboardCorners' order
    twin = corners.keypoints[list(corners.symmetry)]
    assert np.allclose(twin, corners.keypoints * [-1, -1, 1])
    assert corners.target_corners == board.target_corners and np.isclose(corners.diameter, board.diameter)
