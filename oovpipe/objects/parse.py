"""Object TOML files: the format's keys (an unknown one is refused, naming it), the checks of
each field with one clear line per mistake, and the built-ins in ``oovpipe/objects/data``."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

import numpy as np

from oovpipe.errors import UserError
from oovpipe.objects.mesh import box_mesh, load_mesh_file, load_picture, merge_meshes
from oovpipe.objects.model import BOX_FACES, MAX_COORD_M, TEXTURES, ObjectModel


def _field(d: dict, key: str, where: str):
    if key not in d:
        raise UserError(f"{where}: missing field '{key}'")
    return d[key]


# the keys an object TOML may hold, at the top and in each table (anything else is a misspelling)
KNOWN_KEYS = {
    "": ("name", "description", "keypoints", "parts", "mesh", "color", "views", "tracking", "target"),
    "keypoints": ("names", "points", "symmetric"),
    "parts": ("name", "center", "size", "color", "texture", "texture_faces", "texture_extent"),
    "views": ("azimuth_deg", "elevation_deg"),
    "tracking": ("in_view_points", "hand_over", "refine", "edges", "pictures", "points"),
    "target": ("chessboard", "square"),
}


def check_keys(data: dict, where: str) -> None:
    """Refuse a key the object format does not know, naming it and the known ones."""
    def check(table, section, label):
        if not isinstance(table, dict):
            return
        for key in table:
            if section == "tracking" and isinstance(table[key], dict):
                continue   # a nested setting's table ([tracking.search]): its names are checked by the run's config
            if key not in KNOWN_KEYS[section]:
                what = "section" if not section and isinstance(table[key], (dict, list)) else "key"
                raise UserError(f"{where}: unknown {what} '{key}'{' in ' + label if label else ''}; known: "
                                f"{', '.join(KNOWN_KEYS[section])}")

    check(data, "", "")
    for section in ("keypoints", "views", "tracking", "target"):
        check(data.get(section), section, f"[{section}]")
    parts = data.get("parts")
    for i, part in enumerate(parts if isinstance(parts, list) else []):
        check(part, "parts", f"[[parts]] #{i + 1}")


def parse_object(data: dict, where: str, base_dir: Path | None = None) -> ObjectModel:
    check_keys(data, where)
    name = _field(data, "name", where)
    if not isinstance(name, str):
        raise UserError(f"{where}: field 'name' must be a string")
    kp = _field(data, "keypoints", where)
    if not isinstance(kp, dict):
        raise UserError(f"{where}: 'keypoints' must be a table: [keypoints] with names = [...] and points = [[x, y, z], ...]")
    names = _field(kp, "names", where + " [keypoints]")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise UserError(f"{where}: field 'keypoints.names' must be a list of strings")
    try:
        pts = np.asarray(_field(kp, "points", where + " [keypoints]"), float)
    except ValueError:
        raise UserError(f"{where}: field 'keypoints.points' must be a list of [x, y, z] numbers") from None
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise UserError(f"{where}: field 'keypoints.points' must be a list of [x, y, z] in metres")
    if len(names) != len(pts):
        raise UserError(f"{where}: field 'keypoints.names' has {len(names)} names for {len(pts)} points")
    if not np.isfinite(pts).all() or np.abs(pts).max() > MAX_COORD_M:
        raise UserError(f"{where}: field 'keypoints.points' holds non-finite numbers or ones beyond "
                        f"{MAX_COORD_M:g} m (coordinates are in metres)")
    if "mesh" in data:
        if not isinstance(data["mesh"], str):
            raise UserError(f"{where}: field 'mesh' must be a file name (OBJ, PLY, GLB or .cao, relative to the TOML file)")
        mesh = load_mesh_file((base_dir or Path.cwd()) / data["mesh"], data.get("color", [160, 160, 160]))
    else:
        parts = _field(data, "parts", where)
        if not isinstance(parts, list) or not parts or not all(isinstance(p, dict) for p in parts):
            raise UserError(f"{where}: 'parts' must be one or more [[parts]] tables (or give mesh = FILE)")
        meshes = []
        for i, p in enumerate(parts):
            pw = f"{where} [[parts]] #{i + 1}"
            texture = p.get("texture", "none")
            if not isinstance(texture, str):
                raise UserError(f"{pw}: 'texture' must be a string: {', '.join(TEXTURES)}, an image file or chessboard:COLSxROWS")
            picture = None if texture in TEXTURES else load_picture(texture, pw, base_dir)
            faces = p.get("texture_faces", list(BOX_FACES))
            if (not isinstance(faces, list) or not faces
                    or not all(isinstance(x, str) and x in BOX_FACES for x in faces)):
                raise UserError(f"{pw}: 'texture_faces' must be a list of {', '.join(BOX_FACES)}")
            extent = p.get("texture_extent")
            try:
                extent = None if extent is None else tuple(float(x) for x in extent)
                if extent is not None and (len(extent) != 2 or min(extent) <= 0 or not np.isfinite(extent).all()):
                    raise ValueError
            except (TypeError, ValueError):
                raise UserError(f"{pw}: 'texture_extent' must be [width, height] in metres, both > 0") from None
            try:
                center, size = (np.asarray(_field(p, k, pw), float) for k in ("center", "size"))
                if center.shape != (3,) or size.shape != (3,) or not np.isfinite([center, size]).all():
                    raise ValueError
                meshes.append(box_mesh(center, size, p.get("color", [160, 160, 160]), texture, picture, tuple(faces),
                                       extent))
            except (ValueError, TypeError, OverflowError):
                raise UserError(f"{pw}: 'center', 'size' and 'color' must be 3 finite numbers each (colour 0-255)") from None
        mesh = merge_meshes(meshes)
    v = mesh.vertices
    # in this order: a coordinate of 1e300 passes isfinite, and np.ptp of it would overflow (and warn)
    if not len(v) or not np.isfinite(v).all() or np.abs(v).max() > MAX_COORD_M or not np.ptp(v, axis=0).max() > 0:
        raise UserError(f"{where}: the object's mesh has non-finite or no extent, or reaches beyond {MAX_COORD_M:g} m; "
                        "give parts of positive size in metres")
    views = data.get("views", {})
    if not isinstance(views, dict):
        raise UserError(f"{where}: 'views' must be a table: [views] azimuth_deg = [min, max], elevation_deg = [min, max]")
    try:
        az = tuple(float(x) for x in views.get("azimuth_deg", (-180.0, 180.0)))
        el = tuple(float(x) for x in views.get("elevation_deg", (3.0, 57.0)))
    except (TypeError, ValueError):
        raise UserError(f"{where}: fields 'views.azimuth_deg' and 'views.elevation_deg' must be [min, max] in degrees") from None
    if len(az) != 2 or len(el) != 2 or az[0] >= az[1] or el[0] >= el[1]:
        raise UserError(f"{where}: fields 'views.azimuth_deg' and 'views.elevation_deg' must be [min, max] with min < max")
    tracking = data.get("tracking", {})
    in_view = tracking.get("in_view_points", min(4, len(pts))) if isinstance(tracking, dict) else None
    if not isinstance(in_view, int) or isinstance(in_view, bool) or not 1 <= in_view <= len(pts):
        raise UserError(f"{where}: field 'tracking.in_view_points' must be a whole number from 1 to {len(pts)} "
                        "(its keypoints)")
    symmetric = kp.get("symmetric")
    symmetry = None
    if symmetric is not None:
        index = {n: i for i, n in enumerate(map(str, names))}
        if (not isinstance(symmetric, list) or len(symmetric) != len(names)
                or not all(isinstance(x, str) and x in index for x in symmetric)):
            raise UserError(f"{where}: field 'keypoints.symmetric' must list, for each keypoint, the name of the one it "
                            "becomes under the object's symmetry")
        symmetry = tuple(index[x] for x in symmetric)
        if any(symmetry[symmetry[i]] != i for i in range(len(symmetry))):
            raise UserError(f"{where}: field 'keypoints.symmetric' must pair keypoints both ways (a with b and b with a)")
    refine = tracking.get("refine") if isinstance(tracking, dict) else None
    if refine is not None and not isinstance(refine, bool):
        raise UserError(f"{where}: field 'tracking.refine' must be true or false")
    edges = tracking.get("edges", False) if isinstance(tracking, dict) else False
    if not isinstance(edges, bool):
        raise UserError(f"{where}: field 'tracking.edges' must be true or false")
    pictures = tracking.get("pictures", False) if isinstance(tracking, dict) else False
    if not isinstance(pictures, bool):
        raise UserError(f"{where}: field 'tracking.pictures' must be true or false")
    if pictures and not len(mesh.pictures):
        raise UserError(f"{where}: [tracking] pictures = true needs a mesh with picture textures (an OBJ with "
                        "a map_Kd, or [[parts]] with a picture); give one or drop the field")
    points = tracking.get("points", False) if isinstance(tracking, dict) else False
    if not isinstance(points, bool):
        raise UserError(f"{where}: field 'tracking.points' must be true or false")
    hand_over = tracking.get("hand_over", 0) if isinstance(tracking, dict) else 0
    if not isinstance(hand_over, int) or isinstance(hand_over, bool) or hand_over < 0:
        raise UserError(f"{where}: field 'tracking.hand_over' must be a whole number from 0")
    target = data.get("target")
    corners, square = None, 0.0
    if target is not None:
        try:
            corners = tuple(int(x) for x in target["chessboard"])
            square = float(target["square"])
            if len(corners) != 2 or min(corners) < 2 or not square > 0:
                raise ValueError
        except (TypeError, ValueError, KeyError):
            raise UserError(f"{where}: [target] needs chessboard = [cols, rows] (inner corners, 2 or more) "
                            "and square = side in metres") from None
    settings = tuple(_nested_settings(tracking)) if isinstance(tracking, dict) else ()
    return ObjectModel(str(name), tuple(map(str, names)), pts, mesh, az, el, in_view, corners, square, refine,
                       symmetry, hand_over, edges, settings, pictures, points)


def _nested_settings(table: dict, prefix: str = ""):
    """(dotted name, value) of each setting in ``[tracking]``'s nested tables (``[tracking.search]``
    accept = 1 -> ``search.accept``), for ``track`` to check and apply as any other setting."""
    for key, value in table.items():
        if isinstance(value, dict):
            yield from _nested_settings(value, f"{prefix}{key}.")
        elif prefix:
            yield prefix + key, value


BUILTINS = ("chair", "screen", "keyboard", "chessboard", "cube")


def object_file(name_or_path: str | Path) -> Path:
    """The TOML file of a built-in name (``BUILTINS``) or of a path, checked to exist."""
    if str(name_or_path) in BUILTINS:
        return Path(str(resources.files("oovpipe.objects").joinpath("data", f"{name_or_path}.toml")))
    path = Path(name_or_path)
    if not path.is_file():
        raise UserError(f"{path}: no such object file; give a built-in ({', '.join(BUILTINS)}) or a TOML file")
    return path


def load_object(name_or_path: str | Path) -> ObjectModel:
    """A built-in name (``BUILTINS``) or a path to a TOML file."""
    if str(name_or_path) in BUILTINS:
        data = resources.files("oovpipe.objects").joinpath("data")
        text = data.joinpath(f"{name_or_path}.toml").read_text()
        return parse_object(tomllib.loads(text), f"built-in object {name_or_path}", Path(str(data)))
    path = Path(name_or_path)
    if not path.is_file():
        raise UserError(f"{path}: no such object file; give a built-in ({', '.join(BUILTINS)}) or a TOML file")
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as e:
        raise UserError(f"{path}: cannot read the object file ({type(e).__name__}); give a UTF-8 TOML file") from None
    except tomllib.TOMLDecodeError as e:
        raise UserError(f"{path}: not valid TOML ({e})") from None
    try:
        return parse_object(data, str(path), path.parent)
    except (TypeError, ValueError, AttributeError, KeyError, IndexError, OverflowError) as e:
        # the checks above name the common mistakes; this catches a field of a type none of them expects
        raise UserError(f"{path}: a field has the wrong type ({type(e).__name__}: {e}); compare it with a built-in "
                        "object's TOML (oovpipe/objects/data/chair.toml)") from None
