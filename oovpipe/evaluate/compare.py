"""``oovpipe compare``: the paper's pose-recovery experiment as two loops (glue-factory style):
poses per model are computed once and cached, then metrics come from the cache into a table,
``results.json`` and ``plot.png``."""

from __future__ import annotations

import json
import re
import time
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path

import cv2
import numpy as np

from oovpipe.evaluate.bins import PAPER
from oovpipe.evaluate.heatmap_accuracy import run_network
from oovpipe.evaluate.views import ViewSet, make_photo_views, make_test_views, save_npz
from oovpipe.geometry import TRACKED_ROT_DEG, TRACKED_TRANS_PCT, Camera, Pose, apply_affine, in_image, invert_affine, pose_error, project
from oovpipe.heatmaps.base import Heatmaps
from oovpipe.heatmaps.switching import single
from oovpipe.models import oracle_name, search_path
from oovpipe.nn.provenance import steps_label
from oovpipe.objects import ObjectModel, load_object
from oovpipe.pose.edges import edge_polish, mesh_edges
from oovpipe.pose.optimiser import refine
from oovpipe.pose.picture import picture_polish
from oovpipe.pose.pnp import pose_from_heatmaps
from oovpipe.pose.solvers import is_planar, other_tilts, solve_pnp
from oovpipe.pose.target import corner_polish
from oovpipe.synth.views import FULL_HFOV, gaussian_heatmaps

FAIL_ROT_DEG = 30.0


@dataclass(frozen=True)
class CompareConfig:
    models: tuple[str, ...]
    object: str = "chair"
    views: int = 2500
    seed: int = 0
    tracker: str = "optimise"
    out: Path = Path("runs/compare")
    references: bool = True
    threads: int = 2
    model_dirs: tuple[Path, ...] = ()   # --models: searched before OOVPIPE_MODELS and the shipped models
    extra: dict = field(default_factory=dict)
    photos: Path | None = None       # labelled real photos (a target's folder or a COCO JSON) instead of renders
    calib: Path | None = None        # their camera's calibration
    polish: bool = False             # also each model polished in the view (``polish_name``: corners or edges)
    frames: tuple[int, ...] | None = None   # with a recording as ``photos``: only these frames (None: each with a pose)
    closer: str | None = None        # also each model after a closer look by this in-view model (``pose/closer.py``)
    workers: int | None = None       # the views sharded over this many local processes (None: this one)
    turns: int = 1                   # each model's maps averaged over this many quarter turns of a view


def prior_pose(obj: ObjectModel) -> Pose:
    """The mean viewpoint of the object's viewing envelope, at the mean distance of the views."""
    r = obj.diameter / 2 / np.tan(np.radians(FULL_HFOV) / 2) * 1.175
    el = np.radians(np.mean(obj.view_elevation_deg))
    az = -np.pi / 2 + np.radians(np.mean(obj.view_azimuth_deg))
    eye = obj.centre + r * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return Pose.look_at(eye, obj.centre)


def _solve(heat: Heatmaps, camera: Camera, obj: ObjectModel, stage: str, image: np.ndarray | None = None) -> tuple[Pose | None, bool]:
    """Pose for one view; returns (pose, used_prior). Initial pose: PnP from peaks, else the prior.
    For an object with a symmetry the view's ``image`` (a crop by ``heat.A``) tells the pose from its
    twin. The stages and their configs come from the registry, as ``track`` builds them."""
    from oovpipe.pose.registry import make_stage, stage_config
    from oovpipe.pose.symmetry import resolve_twin, symmetrized

    heat = symmetrized(heat, obj)
    init, _ = pose_from_heatmaps(heat, camera, obj, stage_config("pnp", {}))
    used_prior = init is None
    if stage == "pnp":
        return (resolve_twin(image, camera, obj, init, heat.A) if image is not None else init), used_prior
    start = init if init is not None else prior_pose(obj)
    if stage == "optimise":
        cfg = stage_config("optimise", {})
        pose = refine(heat, camera, obj, start, cfg)[0]
        if is_planar(obj.keypoints):   # a plane's other tilt projects nearly alike: keep the one the maps hold better
            pose = max([pose] + [refine(heat, camera, obj, p, cfg)[0] for p in other_tilts(camera, obj, pose)],
                       key=lambda p: heat.score_at(camera, p, obj.keypoints))
        return (resolve_twin(image, camera, obj, pose, heat.A) if image is not None else pose), used_prior
    from oovpipe.frame import Frame

    pf = make_stage("particle", particles=500, init_trans=0.05, init_rot_deg=8.0)
    pf.reset(camera, obj, start)
    frame = Frame(0, 0, np.zeros((1, 1, 3), np.uint8), camera)
    est = None
    for _ in range(15):  # a static "sequence": the filter settles on the single view
        est = pf(frame, heat)
    return (resolve_twin(image, camera, obj, est.pose, heat.A) if image is not None else est.pose), used_prior


def is_reference(name: str) -> bool:
    return name in ("epnp-gt", CLASSIC) or name.startswith("oracle_s")


CLASSIC = "findchessboard-pnp"


def _classic(tv: ViewSet, obj: ObjectModel, N: int) -> dict:
    """What a user would try first on a chessboard: cv2.findChessboardCorners + cornerSubPix on the
    view's field of view at the camera's own resolution (from the photo where there is one, else
    the N x N view), IPPE on the corners mapped back; it needs the whole pattern in view."""
    from oovpipe.geometry import invert_affine
    from oovpipe.labels import chessboard_pose

    V = len(tv.images)
    R, t, ok = np.zeros((V, 3, 3)), np.zeros((V, 3)), np.zeros(V, bool)
    t0 = time.perf_counter()
    for i in range(V):
        img, A = view_pixels(tv, i, N)
        gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
        Ainv = invert_affine(A)
        found = chessboard_pose(gray, obj, tv.K, lambda p, Ainv=Ainv: apply_affine(Ainv, p))
        if found is not None:
            R[i], t[i], ok[i] = found[0].R, found[0].t, True
    return {"R": R, "t": t, "ok": ok, "prior": np.zeros(V, bool), "ms_net": 0.0,
            "ms_stage": 1000 * (time.perf_counter() - t0) / V}


def view_pixels(tv: ViewSet, i: int, N: int) -> tuple[np.ndarray, np.ndarray]:
    """The pixels of view i at the camera's own resolution (from its photo where there is one, else
    the N x N view itself) and their affine from the full camera: (image, A)."""
    from oovpipe.pose.target import native_view

    if tv.photos is None:
        return tv.images[i], tv.A[i]
    return native_view(tv.photos[tv.source[i]], tv.A[i], N)


def photo_views(cfg: CompareConfig, obj: ObjectModel, N: int, progress=None) -> tuple[ViewSet, str]:
    """Views cut from labelled photos (cached by the photos' names, sizes and times): the view set
    and its cache file's name. ``cfg.photos``: a folder of a self-labelling target's photos, a COCO
    JSON, or an MCAP recording whose frames carry poses (each frame with a pose a photo; its own
    calibration unless ``cfg.calib``)."""
    import hashlib

    from oovpipe.errors import UserError
    from oovpipe.io.calibration import load_calibration
    from oovpipe.io.capture import image_files
    from oovpipe.io.photos import recording_photos
    from oovpipe.labels import load_photos

    src = Path(cfg.photos)
    recording = src.suffix.lower() == ".mcap"
    if cfg.calib is None and not recording:
        raise UserError("--photos needs --calib CAL.yaml, the calibration of the camera that took them")
    camera = load_calibration(cfg.calib) if cfg.calib is not None else None
    files = [src] if src.suffix.lower() == ".json" or recording else image_files(src)
    h = hashlib.sha1(Path(cfg.calib).read_bytes() if cfg.calib is not None else b"")
    for f in files:
        st = f.stat()
        h.update(f"{f.name}-{st.st_size}-{int(st.st_mtime)}".encode())
    if cfg.frames is not None:
        h.update(repr(sorted(cfg.frames)).encode())
    vpath = cfg.out / f"views-photos-{obj.name}-{cfg.views}-{cfg.seed}-N{N}-{h.hexdigest()[:8]}.npz"
    if vpath.exists():
        return ViewSet.load(vpath), vpath.name
    if recording:
        photos, camera = recording_photos(src, obj, cfg.frames, camera=camera)
    else:
        photos = load_photos(src, camera, obj)
    tv = make_photo_views(photos, camera, obj, cfg.views, N, cfg.seed, progress)
    tv.save(vpath)
    return tv, vpath.name


def _pixels_and_camera(tv: ViewSet, i: int, N: int, cam: Camera, obj: ObjectModel, pose: Pose):
    img, A = view_pixels(tv, i, N)
    return img, cam, obj, pose, A


def _poses_for(name: str, maps_fn, tv: ViewSet, obj: ObjectModel, s: float, N: int, stage: str,
               progress=None) -> dict:
    cam = tv.camera
    V = len(tv.images)
    R, t, ok, prior = np.zeros((V, 3, 3)), np.zeros((V, 3)), np.zeros(V, bool), np.zeros(V, bool)
    t_net = t_stage = 0.0
    B = 32
    for i0 in range(0, V, B):
        a = time.perf_counter()
        maps = maps_fn(i0, min(i0 + B, V))
        b = time.perf_counter()
        for j, m in enumerate(maps):
            i = i0 + j
            pose, prior[i] = _solve(Heatmaps(m, s, N, tv.A[i]), cam, obj, stage, tv.images[i])
            if pose is not None:
                R[i], t[i], ok[i] = pose.R, pose.t, True
        t_net += b - a
        t_stage += time.perf_counter() - b
        if progress:
            progress(name, min(i0 + B, V))
    return {"R": R, "t": t, "ok": ok, "prior": prior, "ms_net": 1000 * t_net / V, "ms_stage": 1000 * t_stage / V}


def _view_in_camera(tv: ViewSet, i: int, N: int) -> tuple[np.ndarray, np.ndarray]:
    """View i's pixels in its full camera's frame (its photo where there is one, else the view
    warped back) and the mask of what the view shows."""
    cam, back = tv.camera, invert_affine(tv.A[i])
    image = tv.photos[tv.source[i]] if tv.photos is not None else cv2.warpAffine(tv.images[i], back, (cam.width, cam.height))
    mask = cv2.warpAffine(np.full((N, N), 255, np.uint8), back, (cam.width, cam.height), flags=cv2.INTER_NEAREST)
    return image, mask


def polish_name(obj: ObjectModel) -> str | None:
    """The suffix of a model's polished row in ``compare --polish``: a target's corners, an object's
    edges ([tracking] edges) and pictures ([tracking] pictures), or None where it has none of them."""
    if obj.target_corners is not None:
        return "+corners"
    return "".join(s for s, on in (("+edges", obj.edges), ("+pictures", obj.pictures)) if on) or None


def _each_pose(plain: dict, tv: ViewSet, step) -> dict:
    """A row made from another's poses (``plain``): each view's pose that it has through
    ``step(i, pose) -> pose``; the network and the stage ran once for both rows, whose times this
    row reports with the step's added."""
    R, t = plain["R"].copy(), plain["t"].copy()
    t0 = time.perf_counter()
    for i in np.flatnonzero(plain["ok"]):
        pose = step(i, Pose(R[i], t[i]))
        R[i], t[i] = pose.R, pose.t
    ms = 1000 * (time.perf_counter() - t0) / len(tv.images)
    return {"R": R, "t": t, "ok": plain["ok"].copy(), "prior": plain["prior"].copy(), "ms_net": plain["ms_net"],
            "ms_stage": plain["ms_stage"] + ms}


def _polished(plain: dict, tv: ViewSet, obj: ObjectModel, N: int) -> dict:
    """A model's poses (``plain``, its row without the polish) each polished in its view by the
    object's own polish (``polish_name``): a target's corners (``pose.target``), or the image's
    edges along the mesh (``pose.edges``) and then the mesh's pictures (``pose.picture``)."""
    edges = mesh_edges(obj.mesh) if obj.target_corners is None and obj.edges else None

    def polish(i: int, pose: Pose) -> Pose:
        if obj.target_corners is not None:
            return corner_polish(*_pixels_and_camera(tv, i, N, tv.camera, obj, pose))[0]
        image, mask = _view_in_camera(tv, i, N)
        if edges is not None:
            pose = edge_polish(image, tv.camera, obj, pose, edges=edges, mask=mask).pose
        if obj.pictures:
            pose = picture_polish(image, tv.camera, obj, pose, mask=mask).pose
        return pose

    return _each_pose(plain, tv, polish)


def _closer(plain: dict, tv: ViewSet, obj: ObjectModel, N: int, net) -> dict:
    """A model's poses (``plain``) each solved again on the in-view network ``net``'s close-ups of
    the keypoints it puts in the view (``pose.closer``), the twin then told by the view's pixels."""
    from oovpipe.pose.closer import look_closer
    from oovpipe.pose.symmetry import resolve_twin

    def look(i: int, pose: Pose) -> Pose:
        image, mask = _view_in_camera(tv, i, N)
        found = look_closer(net, image, tv.camera, obj, pose, tv.A[i], mask=mask, view_N=N)
        return resolve_twin(tv.images[i], tv.camera, obj, found.pose, tv.A[i]) if found.took else pose

    return _each_pose(plain, tv, look)


CLOSER = "+closer"


def _base(name: str) -> str:
    """A row's model: its name without a polish's or a closer look's suffix."""
    return name.removesuffix(CLOSER).removesuffix("+corners").removesuffix("+pictures").removesuffix("+edges")


def _epnp_gt(tv: ViewSet, obj: ObjectModel, N: int) -> dict:
    """EPnP on the true 2D points inside the crop: the best an in-view-only pipeline could do
    (IPPE where those points are coplanar: EPnP is degenerate on a plane, ``solve_pnp``)."""
    cam = tv.camera
    V = len(tv.images)
    R, t, ok = np.zeros((V, 3, 3)), np.zeros((V, 3)), np.zeros(V, bool)
    t0 = time.perf_counter()
    for i in range(V):
        p = project(cam, tv.pose(i), obj.keypoints)
        inside = in_image(apply_affine(tv.A[i], p), N, N)
        if inside.sum() < 4:
            continue
        pose = solve_pnp(obj.keypoints[inside], p[inside], cam.K, flags=cv2.SOLVEPNP_EPNP)
        if pose is not None:
            R[i], t[i], ok[i] = pose.R, pose.t, True
    return {"R": R, "t": t, "ok": ok, "prior": np.zeros(V, bool), "ms_net": 0.0,
            "ms_stage": 1000 * (time.perf_counter() - t0) / V}


def metrics(poses: dict, tv: ViewSet, obj: ObjectModel) -> list[dict]:
    """Per visibility bin: median reprojection (px, original image), translation (% of distance),
    rotation (deg); ADD accuracy at 10% of the diameter; 2D-projection accuracy at 5 px; failures."""
    cam = tv.camera
    V = len(tv.images)
    rot, tr, tr_m, rp, add, proj5 = (np.full(V, np.nan) for _ in range(6))
    verts = obj.mesh.vertices
    for i in range(V):
        if not poses["ok"][i]:
            continue
        est, gt = Pose(poses["R"][i], poses["t"][i]), tv.pose(i)
        e = pose_error(est, gt, cam, obj.keypoints)
        rot[i], tr[i], tr_m[i], rp[i] = e.rot_deg, e.trans_pct, e.trans_m, e.reproj_px
        add[i] = np.linalg.norm(est.apply(verts) - gt.apply(verts), axis=1).mean()
        proj5[i] = np.linalg.norm(project(cam, est, verts) - project(cam, gt, verts), axis=1).mean()
    fail = ~poses["ok"] | (rot > FAIL_ROT_DEG)
    success = poses["ok"] & (np.nan_to_num(rot, nan=np.inf) < TRACKED_ROT_DEG) & (np.nan_to_num(tr, nan=np.inf) < TRACKED_TRANS_PCT)
    bins = PAPER.of(tv.visible)
    rows = []
    for b, label in enumerate(PAPER.labels):
        sel = bins == b
        okb = sel & poses["ok"]

        def med(x, okb=okb):
            return float(np.nanmedian(x[okb])) if okb.any() else float("nan")

        rows.append({"visible": label, "views": int(sel.sum()),
                     "reproj_px": med(rp), "trans_pct": med(tr), "trans_m": med(tr_m), "rot_deg": med(rot),
                     "add10": float(np.mean(np.nan_to_num(add[sel], nan=np.inf) < 0.1 * obj.diameter)) if sel.any() else float("nan"),
                     "proj5": float(np.mean(np.nan_to_num(proj5[sel], nan=np.inf) < 5.0)) if sel.any() else float("nan"),
                     "fail": float(fail[sel].mean()) if sel.any() else float("nan"),
                     "success": float(success[sel].mean()) if sel.any() else float("nan"),
                     "prior_init": float(poses["prior"][sel].mean()) if sel.any() else float("nan")})
    return rows


def compare(cfg: CompareConfig, progress=None) -> dict:
    obj = load_object(cfg.object)
    models = {}
    dirs = search_path(cfg.model_dirs)
    for name in cfg.models:
        models[name] = single(name, obj, cfg.threads, f"--object {obj.name}", dirs, turns=cfg.turns)
    Ns = {m.N for m in models.values()} or {128}
    if len(Ns) > 1:
        from oovpipe.errors import UserError

        raise UserError(f"models have different input sizes {sorted(Ns)}; compare models of one config at a time")
    N = Ns.pop()
    cfg.out.mkdir(parents=True, exist_ok=True)
    if cfg.photos is not None:
        tv, vname = photo_views(cfg, obj, N)
        vpath = cfg.out / vname
    else:
        vpath = cfg.out / f"views-{obj.name}-{cfg.views}-{cfg.seed}-N{N}.npz"
        if vpath.exists():
            tv = ViewSet.load(vpath)
        else:
            tv = make_test_views(obj, cfg.views, N, cfg.seed)
            tv.save(vpath)
    results = {}
    # loop 1: poses per model, cached (keyed by model file, its size and time, and the stage)
    entries = [(name, m, m.s, False) for name, m in models.items()]
    suffix = polish_name(obj) if cfg.polish else None
    if suffix:   # each model again, polished in the view on the target's corners or the object's edges
        entries += [(f"{name}{suffix}", m, m.s, True) for name, m in models.items()]
    closer = single(cfg.closer, obj, cfg.threads, f"--object {obj.name}", dirs) if cfg.closer else None
    if closer is not None:   # each model again, after a closer look at each keypoint by the in-view model
        entries += [(f"{name}{CLOSER}", m, m.s, False) for name, m in models.items()]
    if cfg.references:
        # perfect heatmaps at every label scale among the models (0.5 without models): at s = 1 even
        # they lose the points that leave the image, which is the paper's argument for s < 1
        scales = sorted({m.s for m in models.values()} or {0.5}, reverse=True)
        entries += [(oracle_name(s), None, s, False) for s in scales] + [("epnp-gt", None, None, False)]
        if obj.target_corners is not None:
            entries.append((CLASSIC, None, None, False))
    caches, todo = {}, []
    for name, m, s, polish in entries:
        turned = f"-turns{cfg.turns}" if m is not None and cfg.turns > 1 else ""
        key = re.sub(r"[^\w.+-]", "_", f"{name}-{cfg.tracker}{turned}")   # a model path names a file too
        cache = cfg.out / f"poses-{key}.npz"
        # what the cached poses depend on: the model file, or for the references their s
        stamp = f"s{s}" if m is None else (
            f"{m.path.stat().st_size}-{int(m.path.stat().st_mtime)}{turned}")
        if name.endswith(CLOSER):   # the in-view model's file too
            stamp += f"-{closer.path.stat().st_size}-{int(closer.path.stat().st_mtime)}"
        caches[name] = (cache, f"{stamp}-{vpath.name}")
        if cache.exists() and str(np.load(cache)["stamp"]) == caches[name][1]:
            z = np.load(cache)
            results[name] = {k: z[k] for k in ("R", "t", "ok", "prior")} | {"ms_net": float(z["ms_net"]),
                                                                          "ms_stage": float(z["ms_stage"])}
        else:
            todo.append((name, m, s, polish))
    if todo and cfg.workers and cfg.workers > 1 and len(tv.images) > 1:
        specs = [(name, _base(name) if m is not None else None, s, polish) for name, m, s, polish in todo]
        computed = _sharded(cfg, specs, results, vpath, len(tv.images), progress)
    else:
        computed = {}
        for name, m, s, polish in todo:
            computed[name] = results[name] = _row(name, m, s, polish, tv, obj, N, cfg.tracker, results, suffix, closer,
                                                  progress)
    for name, poses in computed.items():   # each row's cache whole, in the order the rows were listed
        save_npz(caches[name][0], stamp=caches[name][1], **{k: v for k, v in poses.items()})
    results.update(computed)
    results = {name: results[name] for name, *_ in entries}
    # loop 2: metrics from the cache
    table = {name: metrics(p, tv, obj) for name, p in results.items()}
    scale_of = {name: s for name, _, s, _ in entries}
    conf = asdict(cfg) | {"model_dirs": [str(d.path) for d in dirs]}   # the whole search path the names resolved in
    out = {"config": {k: (str(v) if isinstance(v, Path) else v) for k, v in conf.items()},
           "views": len(tv.images), "N": N, "bins": [r["visible"] for r in next(iter(table.values()))],
           "models": {name: {"s": scale_of[name],
                             "arch": models[_base(name)].arch if _base(name) in models else name,
                             "steps": steps_label(models[_base(name)].metadata) if _base(name) in models else "-",
                             "turns": cfg.turns if _base(name) in models else 1,
                             "ms_per_view_network": results[name]["ms_net"],
                             "ms_per_view_stage": results[name]["ms_stage"], "rows": table[name]}
                      for name in results}}
    (cfg.out / "results.json").write_text(json.dumps(out, indent=1))
    plot(out, cfg.out / "plot.png", obj.name)
    return out


def _row(name: str, m, s: float | None, polish: bool, tv: ViewSet, obj: ObjectModel, N: int, tracker: str,
         results: dict, suffix: str | None, closer, progress=None) -> dict:
    """One row's poses of every view of ``tv``: a reference, a model's own, or (after the model's
    own row in ``results``) its polished or closer-look row."""
    if name == "epnp-gt":
        return _epnp_gt(tv, obj, N)
    if name == CLASSIC:
        return _classic(tv, obj, N)
    if name.endswith(CLOSER):
        return _closer(results[name.removesuffix(CLOSER)], tv, obj, N, closer)
    if polish:
        return _polished(results[name.removesuffix(suffix)], tv, obj, N)
    if m is None:
        sigma = 4.0 * N / 128

        def oracle_maps(a, b):
            out = []
            for i in range(a, b):
                h = Heatmaps(np.zeros((len(obj.keypoints), N, N), np.float32), s, N, tv.A[i])
                out.append(gaussian_heatmaps(h.to_heatmap(project(tv.camera, tv.pose(i), obj.keypoints)), N, sigma))
            return np.stack(out)

        return _poses_for(name, oracle_maps, tv, obj, s, N, tracker, progress)
    return _poses_for(name, lambda a, b: run_network(m, tv.images[a:b]), tv, obj, m.s, N, tracker, progress)


def _sharded(cfg: CompareConfig, specs: list[tuple], results: dict, vpath: Path, V: int, progress=None) -> dict:
    """The rows ``specs`` (name, model name or None, s, polish: ``compare``'s entries, by model
    name) computed on ``cfg.workers`` shards of the views, each in a local process with its own
    networks (``CompareShard``), then joined in view order: the same poses as one process
    computes. ``results``: rows already at hand (a cached model row under a polished one)."""
    from oovpipe.errors import UserError
    from oovpipe.workers import Failed, Stopped, run_local, threads_per_worker

    bounds = np.linspace(0, V, min(cfg.workers, V) + 1).round().astype(int)
    shards = list(zip(bounds[:-1], bounds[1:]))
    jobs = [(a, b, {k: _slice(p, a, b) for k, p in results.items()}) for a, b in shards]
    parts: list[dict | None] = [None] * len(jobs)
    done: dict[tuple[int, str], int] = {}

    def on_result(i, out):
        parts[i] = out

    def on_report(i, msg):
        name, count = msg
        done[(i, name)] = count
        if progress:
            progress(name, sum(c for (_, n), c in done.items() if n == name))

    shard = partial(CompareShard, cfg, tuple(specs), vpath, threads_per_worker(len(jobs)))
    stopped = run_local(shard, jobs, len(jobs), on_result, on_report)
    if stopped is not None:
        raise KeyboardInterrupt
    for p in parts:
        if isinstance(p, (Failed, Stopped)) or p is None:
            raise UserError(f"compare --workers: a shard of the views failed ({getattr(p, 'message', 'stopped')}); "
                            "run it again without --workers to see why")
    sizes = np.array([b - a for a, b in shards], float)
    out = {}
    for name, *_ in specs:
        rows = [p[name] for p in parts]
        out[name] = {k: np.concatenate([r[k] for r in rows]) for k in ("R", "t", "ok", "prior")} | {
            k: float(np.average([r[k] for r in rows], weights=sizes)) for k in ("ms_net", "ms_stage")}
    return out


def _slice(poses: dict, a: int, b: int) -> dict:
    return {k: (v[a:b] if isinstance(v, np.ndarray) else v) for k, v in poses.items()}


@dataclass(frozen=True)
class CompareShard:
    """A worker of ``compare --workers``: it loads the run's networks and computes the rows
    ``specs`` (``_sharded``) on the views ``a:b`` of the cached view set ``vpath``
    (``run((a, b, rows_at_hand))``)."""

    cfg: CompareConfig
    specs: tuple[tuple, ...]
    vpath: Path
    threads: int

    def run(self, job, report) -> dict:
        a, b, given = job
        cfg = self.cfg
        obj = load_object(cfg.object)
        dirs = search_path(cfg.model_dirs)
        models = {name: single(name, obj, self.threads, f"--object {obj.name}", dirs, turns=cfg.turns)
                  for name in cfg.models}
        closer = single(cfg.closer, obj, self.threads, f"--object {obj.name}", dirs) if cfg.closer else None
        tv = ViewSet.load(self.vpath).subset(np.arange(a, b))
        N = tv.images.shape[1]
        suffix = polish_name(obj) if cfg.polish else None
        results, out = dict(given), {}
        for name, model, s, polish in self.specs:
            m = models[model] if model is not None else None
            out[name] = results[name] = _row(name, m, s, polish, tv, obj, N, cfg.tracker, results, suffix, closer,
                                             lambda n, k: report((n, k)))
        return out


def plot(res: dict, path: Path, object_name: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    centres = [float(b.split("-")[0]) + 0.05 for b in res["bins"]]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    # floors keep near-exact references (epnp-gt on true points: ~1e-12) from squashing the models
    panels = (("reproj_px", "median reprojection error (px)", 0.1), ("trans_pct", "median translation error (% of distance)", 0.05),
              ("rot_deg", "median rotation error (deg)", 0.05))
    for ax, (key, title, floor) in zip(axes, panels, strict=True):
        for name, m in res["models"].items():
            style = "--" if is_reference(name) else "-"
            ax.plot(centres, [max(r[key], floor) for r in m["rows"]], style, marker="o", label=name)
        ax.set_yscale("log")
        ax.set_ylim(bottom=floor * 0.8)
        ax.set_xlabel("visible fraction")
        ax.set_title(title)
        ax.invert_xaxis()
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend()
    fig.suptitle(f"pose recovery, {object_name}: {res['views']} views, less visible to the right "
                 f"(values below the floor of a panel are drawn on it)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
