"""Bake an object's look from real frames with known poses into picture textures.

For a mesh of planar polygon faces (a ``.cao`` model's quads, an OBJ's polygons: triangles are
grouped back into the planes they came from, ``planar_facets``), each face gets a square tile of
an atlas. In every frame with a pose, a face turned towards the camera and not hidden (the
renderer's z-buffer, ``raster.rasterise``, must show that face at the pixel) has its
pixels unwarped into the tile: each texel is a point of the face's plane, projected through the
frame's pinhole camera (the sources undistort) and sampled bilinearly. The views are blended by
weight ``cos(angle) * (f / distance)**2`` per texel, the image pixels that view spends on a unit of
the face: a face seen squarely and closely counts most, a grazing or distant view little. Texels
that no frame saw keep the mesh's colour. ``write_textured_object`` writes the atlas, an OBJ + MTL
with per-face UVs into it, and an object TOML that uses them (the source's keypoints, frame,
envelope and settings), which ``oovpipe.objects`` reads as any mesh with a UV texture.
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from oovpipe.errors import UserError
from oovpipe.frame import Frame
from oovpipe.objects.model import Mesh, ObjectModel

MAX_ATLAS_TEXELS = 64 * 2**20   # 8192 x 8192: beyond it a curved mesh's triangles, not faces


@dataclass(frozen=True)
class Facet:
    """One planar face of a mesh. ``triangles``: [k] indices into ``mesh.faces``; the face's
    bounding rectangle is ``origin + u * u_axis + v * v_axis`` for u in [0, extent[0]], v in
    [0, extent[1]] (metres); ``normal`` points out (the renderer's winding); ``color``: [3] uint8."""

    triangles: np.ndarray
    origin: np.ndarray
    u_axis: np.ndarray
    v_axis: np.ndarray
    normal: np.ndarray
    extent: np.ndarray
    color: np.ndarray

    def plane_uv(self, pts: np.ndarray) -> np.ndarray:
        """[n x 3] object points on the face -> [n x 2] (u, v) metres."""
        d = pts - self.origin
        return np.stack([d @ self.u_axis, d @ self.v_axis], axis=1)


def planar_facets(mesh: Mesh, angle_tol_deg: float = 1.0, rel_dist_tol: float = 1e-4) -> list[Facet]:
    """Triangles joined along shared edges (vertices matched by position) where they lie in one
    plane (normals within ``angle_tol_deg``, offsets within ``rel_dist_tol`` of the mesh's size)."""
    v = mesh.vertices
    tri = v[mesh.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(n, axis=1)
    n = n / np.maximum(area, 1e-18)[:, None]
    size = float(np.ptp(v, axis=0).max())
    key = np.round(v / (size * 1e-6)).astype(np.int64)   # vertices at one position share a key (OBJ seams)
    vid = {}
    ids = np.array([vid.setdefault(tuple(k), len(vid)) for k in key])
    parent = list(range(len(tri)))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    cos_tol = np.cos(np.radians(angle_tol_deg))
    edges: dict[tuple[int, int], list[int]] = {}
    for f, face in enumerate(mesh.faces):
        if area[f] <= 0:
            continue
        for a, b in ((0, 1), (1, 2), (2, 0)):
            e = (ids[face[a]], ids[face[b]])
            edges.setdefault((min(e), max(e)), []).append(f)
    for fs in edges.values():
        for g in fs[1:]:
            f = fs[0]
            if n[f] @ n[g] > cos_tol and abs((tri[g, 0] - tri[f, 0]) @ n[f]) < rel_dist_tol * size:
                parent[root(g)] = root(f)
    groups: dict[int, list[int]] = {}
    for f in range(len(tri)):
        if area[f] > 0:
            groups.setdefault(root(f), []).append(f)
    facets = []
    for members in groups.values():
        members = np.array(sorted(members))
        big = members[np.argmax(area[members])]
        normal = n[big]
        u_axis = tri[big, 1] - tri[big, 0]          # along the face's first edge, as cao_mesh's UVs
        u_axis /= np.linalg.norm(u_axis)
        v_axis = np.cross(normal, u_axis)
        pts = tri[members].reshape(-1, 3)
        uv = (pts - pts[0]) @ np.stack([u_axis, v_axis]).T
        lo, hi = uv.min(0), uv.max(0)
        origin = pts[0] + lo[0] * u_axis + lo[1] * v_axis
        facets.append(Facet(members, origin, u_axis, v_axis, normal, hi - lo, mesh.colors[big].copy()))
    return facets


@dataclass(frozen=True)
class BakeConfig:
    """``size``: each face's tile, px (square; the face's rectangle is stretched onto it);
    ``margin``: px of the tile's border repeated from its edge, so that mip levels do not mix
    neighbouring tiles; ``min_cos``: views more grazing than this are left out; ``erode_px``: a
    face's image region is shrunk by this much, so that a pose a pixel off does not smear the
    background or the next face into its edge; ``power``: the views' weights are raised to it
    (above 1 the best views dominate: sharper where poses disagree by a pixel, more seams)."""

    size: int = 256
    margin: int = 4
    min_cos: float = 0.2
    erode_px: int = 2
    power: float = 1.0


@dataclass(frozen=True)
class Baked:
    """``tiles``: [P x S x S x 3] uint8, one per facet (row 0 at the face's +v edge: v up);
    ``seen``: [P] share of each tile's texels some view saw; ``views``: [P] frames each facet was
    seen in; ``frames``: the indices of the frames used."""

    facets: tuple[Facet, ...]
    tiles: np.ndarray
    seen: np.ndarray
    views: np.ndarray
    frames: tuple[int, ...]
    config: BakeConfig


def texel_points(facet: Facet, cfg: BakeConfig) -> np.ndarray:
    """The tile's interior texel centres as object points: [S' x S' x 3], S' = size - 2 margin."""
    inner = cfg.size - 2 * cfg.margin
    t = (np.arange(inner) + 0.5) / inner
    u = t * facet.extent[0]
    v = (1 - t) * facet.extent[1]                 # row 0 at the top: v up
    return facet.origin + u[None, :, None] * facet.u_axis + v[:, None, None] * facet.v_axis


def bake(obj: ObjectModel, frames: Iterable[Frame], cfg: BakeConfig = BakeConfig()) -> Baked:
    """Blend the faces of ``obj`` seen in ``frames`` (each with ``gt``, T_cam_obj; frames without one
    are skipped) into one tile per planar face."""
    from oovpipe.raster import rasterise

    if cfg.size - 2 * cfg.margin < 4:
        raise UserError(f"texture size {cfg.size} px leaves no room inside its {cfg.margin} px margin; give 16 px or more")
    facets = planar_facets(obj.mesh)
    if len(facets) * cfg.size**2 > MAX_ATLAS_TEXELS:
        raise UserError(f"object {obj.name}: {len(facets)} planar faces of {cfg.size} px each would make an atlas beyond "
                        f"{MAX_ATLAS_TEXELS // 2**20} Mpx; texture bakes meshes of a few planar polygons (a .cao model, "
                        "a box): give a smaller --size or a mesh of fewer faces")
    facet_of = np.full(len(obj.mesh.faces), -1, np.int64)
    for i, fa in enumerate(facets):
        facet_of[fa.triangles] = i
    points = [texel_points(fa, cfg) for fa in facets]
    inner = cfg.size - 2 * cfg.margin
    acc = np.zeros((len(facets), inner, inner, 3), np.float64)
    wsum = np.zeros((len(facets), inner, inner), np.float64)
    views = np.zeros(len(facets), np.int64)
    used = []
    kernel = np.ones((2 * cfg.erode_px + 1,) * 2, np.uint8) if cfg.erode_px > 0 else None
    for frame in frames:
        if frame.gt is None:
            continue
        used.append(frame.index)
        cam, pose = frame.camera, frame.gt
        tri_img, _, _ = rasterise(obj.mesh, cam, pose, with_uv=False)
        fac_img = np.where(tri_img >= 0, facet_of[np.maximum(tri_img, 0)], -1)
        image = frame.image.astype(np.float32)
        centre = pose.camera_centre()
        for i, fa in enumerate(facets):
            region = (fac_img == i).astype(np.uint8)
            if kernel is not None:
                region = cv2.erode(region, kernel)
            if not region.any():
                continue
            P = points[i].reshape(-1, 3)
            ray = centre - P
            dist = np.linalg.norm(ray, axis=1)
            cos = ray @ fa.normal / np.maximum(dist, 1e-12)
            pc = pose.apply(P)
            z = pc[:, 2]
            x = pc[:, 0] / np.maximum(z, 1e-9) * cam.K[0, 0] + cam.K[0, 2]
            y = pc[:, 1] / np.maximum(z, 1e-9) * cam.K[1, 1] + cam.K[1, 2]
            xi, yi = np.rint(x).astype(np.int64), np.rint(y).astype(np.int64)
            inside = (z > 0) & (xi >= 0) & (xi < cam.width) & (yi >= 0) & (yi < cam.height)
            ok = inside & (cos > cfg.min_cos)
            ok[ok] = region[yi[ok], xi[ok]] > 0
            if not ok.any():
                continue
            views[i] += 1
            sample = cv2.remap(image, x.reshape(inner, inner).astype(np.float32), y.reshape(inner, inner).astype(np.float32),
                               cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            f = 0.5 * (cam.K[0, 0] + cam.K[1, 1])
            w = np.where(ok, (cos * (f / np.maximum(dist, 1e-9)) ** 2) ** cfg.power, 0.0).reshape(inner, inner)
            acc[i] += w[..., None] * sample
            wsum[i] += w
    if not used:
        raise UserError("no frame in the selection carries a pose (/object/pose); record the poses with "
                        "`oovpipe record --poses FILE` or choose --frames that have them")
    tiles = np.empty((len(facets), cfg.size, cfg.size, 3), np.uint8)
    for i, fa in enumerate(facets):
        seen = wsum[i] > 0
        t = np.where(seen[..., None], acc[i] / np.maximum(wsum[i], 1e-300)[..., None], fa.color.astype(np.float64))
        t = np.clip(np.rint(t), 0, 255).astype(np.uint8)
        if seen.any() and not seen.all():
            # the texels no view saw (the eroded rim, a corner out of every frame) continue the
            # seen ones, instead of a flat colour that would draw a false edge around the face
            t = cv2.inpaint(t, (~seen).astype(np.uint8), 3, cv2.INPAINT_TELEA)
        m = cfg.margin
        tiles[i] = cv2.copyMakeBorder(t, m, m, m, m, cv2.BORDER_REPLICATE)
    seen = (wsum > 0).reshape(len(facets), -1).mean(1)
    return Baked(tuple(facets), tiles, seen, views, tuple(used), cfg)


def atlas(baked: Baked) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """The tiles in a grid, ceil(sqrt(P)) columns: the image [H x W x 3] and each tile's (row, col)."""
    P, S = len(baked.tiles), baked.config.size
    cols = int(np.ceil(np.sqrt(P)))
    rows = int(np.ceil(P / cols))
    img = np.zeros((rows * S, cols * S, 3), np.uint8)
    cells = [(i // cols, i % cols) for i in range(P)]
    for tile, (r, c) in zip(baked.tiles, cells):
        img[r * S:(r + 1) * S, c * S:(c + 1) * S] = tile
    return img, cells


def _toml_value(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, str):
        return '"' + x.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        return repr(float(x))
    if isinstance(x, list):
        return "[" + ", ".join(_toml_value(e) for e in x) + "]"
    if isinstance(x, dict):   # a nested table ([tracking.search]) as an inline one
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in x.items()) + "}"
    raise TypeError(f"cannot write {type(x).__name__} to TOML")


def dump_toml(data: dict) -> str:
    """The object format's TOML (scalars and lists at the top, then one level of tables)."""
    top = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    out = "\n".join(top) + "\n"
    for k, v in data.items():
        if isinstance(v, dict):
            out += f"\n[{k}]\n" + "".join(f"{kk} = {_toml_value(vv)}\n" for kk, vv in v.items())
    return out


def write_textured_object(source: dict, mesh: Mesh, baked: Baked, out_dir: Path, header: str = "") -> Path:
    """Write ``NAME.png`` (the atlas), ``NAME.obj`` + ``NAME.mtl`` (``mesh``'s triangles in the object's
    frame, UVs into the atlas) and ``NAME.toml`` (``source``, the object's TOML as a dict, with the
    mesh instead of its shape and ``[tracking] pictures = true``) into ``out_dir``; returns the
    TOML's path."""
    name = source["name"]
    out_dir.mkdir(parents=True, exist_ok=True)
    img, cells = atlas(baked)
    H, W = img.shape[:2]
    S, m = baked.config.size, baked.config.margin
    gray = (img[..., 0] == img[..., 1]).all() and (img[..., 1] == img[..., 2]).all()
    if not cv2.imwrite(str(out_dir / f"{name}.png"), img[..., 0] if gray else cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
        raise UserError(f"{out_dir}: cannot write {name}.png; check the folder")
    lines = [f"# {name}: baked by oovpipe texture; UVs into {name}.png (v up)", f"mtllib {name}.mtl", "usemtl baked"]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.vertices]
    vt, fl = [], []
    for i, fa in enumerate(baked.facets):
        r, c = cells[i]
        for t in fa.triangles:
            uv = fa.plane_uv(mesh.vertices[mesh.faces[t]]) / np.maximum(fa.extent, 1e-12)
            px = c * S + m + uv[:, 0] * (S - 2 * m)
            py = r * S + m + (1 - uv[:, 1]) * (S - 2 * m)
            k = len(vt)
            vt += [f"vt {x / W:.9g} {1 - y / H:.9g}" for x, y in zip(px, py)]
            fl.append("f " + " ".join(f"{mesh.faces[t][j] + 1}/{k + j + 1}" for j in range(3)))
    (out_dir / f"{name}.obj").write_text("\n".join(lines + vt + fl) + "\n")
    (out_dir / f"{name}.mtl").write_text(f"newmtl baked\nKa 1 1 1\nKd 1 1 1\nmap_Kd {name}.png\n")
    data = {k: v for k, v in source.items() if k not in ("parts", "mesh", "color")}
    data = {"name": name, **data, "mesh": f"{name}.obj"}
    data["tracking"] = {**data.get("tracking", {}), "pictures": True}   # its real pictures polish the pose
    path = out_dir / f"{name}.toml"
    path.write_text(header + dump_toml(data))
    tomllib.loads(path.read_text())   # what we wrote must read back
    return path


def comparison(obj_baked: ObjectModel, frames: list[Frame], crop: int = 200) -> np.ndarray:
    """Per frame (each with a pose), the real image around the object above the baked object rendered
    at that pose (flat light, no noise, black background), as one picture: [2 crop x n crop x 3]."""
    from oovpipe.geometry import project
    from oovpipe.raster import flat, rasterise

    cols = []
    for fr in frames:
        face, uv, _ = rasterise(obj_baked.mesh, fr.camera, fr.gt)
        rendered = flat(obj_baked.mesh, face, uv, np.zeros_like(fr.image))
        c = project(fr.camera, fr.gt, obj_baked.centre[None])[0]
        pts = project(fr.camera, fr.gt, obj_baked.mesh.vertices)
        half = max(40.0, 0.6 * float(np.ptp(pts, axis=0).max()))
        x0, y0 = c - half
        A = np.array([[crop / (2 * half), 0, -x0 * crop / (2 * half)], [0, crop / (2 * half), -y0 * crop / (2 * half)]])
        real = cv2.warpAffine(fr.image, A, (crop, crop), flags=cv2.INTER_AREA)
        ren = cv2.warpAffine(rendered, A, (crop, crop), flags=cv2.INTER_AREA)
        for im, text in ((real, f"frame {fr.index}"), (ren, "baked")):
            cv2.putText(im, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 0), 1, cv2.LINE_AA)
        cols.append(np.vstack([real, ren]))
    return np.hstack(cols)
