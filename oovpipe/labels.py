"""Poses of real photos from their labels: PnP on COCO keypoint labels (as the paper did with EPnP
on its landmarks), or, for a printed chessboard target, from its detected inner corners
(``oovpipe label`` writes them as COCO keypoints). Above ``io/``: it solves poses, not files.

Photos are undistorted once with the calibration; poses and keypoints refer to the undistorted
(pinhole) image, COCO labels to the raw photo's pixels, as a labelling tool shows them.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from oovpipe.errors import UserError
from oovpipe.geometry import Camera, Pose, project
from oovpipe.io.capture import image_files
from oovpipe.io.photos import LabelledPhoto, coco_annotations, read_photo
from oovpipe.io.undistort import Undistorter
from oovpipe.objects import ObjectModel
from oovpipe.pose.solvers import solve_pnp

SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3)


def solve_pose(obj_pts: np.ndarray, img_pts: np.ndarray, K: np.ndarray) -> tuple[Pose, float] | None:
    """PnP on exact correspondences (``pose.pnp.solve_pnp``: IPPE's better pose for coplanar points,
    EPnP otherwise), refined by LM. Returns (pose, mean reprojection px) or None."""
    obj_pts, img_pts = np.asarray(obj_pts, np.float64), np.asarray(img_pts, np.float64)
    if len(obj_pts) < 4:
        return None
    pose = solve_pnp(obj_pts, img_pts, K)
    if pose is None:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(obj_pts, img_pts, K, None, cv2.Rodrigues(pose.R)[0], pose.t.reshape(3, 1).copy())
    pose = Pose.from_rotvec(rvec.ravel(), tvec.ravel())
    if not np.isfinite(pose.t).all() or (pose.apply(obj_pts)[:, 2] <= 0).any():
        return None
    res = np.linalg.norm(project(Camera(K, 1, 1), pose, obj_pts) - img_pts, axis=1).mean()
    return pose, float(res)


def _mean_at(gray: np.ndarray, p: np.ndarray, r: int = 2) -> float:
    x, y = int(round(p[0])), int(round(p[1]))
    h, w = gray.shape
    patch = gray[max(0, y - r):min(h, y + r + 1), max(0, x - r):min(w, x + r + 1)]
    return float(patch.mean()) if patch.size else np.nan


def chessboard_pose(gray: np.ndarray, obj: ObjectModel, K: np.ndarray, to_camera=None) -> tuple[Pose, np.ndarray, float] | None:
    """The target's pose in a gray image from its inner corners (findChessboardCorners, cornerSubPix,
    IPPE), in the object's frame: of the orderings of the detected grid that see the printed face,
    the one whose first corner has a black square diagonally outside it (the same colour as the
    square diagonally inside). ``to_camera`` maps image px to the px of the camera ``K`` (for a crop
    of an undistorted photo; default: the same). Returns (pose, corners in camera px, residual px) or None."""
    cols, rows = obj.target_corners
    ok, c = cv2.findChessboardCorners(gray, (cols, rows), cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok:
        return None
    c = cv2.cornerSubPix(gray, c, (5, 5), (-1, -1), SUBPIX).reshape(rows, cols, 2).astype(np.float64)
    grid = obj.target_grid()
    best = None
    for g in (c, c[::-1, ::-1], c[::-1], c[:, ::-1]):
        inside = (g[0, 0] + g[0, 1] + g[1, 0] + g[1, 1]) / 4       # the square diagonally inside corner 0
        beside = (g[0, 1] + g[0, 2] + g[1, 1] + g[1, 2]) / 4        # its neighbour, of the other colour
        if not _mean_at(gray, inside) < _mean_at(gray, beside):
            continue
        pts = g.reshape(-1, 2) if to_camera is None else to_camera(g.reshape(-1, 2))
        sol = solve_pose(grid, pts, K)
        if sol is None or (sol[0].R @ [0, 0, 1.0])[2] >= 0:        # the printed face must face the camera
            continue
        if best is None or sol[1] < best[2]:
            best = (sol[0], pts, sol[1])
    return best


def label_folder(folder: Path, camera: Camera, obj: ObjectModel, progress=None) -> tuple[list[LabelledPhoto], list[Path]]:
    """Every photo of ``folder`` in which the object's chessboard target is found, labelled by its
    corners; and the photos where it was not found."""
    if obj.target_corners is None:
        raise UserError(f"object {obj.name!r} has no [target] that labels itself; give a COCO keypoints JSON of "
                        "labelled photos instead of a folder")
    und = Undistorter(camera)
    photos, missed = [], []
    for i, path in enumerate(image_files(folder)):
        rgb = und(read_photo(path, camera))
        found = chessboard_pose(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), obj, camera.K)
        if found is None:
            missed.append(path)
        else:
            pose, _, res = found
            photos.append(LabelledPhoto(path, rgb, pose, project(und.camera, pose, obj.keypoints), res))
        if progress:
            progress(i + 1)
    if not photos:
        raise UserError(f"{folder}: the {obj.target_corners[0]}x{obj.target_corners[1]} chessboard was found in none "
                        "of the photos; check the object and the photos")
    return photos, missed


def label_photo(path: Path, camera: Camera, obj: ObjectModel, labels: Path | None = None) -> LabelledPhoto:
    """One photo with its pose: from its entry in the COCO ``labels``, else from the object's target."""
    path = Path(path)
    if labels is not None:
        for ph in coco_photos(labels, camera, obj):
            if ph.path.resolve() == path.resolve():
                return ph
        raise UserError(f"{labels}: no labels for {path}; label it or pass the photo the labels name")
    if obj.target_corners is None:
        raise UserError(f"object {obj.name!r} has no [target] that labels itself; pass --labels COCO.json")
    und = Undistorter(camera)
    rgb = und(read_photo(path, camera))
    found = chessboard_pose(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), obj, camera.K)
    if found is None:
        raise UserError(f"{path}: the {obj.target_corners[0]}x{obj.target_corners[1]} chessboard is not found in the photo; "
                        "pick a photo that shows all of it")
    return LabelledPhoto(path, rgb, found[0], project(und.camera, found[0], obj.keypoints), found[2])


def coco_photos(coco_json: Path, camera: Camera, obj: ObjectModel) -> list[LabelledPhoto]:
    """Photos of a COCO keypoints JSON (raw photo px) with poses by PnP on their labelled points
    (4 or more, labels undistorted first)."""
    coco_json = Path(coco_json)
    und = Undistorter(camera)
    photos = []
    for path, kp in coco_annotations(coco_json, obj):
        rgb = und(read_photo(path, camera))
        labelled = kp[:, 2] > 0
        sol = solve_pose(obj.keypoints[labelled], und.points(kp[labelled, :2]), camera.K)
        if sol is None:
            continue
        photos.append(LabelledPhoto(path, rgb, sol[0], project(und.camera, sol[0], obj.keypoints), sol[1]))
    if not photos:
        raise UserError(f"{coco_json}: no annotation with 4 or more labelled keypoints gave a pose")
    return photos


def load_photos(source: Path, camera: Camera, obj: ObjectModel, progress=None) -> list[LabelledPhoto]:
    """A folder of photos of a self-labelling target, or a COCO keypoints JSON."""
    source = Path(source)
    if source.suffix.lower() == ".json":
        return coco_photos(source, camera, obj)
    return label_folder(source, camera, obj, progress)[0]


