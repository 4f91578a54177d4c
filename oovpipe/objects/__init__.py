"""Known objects: 3D keypoints plus a mesh to render and draw.

Built-ins are TOML files in ``oovpipe/objects/data``. A user object is a TOML file with
``name``, ``[keypoints] names/points`` and either ``[[parts]]`` boxes or ``mesh = "file.obj"``
(OBJ/PLY/GLB or ViSP's ``.cao``, metres, relative to the TOML file; ``oovpipe.objects.cao``). A part's ``texture`` is a procedural material
(``wood``, ...), a picture file (PNG/JPEG, relative to the TOML file) or a generated pattern
(``chessboard:10x7``) on the faces ``texture_faces`` (default all) over ``texture_extent`` [w, h]
metres centred on each face (default the whole face); a mesh's UV texture (OBJ+MTL, GLB) is read too.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from pathlib import Path

import cv2
import numpy as np

from oovpipe.errors import UserError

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
    # where the keypoints span 3D, and for coplanar ones as ``pose.particle_filter.ParticleFilter._polish_now`` says)
    refine: bool | None = None
    # a near-symmetry ([keypoints] symmetric = names): the index of the keypoint each one becomes
    # under it (a chessboard turned by 180 degrees); the pose stages read a point with its twin
    symmetry: tuple[int, ...] | None = None
    # the in-view network's first counts of keypoints in the frame (from in_view_points on, this
    # many) that also weigh the main network's maps beside its own ([tracking] hand_over; 0: none)
    hand_over: int = 0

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


def mip_pyramid(rgb: np.ndarray) -> tuple[np.ndarray, ...]:
    """[H x W x 3] uint8 -> levels of float32 in 0..1, each half the last (area averaged), down to 1 px."""
    levels = [rgb.astype(np.float32) / 255]
    while min(levels[-1].shape[:2]) > 1:
        h, w = levels[-1].shape[:2]
        levels.append(cv2.resize(levels[-1], (max(1, w // 2), max(1, h // 2)), interpolation=cv2.INTER_AREA))
    return tuple(levels)


def chessboard_picture(cols: int, rows: int, px: int = 32) -> np.ndarray:
    """A printed chessboard of ``cols`` x ``rows`` squares, the top-left one black: [H x W x 3] uint8."""
    i, j = np.meshgrid(np.arange(cols * px) // px, np.arange(rows * px) // px)
    g = np.where((i + j) % 2 == 0, 20, 255).astype(np.uint8)
    return np.repeat(g[..., None], 3, axis=2)


def load_picture(spec: str, where: str, base_dir: Path | None) -> np.ndarray:
    """A part's picture texture: a generated ``chessboard:COLSxROWS`` or an image file: [H x W x 3] uint8 RGB."""
    if spec.startswith("chessboard:"):
        try:
            cols, rows = (int(x) for x in spec.split(":", 1)[1].lower().split("x"))
        except ValueError:
            raise UserError(f"{where}: texture {spec!r} must read chessboard:COLSxROWS, e.g. chessboard:10x7") from None
        if not (1 <= cols <= 64 and 1 <= rows <= 64):
            raise UserError(f"{where}: texture {spec!r} needs 1 to 64 squares a side")
        return chessboard_picture(cols, rows)
    path = (base_dir or Path.cwd()) / spec
    if not path.is_file():
        raise UserError(f"{where}: texture file {path} not found; give a PNG or JPEG beside the TOML file "
                        f"or one of {', '.join(TEXTURES)}")
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise UserError(f"{where}: texture file {path} is not a readable image; give a PNG or JPEG")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def box_mesh(center, size, color, texture: str, picture: np.ndarray | None = None,
             picture_faces=BOX_FACES, picture_extent=None) -> Mesh:
    """A box; with ``picture``, that image covers ``picture_extent`` [w, h] m (default: all) centred
    on each of ``picture_faces`` (u along the face's first edge; on ``+z`` u is +x and v is +y)."""
    c, h = np.asarray(center, float), np.asarray(size, float) / 2
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float) * h + c
    # quads as corner indices (bit 2: x, bit 1: y, bit 0: z), counter-clockwise seen from outside
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces, uvs, pic = [], [], []
    for name, q in zip(BOX_FACES, quads):
        p = corners[list(q)]
        u_axis, v_axis = p[1] - p[0], p[3] - p[0]
        lu, lv = np.linalg.norm(u_axis), np.linalg.norm(v_axis)
        quv = np.array([[0, 0], [lu, 0], [lu, lv], [0, lv]])
        on = picture is not None and name in picture_faces
        if on:
            w, hh = (lu, lv) if picture_extent is None else picture_extent
            quv = (quv - [(lu - w) / 2, (lv - hh) / 2]) / [max(w, 1e-12), max(hh, 1e-12)]
        for tri in ((0, 1, 2), (0, 2, 3)):
            faces.append([q[i] for i in tri])
            uvs.append(quv[list(tri)])
            pic.append(0 if on else -1)
    F = len(faces)
    if picture is None and texture not in TEXTURES:
        raise UserError(f"unknown texture {texture!r}; choose one of {', '.join(TEXTURES)}")
    tex = TEXTURES.index(texture) if texture in TEXTURES else 0
    return Mesh(corners, np.array(faces), np.tile(np.asarray(color, np.uint8), (F, 1)),
                np.full(F, tex), np.array(uvs, float), np.array(pic, np.int64),
                () if picture is None else (mip_pyramid(picture),))


def merge_meshes(meshes: list[Mesh]) -> Mesh:
    offs = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    pic_offs = np.cumsum([0] + [len(m.pictures) for m in meshes[:-1]])
    return Mesh(np.concatenate([m.vertices for m in meshes]),
                np.concatenate([m.faces + o for m, o in zip(meshes, offs)]),
                np.concatenate([m.colors for m in meshes]),
                np.concatenate([m.texture for m in meshes]),
                np.concatenate([m.uv for m in meshes]),
                np.concatenate([np.where(m.picture >= 0, m.picture + o, -1) for m, o in zip(meshes, pic_offs)]),
                tuple(p for m in meshes for p in m.pictures))


def _load_mesh_file(path: Path, color) -> Mesh:
    if path.suffix.lower() == ".cao":
        from oovpipe.objects.cao import cao_mesh

        return cao_mesh(path, color)
    try:
        import trimesh
        with np.errstate(all="ignore"):   # trimesh 4's vertex merging warns on huge or NaN coordinates
            loaded = trimesh.load(path, force="mesh")
    except Exception as e:  # trimesh raises many kinds for bad files
        raise UserError(f"{path}: cannot read mesh ({e}); give an OBJ, PLY or GLB file") from None
    v, f = np.asarray(loaded.vertices, float), np.asarray(loaded.faces, np.int64)
    if len(f) == 0:
        raise UserError(f"{path}: mesh has no faces; give an OBJ, PLY or GLB file of a triangle mesh")
    if not np.isfinite(v).all():
        raise UserError(f"{path}: mesh has non-finite vertex coordinates; fix the mesh file")
    F = len(f)
    colors = np.tile(np.asarray(color, np.uint8), (F, 1))
    image, uv = _uv_texture(loaded)
    if image is None:
        return Mesh(v, f, colors, np.zeros(F, np.int64), np.zeros((F, 3, 2)))
    colors[:] = 255  # the picture gives the colour
    return Mesh(v, f, colors, np.zeros(F, np.int64), uv[f], np.zeros(F, np.int64), (mip_pyramid(image),))


def _uv_texture(loaded) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The base-colour image ([H x W x 3] uint8) and per-vertex UVs of a trimesh mesh, or (None, None)."""
    visual = getattr(loaded, "visual", None)
    uv = getattr(visual, "uv", None)
    material = getattr(visual, "material", None)
    image = getattr(material, "baseColorTexture", None) or getattr(material, "image", None)
    if uv is None or image is None or len(uv) != len(loaded.vertices):
        return None, None
    rgb = np.asarray(image.convert("RGB"), np.uint8)
    return rgb, np.asarray(uv, float)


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
    "tracking": ("in_view_points", "hand_over", "refine"),
    "target": ("chessboard", "square"),
}


def check_keys(data: dict, where: str) -> None:
    """Refuse a key the object format does not know, naming it and the known ones."""
    def check(table, section, label):
        if not isinstance(table, dict):
            return
        for key in table:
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
        mesh = _load_mesh_file((base_dir or Path.cwd()) / data["mesh"], data.get("color", [160, 160, 160]))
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
    return ObjectModel(str(name), tuple(map(str, names)), pts, mesh, az, el, in_view, corners, square, refine,
                       symmetry, hand_over)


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
