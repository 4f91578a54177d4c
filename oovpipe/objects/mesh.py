"""Meshes of an object: boxes with procedural or picture textures, merged parts, and mesh files
(OBJ / PLY / GLB through trimesh, with their UV texture; ViSP's ``.cao`` through ``objects.cao``)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from oovpipe.errors import UserError
from oovpipe.objects.model import BOX_FACES, TEXTURES, Mesh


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


def load_mesh_file(path: Path, color) -> Mesh:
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
