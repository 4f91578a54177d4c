"""Learning from a user's own unlabelled video (``oovpipe adapt``): in rounds, track the recording
with the current networks and look; keep the frames whose pose a label-free check confirms
(``check_frame``: the mesh's edges on image edges, the pictures' correlation, the networks' peaks
near the pose's keypoints); bake the faces that the object's look lacks from those frames
(``fill_unseen``); write them as COCO pseudo-labels beside the user's labels; fine-tune each
network on both (``fine_tune``); report the round. Every file of a round is written under a
``.part`` folder renamed into place once the round is whole, so a stopped or failed round leaves
nothing half-written."""

from __future__ import annotations

import json
import os
import shutil
import tomllib
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from oovpipe.errors import UserError
from oovpipe.frame import Frame
from oovpipe.geometry import Pose, project
from oovpipe.io.files import write_json
from oovpipe.objects import ObjectModel, load_object, object_file
from oovpipe.synth.views import TURN_DEG


@dataclass(frozen=True)
class CheckConfig:
    """A frame's pose is accepted where at least ``min_edges`` of the mesh's edge samples seen at
    it have an image edge within 2 px across them (of at least ``min_samples``); where the faces in
    view have pictures, their correlation with the frame is ``min_ncc`` or more; and the networks'
    peaks of value ``min_peak`` or more (the main network's and, where it rode along, the in-view
    one's) lie within ``max_offset`` of the object's projected size, as a median, of the pose's
    keypoints (at least ``min_peaks`` of them)."""

    min_edges: float = 0.45
    min_samples: int = 16
    min_ncc: float = 0.8
    min_peak: float = 0.3
    max_offset: float = 0.1
    min_peaks: int = 3


@dataclass(frozen=True)
class FrameCheck:
    """One frame's check: ``edges`` the share of edge samples on image edges (of ``samples``),
    ``ncc`` the pictures' correlation (nan: no picture in view), ``offset`` the peaks' median
    distance from the pose's keypoints in object sizes (nan: too few peaks); ``why`` names the
    first test it failed ("" where accepted)."""

    index: int
    pose: Pose | None
    edges: float
    samples: int
    ncc: float
    offset: float
    peaks: int
    why: str

    @property
    def accepted(self) -> bool:
        return self.why == ""

    def as_dict(self) -> dict:
        return {"frame": self.index, "accepted": self.accepted, "why": self.why, "edges": round(self.edges, 3),
                "samples": self.samples, "ncc": None if np.isnan(self.ncc) else round(self.ncc, 3),
                "offset": None if np.isnan(self.offset) else round(self.offset, 3), "peaks": self.peaks}


def peak_offset(heat, camera, obj: ObjectModel, pose: Pose, min_peak: float) -> tuple[float, int]:
    """The median distance of the maps' confident peaks (``heat``'s and its support's) from
    ``pose``'s keypoints, over the object's projected size; nan where no peak is confident."""
    uv = project(camera, pose, obj.mesh.vertices)
    size = float(np.linalg.norm(np.ptp(uv, axis=0)))
    want = project(camera, pose, obj.keypoints)
    d = []
    for h in (heat, *(m for m, _ in heat.support)):
        p, v = h.peaks()
        ok = v >= min_peak
        d.append(np.linalg.norm(p[ok] - want[ok], axis=1))
    d = np.concatenate(d)
    if not len(d) or size <= 0:
        return float("nan"), 0
    return float(np.median(d) / size), int(len(d))


def check_frame(frame: Frame, heat, pose: Pose | None, obj: ObjectModel, cfg: CheckConfig = CheckConfig(),
                edges=None) -> FrameCheck:
    """The label-free check of ``pose`` on ``frame`` (see ``CheckConfig``)."""
    from oovpipe.pose.edges import edge_support
    from oovpipe.pose.picture import picture_agreement

    if pose is None or (pose.apply(obj.mesh.vertices)[:, 2] <= 1e-3).any():
        return FrameCheck(frame.index, pose, 0.0, 0, float("nan"), float("nan"), 0, "no pose")
    on, sampled = edge_support(frame.image, frame.camera, obj, pose, edges=edges)
    share = on / sampled if sampled else 0.0
    ncc, _ = picture_agreement(frame.image, frame.camera, obj, pose) if obj.mesh.pictures else (float("nan"), 0)
    offset, n = peak_offset(heat, frame.camera, obj, pose, cfg.min_peak)
    why = ""
    if sampled < cfg.min_samples:
        why = f"{sampled} edge samples"
    elif share < cfg.min_edges:
        why = f"edges {share:.2f}"
    elif not np.isnan(ncc) and ncc < cfg.min_ncc:
        why = f"pictures {ncc:.2f}"
    elif n < cfg.min_peaks:
        why = f"{n} confident peaks"
    elif offset > cfg.max_offset:
        why = f"peaks {offset:.2f} off"
    return FrameCheck(frame.index, pose, share, sampled, ncc, offset, n, why)


class Checker:
    """A tracking sink: checks the chosen frames' estimates (``check_frame``) and keeps the
    accepted frames (their images and poses) for baking and labels."""

    name = "check"

    def __init__(self, obj: ObjectModel, chosen: set[int], cfg: CheckConfig = CheckConfig(), on_frame=None):
        from oovpipe.pose.edges import mesh_edges

        self.obj, self.chosen, self.cfg, self.on_frame = obj, chosen, cfg, on_frame
        self.edges = mesh_edges(obj.mesh)
        self.checks: list[FrameCheck] = []
        self.accepted: list[Frame] = []     # each with its checked pose as ``gt``

    def __call__(self, frame: Frame, heat, est) -> None:
        if frame.index in self.chosen:
            c = check_frame(frame, heat, est.pose if est.fresh else None, self.obj, self.cfg, self.edges)
            self.checks.append(c)
            if c.accepted:
                self.accepted.append(replace(frame, gt=c.pose, jpeg=None))
        if self.on_frame is not None:
            self.on_frame(frame.index)


# ---------------------------------------------------------------------------------------------
# the look: faces the current texture lacks, baked from the accepted frames


def facet_tiles(obj: ObjectModel, facets, size: int) -> np.ndarray:
    """The object's current look of each planar face, sampled onto ``bake``'s tile grid (the
    interior texels, without the margin): [P x S' x S' x 3] float, the mesh's colour times its
    picture (or its colour alone where the face has none)."""
    from oovpipe.objects.bake_texture import BakeConfig, texel_points
    from oovpipe.raster import bilinear_rgb

    cfg = BakeConfig(size=size)
    mesh = obj.mesh
    out = []
    for fa in facets:
        P = texel_points(fa, cfg)
        inner = P.shape[0]
        pts = P.reshape(-1, 3)
        uv = fa.plane_uv(pts)
        rgb = np.repeat(mesh.colors[fa.triangles[0]][None].astype(np.float64), len(pts), 0)
        for t in fa.triangles:
            corners = fa.plane_uv(mesh.vertices[mesh.faces[t]])
            T = np.array([corners[1] - corners[0], corners[2] - corners[0]]).T
            if abs(np.linalg.det(T)) < 1e-18:
                continue
            b = np.linalg.solve(T, (uv - corners[0]).T).T          # barycentric (b1, b2)
            inside = (b[:, 0] >= -1e-9) & (b[:, 1] >= -1e-9) & (b.sum(1) <= 1 + 1e-9)
            if not inside.any():
                continue
            colour = mesh.colors[t].astype(np.float64)
            pic = int(mesh.picture[t])
            if pic < 0:
                rgb[inside] = colour
                continue
            tuv = mesh.uv[t]
            w = np.c_[1 - b[inside].sum(1), b[inside]]
            texuv = w @ tuv                                             # 0..1, v up
            img = mesh.pictures[pic][0]
            h, wd = img.shape[:2]
            rgb[inside] = colour * bilinear_rgb(img, texuv[:, 0] * wd - 0.5, (1 - texuv[:, 1]) * h - 0.5)
        out.append(rgb.reshape(inner, inner, 3))
    return np.stack(out)


@dataclass(frozen=True)
class Filled:
    """What a round's bake did: ``toml`` the object with its new look (None: nothing to fill),
    ``faces`` the faces filled (facet indices), ``lacking`` those without a picture before and
    ``seen`` the share of each one's texels the accepted frames saw, ``atlas_before``/``atlas_after``
    [H x W x 3] uint8 pictures of the look."""

    toml: Path | None
    faces: tuple[int, ...]
    lacking: tuple[int, ...]
    seen: tuple[float, ...]
    atlas_before: np.ndarray
    atlas_after: np.ndarray


def fill_unseen(obj: ObjectModel, source: dict, frames: list[Frame], out_dir: Path, size: int = 256,
                flat_std: float = 3.0, min_seen: float = 0.5, header: str = "") -> Filled:
    """Bake ``frames`` (each with its pose as ``gt``) into the faces whose current look is flat
    (its gray values spread by less than ``flat_std``: no picture) and that the frames saw over
    ``min_seen`` of; the other faces keep their look. Writes the textured object into ``out_dir``
    where a face was filled."""
    from oovpipe.objects.bake_texture import BakeConfig, Baked, atlas, bake, planar_facets, write_textured_object

    cfg = BakeConfig(size=size)
    facets = planar_facets(obj.mesh)
    now = facet_tiles(obj, facets, size)
    gray = now @ np.array([0.299, 0.587, 0.114])
    lacking = tuple(int(i) for i in np.flatnonzero(gray.reshape(len(facets), -1).std(1) < flat_std))
    m = cfg.margin
    tiles = np.stack([cv2.copyMakeBorder(np.clip(np.rint(t), 0, 255).astype(np.uint8), m, m, m, m, cv2.BORDER_REPLICATE)
                      for t in now])
    before = Baked(tuple(facets), tiles.copy(), np.ones(len(facets)), np.zeros(len(facets), np.int64), (), cfg)
    filled: tuple[int, ...] = ()
    seen = tuple(0.0 for _ in lacking)
    if lacking and frames:
        new = bake(obj, frames, cfg)
        seen = tuple(float(new.seen[i]) for i in lacking)
        filled = tuple(i for i in lacking if new.seen[i] >= min_seen)
        for i in filled:
            tiles[i] = new.tiles[i]
    after = replace(before, tiles=tiles)
    toml = write_textured_object(source, obj.mesh, after, out_dir, header) if filled else None
    return Filled(toml, filled, lacking, seen, atlas(before)[0], atlas(after)[0])


# ---------------------------------------------------------------------------------------------
# labels and networks


def write_pseudo_labels(frames: list[Frame], obj: ObjectModel, out: Path) -> int:
    """``frames`` (each with its checked pose as ``gt``) as PNGs in ``OUT_frames/`` and a COCO
    keypoints file ``out`` naming them (``label --from-poses``'s format)."""
    from oovpipe.io.files import write_png
    from oovpipe.io.photos import LabelledPhoto, write_coco

    folder = out.with_name(out.stem + "_frames")
    folder.mkdir(parents=True, exist_ok=True)
    photos = []
    for f in frames:
        png = folder / f"frame_{f.index:06d}.png"
        write_png(png, f.image)
        photos.append(LabelledPhoto(png, f.image, f.gt, project(f.camera, f.gt, obj.keypoints), 0.0))
    if photos:
        write_coco(photos, frames[0].camera, obj, out)
    return len(photos)


def merge_coco(files: Iterable[Path], out: Path) -> int:
    """One COCO keypoints file of several (the same category); image paths relative to ``out``'s
    folder where they lie under it (so that they hold when that folder is renamed), else absolute."""
    images, anns, cats = [], [], None
    home = out.parent.resolve()
    for f in files:
        data = json.loads(Path(f).read_text())
        ids = {}
        for im in data["images"]:
            ids[im["id"]] = len(images) + 1
            path = (Path(f).parent / im["file_name"]).resolve()
            name = str(path.relative_to(home)) if path.is_relative_to(home) else str(path)
            images.append({**im, "id": ids[im["id"]], "file_name": name})
        for a in data["annotations"]:
            anns.append({**a, "id": len(anns) + 1, "image_id": ids[a["image_id"]]})
        cats = cats or data["categories"]
    out.write_text(json.dumps({"images": images, "annotations": anns, "categories": cats}, indent=1))
    return len(anns)


@dataclass(frozen=True)
class Net:
    """A network to adapt: its weights (``path``: a checkpoint, or a ReNet ``.onnx``), label scale
    ``s``, ``arch`` and ``config``, the ONNX file that tracks with it now, and its training's turn of
    the views, label sigma, heatmaps' size and decoder (``train --turn``, ``--sigma``, ``--maps``,
    ``--decoder``; the rounds train on with the same)."""

    path: Path
    s: float
    arch: str
    config: str
    onnx: Path
    turn: float = TURN_DEG
    sigma: float = 4.0
    maps: int = 1
    decoder: str = "unet"


def read_net(path: Path, obj: ObjectModel, where: Path) -> Net:
    """A ``--net`` file: a checkpoint from ``oovpipe train`` (exported into ``where`` to track
    with) or an exported ReNet; refused in one line where its keypoints are not ``obj``'s."""
    from oovpipe.models import read_metadata, trained_turn
    from oovpipe.nn.export import export

    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such network; give a checkpoint from 'oovpipe train' (.pt) or an exported .onnx")
    if path.suffix == ".onnx":
        try:
            meta = read_metadata(path)
        except Exception as e:  # noqa: BLE001 - whatever ONNX Runtime cannot open is not a model
            raise UserError(f"{path}: not an ONNX model ({type(e).__name__}); give a model exported by "
                            "'oovpipe export' or its checkpoint") from None
        if meta.get("arch") != "renet":
            raise UserError(f"{path}: an exported {meta.get('arch', 'unknown')} network cannot be trained on; give "
                            "its checkpoint (.pt) from 'oovpipe train'")
        names, s, arch, config, onnx = json.loads(meta["keypoint_names"]), float(meta["s"]), "renet", meta["config"], path
        turn = trained_turn(meta)
        turn = TURN_DEG if turn is None else turn
        sigma = float(meta["sigma"]) * 128 / int(meta["M"]) if "sigma" in meta else 4.0   # written at M
        maps, decoder = 1, "unet"   # only a ReNet is trained on from its .onnx, and it has neither option
    else:
        from oovpipe.nn.train import load_checkpoint

        ck = load_checkpoint(path, need=("model", "train_config"))
        tc = ck["train_config"]
        names = ck.get("keypoint_names") or list(load_object(tc["object"]).keypoint_names)
        s, arch, config, turn = float(tc["s"]), tc["arch"], tc["config"], float(tc.get("turn", TURN_DEG))
        sigma, maps, decoder = float(tc.get("sigma", 4.0)), int(tc.get("maps", 1)), tc.get("decoder", "unet")
        onnx = where / f"{path.stem}.onnx"
    if tuple(names) != obj.keypoint_names:
        raise UserError(f"{path}: its keypoints {list(names)} are not the {obj.name} keypoints "
                        f"{list(obj.keypoint_names)}; give a network trained for {obj.name}")
    if path.suffix != ".onnx":
        where.mkdir(parents=True, exist_ok=True)
        export(path, onnx)
    return Net(path, s, arch, config, onnx, turn, sigma, maps, decoder)


def fine_tune(net: Net, object_toml: str, data: Path, val: Path | None, steps: int, lr: float, threads: int,
              out: Path, progress: Callable | None = None) -> tuple[Net, dict]:
    """``net`` trained on ``steps`` more on ``data`` (validated on ``val``), saved to ``out`` and
    exported beside it; returns the new ``Net`` and the last validation."""
    from oovpipe.nn.export import export
    from oovpipe.nn.train import TrainConfig, train

    cfg = TrainConfig(object=object_toml, s=net.s, arch=net.arch, config=net.config, data=str(data),
                      val_data=str(val) if val else None, steps=steps, lr=lr, threads=threads,
                      val_every=steps, init_from=str(net.path), turn=net.turn,
                      sigma=net.sigma, maps=net.maps, decoder=net.decoder)
    result = train(cfg, out, resume=False, progress=progress)
    if result.get("interrupted"):
        raise KeyboardInterrupt(result["interrupted"])
    onnx = out.with_suffix(".onnx")
    export(out, onnx, recipe="oovpipe adapt")
    last = result["history"][-1] if result["history"] else {}
    return replace(net, path=out, onnx=onnx), {k[4:]: round(v, 4) for k, v in last.items() if k.startswith("val_")}


# ---------------------------------------------------------------------------------------------
# the rounds


@dataclass(frozen=True)
class AdaptConfig:
    """``frames``: the video's frames to learn from; ``labels``: the user's COCO labels trained on
    beside them (None: the pseudo-labels alone); ``val``: labelled frames to report on (not
    trained on); ``rounds``, ``steps`` and ``lr`` of each fine-tune; ``settings``: ``track
    --set`` names over the object's defaults; ``bake``: fill the faces the look lacks."""

    frames: frozenset[int]
    labels: Path | None = None
    val: Path | None = None
    rounds: int = 2
    steps: int = 300
    lr: float = 5e-4
    threads: int = 2
    preset: str = "default"
    settings: dict = field(default_factory=dict)
    check: CheckConfig = CheckConfig()
    bake: bool = True
    texture_size: int = 256


def _replace_dir(part: Path, final: Path) -> None:
    if final.exists():
        shutil.rmtree(final)
    os.replace(part, final)


def track_and_check(rec: Path, obj: ObjectModel, nets: list[Net], cfg: AdaptConfig,
                    on_frame=None) -> Checker:
    """Track ``rec`` from its first frame to the last of ``cfg.frames`` with ``nets`` (the s < 1
    one as the main network, an s = 1 one in view; with none, the preset's) and check the chosen
    frames."""
    from oovpipe.config import resolve
    from oovpipe.io.mcap_source import McapSource
    from oovpipe.tracking import Tracker

    main = [n for n in nets if n.s < 1]
    in_view = [n for n in nets if n.s >= 1]
    settings = {**cfg.settings, "model": str((main or nets)[0].onnx)}
    if main and in_view:
        settings["in_view_model"] = str(in_view[0].onnx)
    elif not main:
        settings["in_view_model"] = "none"
    tcfg = resolve(obj, cfg.preset, settings)
    last = max(cfg.frames)
    src = McapSource(rec, max_frames=last + 1)
    checker = Checker(obj, set(cfg.frames), cfg.check, on_frame)
    tracker = Tracker(obj, config=tcfg, where=str(rec))
    tracker.run(src, sinks=[checker], overlap=tcfg.overlap)
    return checker


def check_recording(rec: Path, frames: frozenset[int]) -> int:
    """The recording's frame count, refused in one line where it holds none of ``frames``."""
    from oovpipe.io.mcap_source import McapSource

    n = len(McapSource(rec))
    if min(frames) >= n:
        raise UserError(f"{rec}: the recording has {n} frames (0-{n - 1}), none of --frames "
                        f"{min(frames)}-{max(frames)}; choose frames it has")
    return n


def check_bakeable(obj: ObjectModel, size: int) -> None:
    """Refuse, before any work, an object whose mesh ``bake`` cannot atlas (a curved mesh)."""
    from oovpipe.objects.bake_texture import MAX_ATLAS_TEXELS, planar_facets

    n = len(planar_facets(obj.mesh))
    if n * size**2 > MAX_ATLAS_TEXELS:
        raise UserError(f"object {obj.name}: its mesh has {n} planar faces, too many to bake its look; give a mesh "
                        "of planar polygons (a .cao model, a box) or pass --no-bake")


def adapt(rec: Path, object_ref: str, net_files: list[Path], out: Path, cfg: AdaptConfig,
          progress: Callable[[str, int, int], None] | None = None, echo: Callable[[str], None] = print) -> list[dict]:
    """The rounds (see the module's docstring); each round's files in ``out/roundK/``: ``check.json``
    (every chosen frame's check), ``pseudo.json`` + ``pseudo_frames/`` (the accepted frames'
    labels), ``train.json`` (those and ``cfg.labels``), ``object/`` (the look with faces filled,
    where any was), ``look-before.png`` / ``look-after.png``, and each network's checkpoint and
    ONNX; ``out/report.json`` the rounds' figures. Returns the rounds' rows."""
    obj = load_object(object_ref)
    source = tomllib.loads(object_file(object_ref).read_text())
    check_recording(rec, cfg.frames)
    if cfg.bake:
        check_bakeable(obj, cfg.texture_size)
    if cfg.labels is not None:
        from oovpipe.io.photos import coco_annotations

        list(coco_annotations(cfg.labels, obj))
    out.mkdir(parents=True, exist_ok=True)
    start = out / ".start.part"
    if start.exists():
        shutil.rmtree(start)
    if not net_files:
        raise UserError("give at least one network to adapt with --net (a checkpoint from 'oovpipe train')")
    try:
        nets = [read_net(p, obj, start) for p in net_files]
    except BaseException:
        shutil.rmtree(start, ignore_errors=True)
        raise
    if start.exists():
        _replace_dir(start, out / "start")
        nets = [replace(n, onnx=out / "start" / n.onnx.name) if n.onnx.parent == start else n for n in nets]
    rows, ref = [], str(object_ref)
    for r in range(1, cfg.rounds + 1):
        part = out / f".round{r}.part"
        try:
            row, nets, ref = _round(r, rec, source, ref, nets, part, out / f"round{r}", cfg, progress)
        except BaseException:
            shutil.rmtree(part, ignore_errors=True)   # a stopped or failed round leaves no half-written files
            raise
        rows.append(row)
        echo(_row_line(row))
        report = {"recording": str(rec), "object": str(object_ref), "frames": _span(cfg.frames),
                  "labels": str(cfg.labels), "val": str(cfg.val), "config": _config(cfg), "rounds": rows}
        write_json(out / "report.json", report)
        if "val" not in row:
            echo(f"round {r}: no frame of {row['checked']} accepted and no --labels; nothing to train on, stopping")
            break
    return rows


def _round(r: int, rec: Path, source: dict, ref: str, nets: list[Net], part: Path, final: Path, cfg: AdaptConfig,
           progress) -> tuple[dict, list[Net], str]:
    """One round, written into ``part`` and renamed to ``final``: its row, the networks and the
    object the next round tracks with."""
    if part.exists():
        shutil.rmtree(part)
    part.mkdir()
    obj = load_object(ref)
    checker = track_and_check(rec, obj, nets, cfg,
                              on_frame=(lambda i: progress(f"round {r}: track", i + 1, max(cfg.frames) + 1))
                              if progress else None)
    checks = checker.checks
    (part / "check.json").write_text(json.dumps([c.as_dict() for c in checks], indent=1))
    filled = None
    if cfg.bake:
        header = (f"# baked by `oovpipe adapt` round {r}: the faces the look lacked, from {len(checker.accepted)} "
                  f"accepted frames of {rec.name}\n")
        filled = fill_unseen(obj, source, checker.accepted, part / "object", cfg.texture_size, header=header)
        cv2.imwrite(str(part / "look-before.png"), cv2.cvtColor(filled.atlas_before, cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(part / "look-after.png"), cv2.cvtColor(filled.atlas_after, cv2.COLOR_RGB2BGR))
    n_pseudo = write_pseudo_labels(checker.accepted, obj, part / "pseudo.json")
    sources = ([cfg.labels] if cfg.labels else []) + ([part / "pseudo.json"] if n_pseudo else [])
    row = {"round": r, "checked": len(checks), "accepted": n_pseudo,
           "accepted_share": round(n_pseudo / len(checks), 3) if checks else 0.0,
           "rejected": _reasons(checks),
           "faces_filled": list(filled.faces) if filled else [],
           "faces_lacking": {i: round(v, 3) for i, v in zip(filled.lacking, filled.seen)} if filled else {}}
    if not sources:
        (part / "round.json").write_text(json.dumps(row, indent=1))
        _replace_dir(part, final)
        return row, nets, ref
    merge_coco(sources, part / "train.json")
    train_ref = str(part / "object" / f"{obj.name}.toml") if filled and filled.toml else ref
    new_nets, figures = [], {}
    for net in nets:
        name = f"{obj.name}_{net.arch}_s{net.s:g}"

        def show(row_, name=name):
            if progress:
                progress(f"round {r}: train {name}", row_["step"], cfg.steps)
        new, val = fine_tune(net, train_ref, part / "train.json", cfg.val, cfg.steps, cfg.lr, cfg.threads,
                             part / f"{name}.pt", show)
        new_nets.append(new)
        figures[name] = val
    row["val"] = figures
    (part / "round.json").write_text(json.dumps(row, indent=1))
    _replace_dir(part, final)
    nets = [replace(n, path=final / n.path.name, onnx=final / n.onnx.name) for n in new_nets]
    if filled and filled.toml:
        ref = str(final / "object" / f"{obj.name}.toml")
    return row, nets, ref


def _reasons(checks: list[FrameCheck]) -> dict:
    out: dict[str, int] = {}
    for c in checks:
        if not c.accepted:
            key = c.why.split(" ", 1)[1] if c.why[0].isdigit() else c.why if c.why == "no pose" else c.why.split(" ")[0]
            out[key] = out.get(key, 0) + 1
    return out


def _span(frames: frozenset[int]) -> str:
    s = sorted(frames)
    return f"{s[0]}-{s[-1]}" if s == list(range(s[0], s[-1] + 1)) else ",".join(map(str, s))


def _config(cfg: AdaptConfig) -> dict:
    d = asdict(cfg)
    d["frames"] = _span(cfg.frames)
    return {k: (str(v) if isinstance(v, Path) else v) for k, v in d.items()}


def _row_line(row: dict) -> str:
    val = "; ".join(f"{k}: " + ", ".join(f"{m} {v:.3f}" for m, v in fig.items() if "pck" in m)
                    for k, fig in row.get("val", {}).items())
    return (f"round {row['round']}: accepted {row['accepted']} of {row['checked']} frames "
            f"({100 * row['accepted_share']:.0f}%), faces filled {row['faces_filled'] or 'none'}"
            + (f"; validation {val}" if val else ""))
