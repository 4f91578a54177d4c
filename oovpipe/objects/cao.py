"""ViSP's CAD format ``.cao`` (``vpMbTracker::loadCAOModel``, ViSP 3.x) read into a ``Mesh``.

The layout, one section after the other, each a count line then that many lines::

    V1                          (V2: each point line also holds two image coordinates, skipped)
    load("part.cao", t=[x; y; z], tu=[a; b; c], R=[...])   (optional, any number, before the points)
    # 3D points                 count, then "x y z" in metres
    # 3D lines                  count, then "i j" point indices
    # Faces from 3D lines       count, then "n l0 l1 ... l(n-1)" line indices
    # Faces from 3D points      count, then "n i0 i1 ... i(n-1)" point indices
    # 3D cylinders              count, then "i j radius"        (optional in old files)
    # 3D circles                count, then "radius c i j"      (optional in old files)

A line starting with ``#`` is a comment; whatever follows the numbers a line needs is ignored (ViSP
reads ``name=...`` parameters and trailing comments there). A part's points are mapped by its
``load`` transform (p' = R p + t; ``tu`` is a rotation vector, in rad or with ``deg``), the path is
relative to the file that loads it, and ViSP's frame is kept as it is: no recentring, so that poses
compare with ViSP's.

What is read: faces from points (polygons triangulated as fans, the order kept: ViSP's faces are
counter-clockwise seen from outside, as the renderer's back-face test wants) and faces from lines
where the lines close one simple loop. Lines that bound no face are edges ViSP tracks with no
surface: they are left out, and a model of lines alone is refused. Cylinders and circles are refused
(one ``UserError``), not approximated.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from oovpipe.errors import UserError
from oovpipe.geometry import quat_from_rotvec, quat_to_matrix
from oovpipe.objects.model import TEXTURES, Mesh

MAX_ITEMS = 100_000   # ViSP's own limit per section (maxDataCAO)
_LOAD = re.compile(r'^[lL]oad\s*\(\s*"([^"]+)"(.*)\)')


class _Lines:
    """The file's data lines (comments and blank lines dropped), each with its line number."""

    def __init__(self, path: Path):
        self.path = path
        try:
            text = path.read_text(errors="replace")
        except OSError as e:
            raise UserError(f"{path}: cannot read the .cao model ({type(e).__name__}); check the file") from None
        self.items = [(n, s.strip()) for n, s in enumerate(text.splitlines(), 1)
                      if s.strip() and not s.lstrip().startswith("#")]
        self.i = 0

    def more(self) -> bool:
        return self.i < len(self.items)

    def peek(self) -> str:
        return self.items[self.i][1] if self.more() else ""

    def numbers(self, count: int, what: str, kinds: str) -> list[float]:
        """The first ``count`` numbers of the next line (``kinds``: one letter each, i int, f float)."""
        if not self.more():
            raise UserError(f"{self.path}: ends where {what} should be; complete the .cao model (ViSP's V1 layout)")
        n, s = self.items[self.i]
        self.i += 1
        tokens = s.split()
        try:
            if len(tokens) < count:
                raise ValueError
            return [int(t) if k == "i" else float(t) for t, k in zip(tokens[:count], kinds)]
        except ValueError:
            raise UserError(f"{self.path}:{n}: expected {what}, got {s!r}; fix the .cao model") from None

    def count(self, what: str) -> int:
        (c,) = self.numbers(1, f"the number of {what}", "i")
        if not 0 <= c <= MAX_ITEMS:
            raise UserError(f"{self.path}: {c} {what}; a .cao section holds 0 to {MAX_ITEMS}")
        return c

    def where(self) -> str:
        return f"{self.path}:{self.items[self.i - 1][0]}"


def _transform(params: str, where: str) -> np.ndarray:
    """A ``load`` line's ``t=[..]``, ``tu=[..]`` or ``R=[..]`` as a 4x4 matrix (ViSP: 3 values ; apart)."""
    T = np.eye(4)
    try:
        for key, body in re.findall(r"(\w+)\s*=\s*\[([^\]]*)\]", params):
            values = [v.strip() for v in body.split(";")]
            if key == "t" and len(values) == 3:
                T[:3, 3] = [float(v) for v in values]
            elif key == "tu" and len(values) == 3:
                tu = [np.radians(float(v.replace("deg", ""))) if "deg" in v else float(v.replace("rad", ""))
                      for v in values]
                T[:3, :3] = quat_to_matrix(quat_from_rotvec(np.array(tu)))
            elif key == "R" and len(values) == 9:
                T[:3, :3] = np.array([float(v) for v in values]).reshape(3, 3)
            else:
                raise ValueError
    except ValueError:
        raise UserError(f"{where}: cannot read the load(...) transform {params.strip(', ')!r}; give t=[x; y; z] "
                        "and tu=[a; b; c] (rad, or with deg) or R=[9 values]") from None
    return T


def _loop(segments: list[tuple[int, int]]) -> list[int] | None:
    """The points of a closed simple loop the segments form, in order, or None."""
    first, *rest = segments
    order = [first[0], first[1]]
    while rest:
        nxt = next((s for s in rest if order[-1] in s), None)
        if nxt is None:
            return None
        rest.remove(nxt)
        order.append(nxt[1] if nxt[0] == order[-1] else nxt[0])
    if order[-1] != order[0] or len(set(order[:-1])) != len(order) - 1 or len(order) < 4:
        return None
    return order[:-1]


def read_cao(path: str | Path) -> tuple[np.ndarray, list[list[int]]]:
    """The model's points ([V x 3] metres, in the file's frame) and faces (point-index polygons),
    parts included. Each problem is one ``UserError`` naming the file (and line)."""
    points, faces = _read(Path(path), np.eye(4), ())
    if not faces:
        raise UserError(f"{path}: the model has no faces (lines alone, or nothing); oovpipe renders surfaces: "
                        "give faces from points or from closed loops of lines")
    return points, faces


def _read(path: Path, T: np.ndarray, _seen: tuple[Path, ...]) -> tuple[np.ndarray, list[list[int]]]:
    if not path.is_file():
        raise UserError(f"{path}: .cao model not found" + (f" (loaded by {_seen[-1]}); put the part file there or fix "
                                                              "its load(...) line" if _seen else "; check the path"))
    lines = _Lines(path)
    version = lines.peek()
    if not re.fullmatch(r"V\d+\b.*", version):
        raise UserError(f"{path}: not a ViSP .cao model (its first line must be V1); give a .cao file")
    v2 = version.startswith("V2")
    lines.i += 1
    points: list[np.ndarray] = []
    faces: list[list[int]] = []

    def add(pts: np.ndarray, fs: list[list[int]]) -> None:
        off = sum(len(p) for p in points)
        points.append(pts)
        faces.extend([[i + off for i in f] for f in fs])

    while lines.more() and lines.peek()[:1] in "lL":
        m = _LOAD.match(lines.peek())
        lines.i += 1
        if m is None:
            raise UserError(f"{lines.where()}: cannot read {lines.items[lines.i - 1][1]!r}; write "
                            'load("part.cao") with optional , t=[x; y; z], tu=[a; b; c]')
        part = Path(m.group(1))
        part = part if part.is_absolute() else path.parent / part
        if part.resolve() in {p.resolve() for p in _seen + (path,)}:
            continue   # ViSP skips a cyclic load with a warning
        add(*_read(part, T @ _transform(m.group(2), lines.where()), _seen + (path,)))
    if not lines.more() and points:
        return _joined(points, faces)   # a file of parts only

    n = lines.count("3D points")
    local = np.array([lines.numbers(5 if v2 else 3, "a point: x y z" + (" i j" if v2 else ""), "fffii")[:3]
                      for _ in range(n)], float).reshape(-1, 3)
    if not np.isfinite(local).all():
        raise UserError(f"{path}: a point has a non-finite coordinate; fix the .cao model")
    local = local @ T[:3, :3].T + T[:3, 3]

    def index(i: int, limit: int, what: str) -> int:
        if not 0 <= i < limit:
            raise UserError(f"{lines.where()}: {what} {i} does not exist (the file declares {limit}, numbered from 0); "
                            "fix the face or the count")
        return i

    segments = []
    for _ in range(lines.count("3D lines")):
        a, b = lines.numbers(2, "a line: two point indices", "ii")
        segments.append((index(a, n, "point"), index(b, n, "point")))
    local_faces = []
    for _ in range(lines.count("faces from 3D lines")):
        (k,) = lines.numbers(1, "a face: its number of lines then their indices", "i")
        lines.i -= 1
        ids = [index(int(x), len(segments), "line") for x in lines.numbers(k + 1, f"a face of {k} lines", "i" * (k + 1))[1:]]
        loop = _loop([segments[i] for i in ids]) if ids else None
        if loop is None:
            raise UserError(f"{lines.where()}: the face's lines {ids} do not close one simple polygon; list lines that "
                            "join end to end, or give the face from points")
        local_faces.append(loop)
    for _ in range(lines.count("faces from 3D points")):
        (k,) = lines.numbers(1, "a face: its number of points then their indices", "i")
        lines.i -= 1
        if k < 3:
            raise UserError(f"{lines.where()}: a face needs 3 or more points, not {k}; fix the .cao model")
        ids = lines.numbers(k + 1, f"a face of {k} point indices", "i" * (k + 1))[1:]
        local_faces.append([index(i, n, "point") for i in ids])
    for what in ("3D cylinders", "3D circles"):   # both optional at the end (ViSP's older files)
        if lines.more() and lines.count(what) > 0:
            raise UserError(f"{lines.where()}: {what} are not read (only faces); model them as faces from points "
                            "(a prism for a cylinder) or remove them")
    add(local, local_faces)
    return _joined(points, faces)


def _joined(points: list[np.ndarray], faces: list[list[int]]) -> tuple[np.ndarray, list[list[int]]]:
    return (np.concatenate(points) if points else np.zeros((0, 3))), faces


def cao_mesh(path: str | Path, color=(160, 160, 160)):
    """The ``.cao`` model as a ``Mesh``: each polygon a fan of triangles, UVs in metres on its plane
    (u along its first edge), one colour, no texture."""

    v, polygons = read_cao(path)
    tris, uvs = [], []
    for poly in polygons:
        p = v[poly]
        u_axis = p[1] - p[0]
        normal = np.cross(p[1] - p[0], p[2] - p[0])
        if not np.linalg.norm(u_axis) > 0 or not np.linalg.norm(normal) > 0:
            continue   # a degenerate polygon has no surface to draw
        u_axis /= np.linalg.norm(u_axis)
        v_axis = np.cross(normal / np.linalg.norm(normal), u_axis)
        puv = (p - p[0]) @ np.stack([u_axis, v_axis]).T
        for j in range(1, len(poly) - 1):
            tris.append([poly[0], poly[j], poly[j + 1]])
            uvs.append(puv[[0, j, j + 1]])
    if not tris:
        raise UserError(f"{path}: every face of the model is degenerate (no area); fix the .cao model")
    F = len(tris)
    return Mesh(v, np.array(tris, np.int64), np.tile(np.asarray(color, np.uint8), (F, 1)),
                np.full(F, TEXTURES.index("none")), np.array(uvs, float))
