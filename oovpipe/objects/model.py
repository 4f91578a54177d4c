"""An object as the pipeline sees it: its keypoints, a triangle mesh to render and draw, its viewing
envelope and tracking settings (``ObjectModel``), and the mesh itself (``Mesh``)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

TEXTURES = ("none", "wood", "fabric", "plastic", "screen", "keys")


BOX_FACES = ("-x", "+x", "-y", "+y", "-z", "+z")
MAX_COORD_M = 1000.0   # an object coordinate beyond 1 km is a unit mistake (mm?), and overflows the renderer


@dataclass(frozen=True)
class Mesh:
    """Triangle mesh. ``vertices``: [V x 3] m; ``faces``: [F x 3] int; ``colors``: [F x 3] uint8;
    ``texture``: [F] index into ``TEXTURES``; ``uv``: [F x 3 x 2] texture coords, metres for a
    procedural texture and 0..1 (v up) on a picture; ``picture``: [F] index into ``pictures``
    (-1: none); ``pictures``: one mip pyramid (tuple of [H x W x 3] float32 in 0..1) each."""

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray
    texture: np.ndarray
    uv: np.ndarray
    picture: np.ndarray | None = None
    pictures: tuple = ()

    def __post_init__(self):
        if self.picture is None:
            object.__setattr__(self, "picture", np.full(len(self.faces), -1, np.int64))

    def edges(self) -> np.ndarray:
        """Unique edges that are not diagonals of a flat quad: [E x 2] vertex indices, for drawing."""
        tri = self.vertices[self.faces]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
        count: dict[tuple[int, int], list[int]] = {}
        for f, (a, b, c) in enumerate(self.faces):
            for e in ((a, b), (b, c), (c, a)):
                count.setdefault((min(e), max(e)), []).append(f)
        keep = [e for e, fs in count.items() if len(fs) != 2 or abs(np.dot(n[fs[0]], n[fs[1]])) < 0.999]
        return np.array(keep, dtype=np.int64).reshape(-1, 2)


@dataclass(frozen=True)
class ObjectModel:
    """``keypoints``: [n x 3] metres in the object frame (z up)."""

    name: str
    keypoint_names: tuple[str, ...]
    keypoints: np.ndarray
    mesh: Mesh
    # where cameras are expected: azimuth (deg) from the object's front (-y) and elevation (deg);
    # training and test views are drawn from this envelope
    view_azimuth_deg: tuple[float, float] = (-180.0, 180.0)
    view_elevation_deg: tuple[float, float] = (3.0, 57.0)
    # ``track``'s default --in-view-points: from this many keypoints in the frame the s1 network
    # runs alone; below it s0.5 with s1's support ([tracking] in_view_points in the TOML)
    in_view_points: int = 4
    # a printed chessboard target ([target] chessboard = [cols, rows] inner corners, square = m):
    # its corners label a photo by themselves (``oovpipe label``); None for other objects
    target_corners: tuple[int, int] | None = None
    target_square: float = 0.0
    # whether the particle filter polishes its estimate on the heatmaps ([tracking] refine; None:
    # by the keypoints' shape, ``pose.steps.polish.polish_by_shape``)
    refine: bool | None = None
    # a near-symmetry ([keypoints] symmetric = names): the index of the keypoint each one becomes
    # under it (a chessboard turned by 180 degrees); the pose stages read a point with its twin
    symmetry: tuple[int, ...] | None = None
    # the in-view network's first counts of keypoints in the frame (from in_view_points on, this
    # many) that also weigh the main network's maps beside its own ([tracking] hand_over; 0: none)
    hand_over: int = 0
    # whether the particle filter polishes its estimate on the image's edges along the mesh's
    # outline and creases ([tracking] edges; ``pose.edges``): for an object whose mesh has sharp edges
    edges: bool = False
    # the other track settings of its [tracking] nested tables, as (dotted name, value) pairs
    # (``[tracking.search] accept = 1`` -> ("search.accept", 1)), applied like --set
    settings: tuple = ()
    # whether the particle filter polishes its estimate on the mesh's picture textures, aligned to
    # the image's gray values ([tracking] pictures; ``pose.picture``): for an object printed or
    # painted with a known picture (its texture baked from real frames: ``oovpipe texture``)
    pictures: bool = False
    # whether the particle filter follows points on the mesh's surface from the previous frame
    # ([tracking] points; ``pose.points``): for a textured object whose outline leaves a motion free
    points: bool = False

    def target_grid(self) -> np.ndarray:
        """The target's inner corners in the object frame, in ``cv2.findChessboardCorners`` order:
        row by row along +x from (-(cols-1)/2, +(rows-1)/2) squares, rows towards -y: [cols*rows x 3]."""
        cols, rows = self.target_corners
        q = self.target_square
        return np.array([[(c - (cols - 1) / 2) * q, ((rows - 1) / 2 - r) * q, 0.0]
                         for r in range(rows) for c in range(cols)])

    @cached_property
    def diameter(self) -> float:
        v = self.mesh.vertices
        return float(np.linalg.norm(v.max(0) - v.min(0)))

    @cached_property
    def centre(self) -> np.ndarray:
        v = self.mesh.vertices
        c = (v.max(0) + v.min(0)) / 2
        c.flags.writeable = False   # computed once and shared: nobody may change it in place
        return c
