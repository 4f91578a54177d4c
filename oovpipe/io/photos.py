"""Labelled real photos as files: a photo read and checked against its calibration, COCO keypoints
JSON read (``coco_annotations``) and written from poses (``write_coco``), and a recording's frames
with poses as labelled photos. The poses of photos from their labels or a target's corners are
``oovpipe.labels``'s.

Photos are undistorted once with the calibration; poses and keypoints refer to the undistorted
(pinhole) image, COCO labels to the raw photo's pixels, as a labelling tool shows them.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oovpipe.errors import UserError
from oovpipe.geometry import Camera, Pose, project
from oovpipe.io.capture import read_image
from oovpipe.io.files import write_json
from oovpipe.io.undistort import Undistorter, distort_points
from oovpipe.objects import ObjectModel


@dataclass(frozen=True)
class LabelledPhoto:
    """``image``: undistorted RGB; ``pose``: T_cam_obj; ``keypoints``: [n x 2] undistorted px of the
    object's keypoints under ``pose``; ``residual_px``: mean reprojection error of the labels."""

    path: Path
    image: np.ndarray
    pose: Pose
    keypoints: np.ndarray
    residual_px: float


def read_photo(path: Path, camera: Camera) -> np.ndarray:
    """The photo as RGB, checked against the calibration's size."""
    if not Path(path).is_file():
        raise UserError(f"{path}: no such photo; check the path (COCO file_name is relative to the JSON file)")
    rgb = read_image(Path(path))
    if rgb is None:
        raise UserError(f"{path}: cannot read image; give a PNG, JPEG or PGM/PPM")
    h, w = rgb.shape[:2]
    if (w, h) != (camera.width, camera.height):
        raise UserError(f"{path}: photo is {w}x{h} but the calibration is {camera.width}x{camera.height}; "
                        "pass the calibration of the camera that took it")
    return rgb


def coco_annotations(coco_json: Path, obj: ObjectModel):
    """(image path, keypoints [n x 3]: x, y, v) of each annotation of a COCO keypoints JSON, checked
    against ``obj``'s keypoint names and count; a ``UserError`` naming the file otherwise."""
    coco_json = Path(coco_json)
    try:
        data = json.loads(coco_json.read_text())
        cats = {c["id"]: c for c in data["categories"]}
        images = {im["id"]: im for im in data["images"]}
        anns = list(data["annotations"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise UserError(f"{coco_json}: not a COCO keypoints file ({type(e).__name__}: {e})") from None
    for a in anns:
        try:
            names = list(cats[a["category_id"]].get("keypoints", []))
            kp = np.asarray(a["keypoints"], float).reshape(-1, 3)
            path = coco_json.parent / images[a["image_id"]]["file_name"]
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            raise UserError(f"{coco_json}: malformed annotation ({type(e).__name__}: {e}); give COCO keypoints "
                            "with category_id, image_id and keypoints [x, y, v, ...]") from None
        if tuple(names) != obj.keypoint_names:
            raise UserError(f"{coco_json}: category keypoints {names} do not match the {obj.name} keypoints "
                            f"{list(obj.keypoint_names)}; label with the object's keypoint names")
        if len(kp) != len(obj.keypoints) or not np.isfinite(kp).all():
            raise UserError(f"{coco_json}: an annotation has {len(kp)} keypoints (or non-finite ones) for the "
                            f"{len(obj.keypoints)} of {obj.name}")
        yield path, kp


def recording_photos(rec: Path, obj: ObjectModel, frames: Iterable[int] | None = None,
                     camera: Camera | None = None) -> tuple[list[LabelledPhoto], Camera]:
    """The frames of an MCAP recording that carry a pose (``/object/pose``) as labelled photos
    (undistorted, as its source yields them; ``path``: ``REC#k``), and their pinhole camera.

    :param frames: the frame indices wanted (each must have a pose); None: every frame with one.
    :param camera: a calibration instead of the recording's.
    The frames must share one camera: a recording whose calibration changes per frame (one that
    ``oovpipe zoom`` wrote) is refused."""
    from oovpipe.io.mcap_source import McapSource

    rec = Path(rec)
    src = McapSource(rec, camera=camera)
    if src.object_name and src.object_name != obj.name:
        raise UserError(f"{rec}: the recording shows {src.object_name!r}, not {obj.name!r}; pass --object {src.object_name}")
    if not src.has_ground_truth:
        raise UserError(f"{rec}: no poses on /object/pose; record the poses with 'oovpipe record --poses FILE'")
    want = None if frames is None else set(frames)
    out, cam = [], None
    for f in src:
        if want is not None and f.index not in want:
            continue
        if f.gt is None:
            if want is not None:
                raise UserError(f"{rec}: frame {f.index} has no pose; pick a frame that has one")
            continue
        if cam is None:
            cam = f.camera
        elif not (np.allclose(f.camera.K, cam.K) and (f.camera.width, f.camera.height) == (cam.width, cam.height)):
            raise UserError(f"{rec}: the calibration changes at frame {f.index}; use a recording with one camera "
                            "(not one that 'oovpipe zoom' wrote)")
        out.append(LabelledPhoto(Path(f"{rec}#{f.index}"), f.image, f.gt, project(f.camera, f.gt, obj.keypoints), 0.0))
        if want is not None and len(out) == len(want):
            break
    if not out:
        raise UserError(f"{rec}: no frame with a pose" + ("" if frames is None else f" among frames {sorted(want)} "
                        f"(it has {len(src)} frames, numbered from 0)"))
    return out, cam


def write_coco(photos: list[LabelledPhoto], camera: Camera, obj: ObjectModel, out: Path) -> None:
    """COCO keypoints JSON of ``photos`` (labels in raw photo px, with distortion; points outside the
    photo labelled but not visible, v = 1), file names relative to ``out``'s folder."""
    und = Undistorter(camera)
    out = Path(out)
    images, anns = [], []
    for i, ph in enumerate(photos):
        px = distort_points(camera, project(und.camera, ph.pose, obj.keypoints))
        inside = (px[:, 0] >= 0) & (px[:, 0] < camera.width) & (px[:, 1] >= 0) & (px[:, 1] < camera.height)
        kp = np.column_stack([px, np.where(inside, 2, 1)])
        try:
            name = str(Path(ph.path).resolve().relative_to(out.parent.resolve()))
        except ValueError:
            name = str(Path(ph.path).resolve())
        images.append({"id": i + 1, "file_name": name, "width": camera.width, "height": camera.height})
        x0, y0 = px.min(0)
        x1, y1 = px.max(0)
        anns.append({"id": i + 1, "image_id": i + 1, "category_id": 1, "iscrowd": 0,
                     "keypoints": [round(float(v), 3) for v in kp.ravel()], "num_keypoints": int(inside.sum()),
                     "bbox": [float(x0), float(y0), float(x1 - x0), float(y1 - y0)],
                     "area": float((x1 - x0) * (y1 - y0))})
    data = {"images": images, "annotations": anns,
            "categories": [{"id": 1, "name": obj.name, "keypoints": list(obj.keypoint_names), "skeleton": []}]}
    write_json(out, data)
