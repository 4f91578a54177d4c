"""Training: Adam with a one-cycle schedule, weighted MSE on sigmoid heatmaps, validation PCK,
checkpoints with resume; CPU or CUDA; the same code under ``torchrun`` (DDP, gloo on CPU)."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch import nn

from oovpipe.errors import UserError
from oovpipe.evaluate.pck import on_canvas, peak_errors
from oovpipe.nn.configs import ARCHS, CONFIGS
from oovpipe.nn.dataset import batch_picture, coco_full_views, make_batch, split, synth_full_views
from oovpipe.nn.from_onnx import checkpoint_like
from oovpipe.nn.hourglass import StackedHourglass
from oovpipe.nn.provenance import file_sha256, run_record, runs_of
from oovpipe.nn.renet import ReNetHeatmaps
from oovpipe.objects import ObjectModel, load_object
from oovpipe.pose.solvers import is_planar
from oovpipe.synth.camera_look import LookConfig
from oovpipe.synth.views import CLOSE_DISTANCE, TURN_DEG


@dataclass(frozen=True)
class TrainConfig:
    object: str = "chair"
    s: float = 0.5
    arch: str = "renet"
    config: str = "lite"
    data: str = "synth"              # "synth" or a COCO keypoints JSON path
    val_data: str | None = None      # a COCO keypoints JSON validated on instead of a split of ``data``
    mix_synth: float = 0.0           # with COCO ``data``: this share of each batch from synthetic renders
    steps: int = 3000
    batch: int = 16
    lr: float = 2e-3
    sigma: float = 4.0               # label Gaussian, heatmap px at the lite size (scaled with M)
    pos_weight: float = 20.0         # weighted MSE: weight 1 + pos_weight * target
    full_views: int = 2000
    val_views: int = 160
    val_every: int = 250
    seed: int = 0
    threads: int = 2
    device: str = "cpu"
    init_from: str | None = None     # a checkpoint whose weights start this run (shapes that fit)
    full_circle: bool = False        # views from all azimuths, not only the object's envelope
    close_fraction: float = 0.0      # share of full views rendered from close range
    close_distance: tuple[float, float] = CLOSE_DISTANCE   # their camera distance, object diameters
    precision: str = "auto"          # "fp32", "bf16" (autocast; weights stay fp32) or "auto"
    camera_look: bool = False        # a real camera's look on every sample (synth.camera_look)
    visible: tuple[float, float] = (0.25, 1.0)   # training crops' share of keypoints in view, drawn evenly
    perspective: float = 0.0         # planar objects: random perspective warps of each sample (synth.views)
    rotate: float = 0.0              # the camera turned about its centre by up to this (deg) per sample
    calib: str | None = None         # the photos' calibration: undistorts them, and K for ``rotate``
    turn: float = TURN_DEG           # each sample turned in the image by up to this (deg)
    maps: int = 1                    # heatmaps of (maps * N) px a side: 1 (the paper) or 2 (effnet-lite0)
    decoder: str = "unet"            # effnet-lite0's decoder: "unet", or "canvas" (s = 0.5: on eq. 2's canvas)


def planar_object(obj: ObjectModel) -> bool:
    """Keypoints on one plane and the mesh within 2% of it (a board's thickness): a perspective warp
    of its views keeps the labels exact."""
    return is_planar(obj.keypoints) and is_planar(obj.mesh.vertices, 0.02)


PRECISIONS = ("auto", "fp32", "bf16")


def resolve_precision(precision: str, device: torch.device) -> str:
    """``auto``: bf16 where the hardware computes it natively (CPUs with AVX512-BF16 / AMX, CUDA
    cards with bf16), where it is 2-3x faster than fp32 (lite ReNet on this project's 2-core Xeon,
    2 threads: 0.20 vs 0.44 s per step of 16, benchmarks/train_step.py); fp32 elsewhere, where
    emulated bf16 would be slower."""
    if precision not in PRECISIONS:
        raise UserError(f"unknown precision {precision!r}; choose one of {', '.join(PRECISIONS)}")
    if precision != "auto":
        return precision
    if device.type == "cuda":
        return "bf16" if torch.cuda.is_bf16_supported() else "fp32"
    return "bf16" if torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported() else "fp32"


def build_model(arch: str, config: str, num_points: int, pretrained: bool = False, maps: int = 1,
                decoder: str = "unet") -> nn.Module:
    """The empty network of ``arch`` at ``config``'s size, its heatmaps ``maps`` times its input's
    side, with ``decoder`` (effnet-lite0's); ``pretrained``: an encoder that has ImageNet weights (effnet-lite0) starts from them (a
    new run), else from random weights."""
    if arch not in ARCHS:
        raise UserError(f"unknown architecture {arch!r}; choose one of {', '.join(ARCHS)}")
    if config not in CONFIGS:
        raise UserError(f"unknown network config {config!r}; choose one of {', '.join(CONFIGS)}")
    if arch.startswith("effnet"):
        from oovpipe.nn.effnet import EffNetHeatmaps
        return EffNetHeatmaps(num_points, CONFIGS[config], arch, pretrained=pretrained, maps=maps, decoder=decoder)
    if maps != 1:
        raise UserError(f"--maps {maps}: a {arch} gives heatmaps of its input's size; finer maps need --arch effnet-lite0")
    if decoder != "unet":
        raise UserError(f"--decoder {decoder}: a {arch} has its own decoder; the canvas decoder needs --arch effnet-lite0")
    cls = ReNetHeatmaps if arch == "renet" else StackedHourglass
    return cls(num_points, CONFIGS[config])


def weighted_mse(pred: torch.Tensor, target: torch.Tensor, pos_weight: float) -> torch.Tensor:
    pred = pred.float()  # the loss in fp32 also when the network ran in bf16
    return ((pred - target) ** 2 * (1 + pos_weight * target)).mean()


def train_step(net: nn.Module, opt: torch.optim.Optimizer, x: torch.Tensor, y: torch.Tensor, bf16: bool,
               pos_weight: float) -> torch.Tensor:
    """One optimiser step: forward (in bf16 autocast if ``bf16``), the loss summed over the
    hourglass's intermediate outputs, backward, Adam. Returns the loss."""
    with torch.autocast(x.device.type, dtype=torch.bfloat16, enabled=bf16):
        pred = net(x)
    preds = pred if isinstance(pred, list) else [pred]  # hourglass: intermediate supervision
    loss = sum(weighted_mse(p, y, pos_weight) for p in preds)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return loss


def _dist_info() -> tuple[int, int]:
    if "WORLD_SIZE" in os.environ and int(os.environ["WORLD_SIZE"]) > 1:
        if not dist.is_initialized():
            dist.init_process_group("nccl" if torch.cuda.is_available() and os.environ.get("OOVPIPE_NCCL") else "gloo")
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


CHECKPOINT_KEYS = ("model", "optimizer", "scheduler", "step", "history", "train_config")


def load_checkpoint(path: Path, need: tuple[str, ...] = CHECKPOINT_KEYS) -> dict:
    """A checkpoint written by ``train``, checked to hold ``need`` (default: what resume and export
    read; ``--init-from`` needs only the weights); anything else is a ``UserError`` naming ``path``."""
    what = "give a .pt from 'oovpipe train'"
    if not Path(path).is_file():
        raise UserError(f"{path}: no such checkpoint; {what}")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:
        raise UserError(f"{path}: not an oovpipe checkpoint ({type(e).__name__}); {what}") from None
    missing = [k for k in need if k not in ckpt] if isinstance(ckpt, dict) else list(need)
    if missing:
        raise UserError(f"{path}: not an oovpipe checkpoint (no {', '.join(missing)}); {what}")
    types = {"model": dict, "train_config": dict, "step": int}
    if any(not isinstance(ckpt[k], t) for k, t in types.items() if k in need):
        raise UserError(f"{path}: not an oovpipe checkpoint (its model, train_config or step is of another type); {what}")
    return ckpt


def model_from_checkpoint(ckpt: dict, path: Path | str = "checkpoint") -> tuple[nn.Module, TrainConfig, ObjectModel]:
    try:
        cfg = TrainConfig(**ckpt["train_config"])
    except TypeError as e:
        raise UserError(f"{path}: its train_config does not fit this oovpipe ({e}); retrain it") from None
    obj = load_object(cfg.object)
    model = build_model(cfg.arch, cfg.config, len(obj.keypoints), maps=cfg.maps, decoder=cfg.decoder)
    try:
        model.load_state_dict(ckpt["model"])
    except (RuntimeError, TypeError, AttributeError) as e:
        first = str(e).strip().splitlines()[:2]
        raise UserError(f"{path}: its weights do not fit a {cfg.config} {cfg.arch} of {obj.name} "
                        f"({' '.join(first)[:160]}); retrain it") from None
    return model.eval(), cfg, obj


class _StopRequest:
    """While the training loop runs (one process, the main thread), SIGINT and SIGTERM ask it to
    stop after the step under way: a signal in the middle of a step would leave the weights half
    updated, and the checkpoint saved on the way out would not resume the run it came from.
    ``signal``: the name of the one that came, or None."""

    def __init__(self, active: bool):
        self.active = active and threading.current_thread() is threading.main_thread()
        self.signal: str | None = None
        self._old: dict = {}

    def _ask(self, signum, frame) -> None:
        self.signal = signal.Signals(signum).name

    def __enter__(self) -> _StopRequest:
        if self.active:
            self._old = {s: signal.signal(s, self._ask) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._old.items():
            signal.signal(s, handler)


def validate(model: nn.Module, val_batch, cfg: TrainConfig, N: int, device) -> dict:
    model.eval()
    with torch.no_grad():
        maps = []
        for i in range(0, len(val_batch.images), 32):
            x = torch.from_numpy(val_batch.images[i:i + 32]).to(device, memory_format=torch.channels_last)
            maps.append(model(x).cpu().numpy())
    model.train()
    maps = np.concatenate(maps)
    err, _ = peak_errors(maps, val_batch.keypoints, cfg.s, N)
    inside = val_batch.in_image
    canvas = on_canvas(val_batch.keypoints, cfg.s, N, maps.shape[-1])
    hi = val_batch.visible_fraction >= 0.8
    lo = val_batch.visible_fraction < 0.5
    out = ~inside & canvas

    def pck(mask, frac):
        return float((err[mask] < frac * N).mean()) if mask.any() else float("nan")

    return {"in_pck05_vis>=0.8": pck(inside & hi[:, None], 0.05), "in_pck05": pck(inside, 0.05),
            "out_pck10_vis<0.5": pck(out & lo[:, None], 0.1)}


def train(cfg: TrainConfig, out: Path, resume: bool = True, progress=None, picture: Path | None = None,
          stop_at: int | None = None) -> dict:
    """Train and save ``out`` (a checkpoint, rewritten at every validation). Returns the history.
    ``stop_at``: end this run at that step (the schedule stays that of ``cfg.steps``; resume later)."""
    near, far = cfg.close_distance
    if not 0 < near <= far:
        raise UserError(f"--close-distance {near:g} {far:g}: give NEAR FAR with 0 < NEAR <= FAR (object diameters)")
    lo, hi = cfg.visible
    if not 0.1 <= lo <= hi <= 1.0:
        raise UserError(f"--visible {lo:g} {hi:g}: give LO <= HI, both shares of the keypoints in view in [0.1, 1]")
    rank, world = _dist_info()
    torch.manual_seed(cfg.seed + rank)
    torch.set_num_threads(cfg.threads)
    device = torch.device(cfg.device)
    obj = load_object(cfg.object)
    if not 0 <= cfg.perspective <= 0.6:
        raise UserError(f"--perspective {cfg.perspective:g}: give a share of the half side in [0, 0.6] (e.g. 0.3)")
    if cfg.perspective and not planar_object(obj):
        raise UserError(f"--perspective: {obj.name}'s keypoints and mesh are not on one plane, and a warp would "
                        "misplace its labels; leave --perspective out for it")
    if not 0 <= cfg.rotate <= 45:
        raise UserError(f"--rotate {cfg.rotate:g}: give the largest turn of the camera in degrees, in [0, 45] (e.g. 15)")
    if cfg.rotate and cfg.data != "synth" and not cfg.calib:
        raise UserError(f"--rotate: turning the camera of {cfg.data}'s photos needs their camera; give --calib FILE "
                        "(the calibration they were taken with)")
    if not 0 <= cfg.turn <= 180:
        raise UserError(f"--turn {cfg.turn:g}: give the largest turn in the image in degrees, in [0, 180] (e.g. 30)")
    if cfg.decoder == "canvas" and cfg.s != 0.5:
        raise UserError(f"--decoder canvas: its canvas is eq. 2's at s = 0.5 (twice the input's side); give --s 0.5, "
                        f"not {cfg.s:g}, or leave --decoder out")
    if cfg.full_circle:
        obj = replace(obj, view_azimuth_deg=(-180.0, 180.0))
    net = CONFIGS[cfg.config]
    N, M = net.N, net.N * cfg.maps
    sigma = cfg.sigma * M / 128
    full, train_pools, val_views = training_views(obj, cfg)
    look = LookConfig() if cfg.camera_look else None
    val_batch = make_batch(val_views, np.resize(np.arange(len(val_views)), cfg.val_views),
                           np.random.default_rng(cfg.seed + 1), cfg.s, N, M, sigma, pool="train", jitter=False,
                           symmetry=obj.symmetry)
    precision = resolve_precision(cfg.precision, device)
    # channels-last: faster convolutions on CPU (oneDNN, benchmarks/train_step.py); the state dict is the same
    pretrained = not cfg.init_from and not (resume and out.exists())
    model = build_model(cfg.arch, cfg.config, len(obj.keypoints), pretrained, cfg.maps, cfg.decoder)
    model = model.to(device, memory_format=torch.channels_last)
    before: list[dict] = []   # the runs that made the starting weights (provenance)
    init_sha = None
    if cfg.init_from:
        before = _init_weights(model, Path(cfg.init_from), obj.keypoint_names, val_batch.images[:64])
        init_sha = file_sha256(cfg.init_from)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=cfg.steps, pct_start=0.15)
    step, history, elapsed = 0, [], 0.0
    if resume and out.exists():
        ckpt = load_checkpoint(out)
        if {**asdict(TrainConfig()), **ckpt["train_config"]} != asdict(cfg):   # fields added since: defaults
            raise UserError(f"{out}: checkpoint was trained with another config; pass --out elsewhere or --no-resume")
        try:
            model.load_state_dict(ckpt["model"])
            opt.load_state_dict(ckpt["optimizer"])
            sched.load_state_dict(ckpt["scheduler"])
        except (RuntimeError, ValueError, KeyError, TypeError) as e:
            raise UserError(f"{out}: cannot resume from it ({type(e).__name__}); pass --out elsewhere or --no-resume") from None
        step, history, elapsed = ckpt["step"], ckpt["history"], ckpt.get("elapsed_s", 0.0)
    ddp = nn.parallel.DistributedDataParallel(model) if world > 1 else model
    rng = np.random.default_rng((cfg.seed, rank, step))
    model.train()
    t0 = time.time() - elapsed
    loss_avg = None
    saved = step
    # under torchrun a process that stopped alone would hang the others in their all-reduce: there
    # a signal ends the run as before, and the last validation's checkpoint is the one to resume
    with _StopRequest(world == 1) as stop:
        while step < min(cfg.steps, stop_at or cfg.steps) and stop.signal is None:
            batch = make_batch(full, draw(train_pools, cfg, rng), rng, cfg.s, N, M, sigma, look=look,
                               symmetry=obj.symmetry, visible=cfg.visible, perspective=cfg.perspective, rotate=cfg.rotate, turn=cfg.turn)
            if picture is not None and step == 0 and rank == 0:
                batch_picture(batch, cfg.s, picture)
            x = torch.from_numpy(batch.images).to(device, memory_format=torch.channels_last)
            y = torch.from_numpy(batch.heatmaps).to(device)
            loss = train_step(ddp, opt, x, y, precision == "bf16", cfg.pos_weight)
            sched.step()
            step += 1
            loss_avg = loss.item() if loss_avg is None else 0.98 * loss_avg + 0.02 * loss.item()
            row = {"step": step, "loss": loss_avg, "lr": sched.get_last_lr()[0]}
            if step % cfg.val_every == 0 or step == cfg.steps or step == stop_at:
                row.update({"val_" + k: v for k, v in validate(model, val_batch, cfg, N, device).items()})
                row["elapsed_s"] = time.time() - t0
                row["precision"] = precision
                history.append(row)
                if rank == 0:
                    _save(out, model, opt, sched, step, history, cfg, obj, time.time() - t0, before, init_sha, precision)
                    saved = step
            if progress and rank == 0:
                progress(row)
    if stop.signal is not None:
        if step != saved:
            _save(out, model, opt, sched, step, history, cfg, obj, time.time() - t0, before, init_sha, precision)
        return {"history": history, "elapsed_s": time.time() - t0, "step": step, "interrupted": stop.signal}
    if world > 1:
        dist.barrier()
    return {"history": history, "elapsed_s": time.time() - t0, "step": step}


def training_views(obj: ObjectModel, cfg: TrainConfig) -> tuple[list, list[np.ndarray], list]:
    """The full views a run draws from, the index pools its batches draw from (one, or the real
    frames' and the renders' with ``mix_synth``), and the full views it validates on."""
    def renders():
        return synth_full_views(obj, cfg.full_views, cfg.seed, close_fraction=cfg.close_fraction,
                                close_distance=cfg.close_distance)
    if cfg.data != "synth" and not 0 <= cfg.mix_synth < 1:
        raise UserError(f"--mix-synth {cfg.mix_synth:g}: give a share in [0, 1) of each batch from renders")
    if cfg.data == "synth" and cfg.mix_synth:
        raise UserError("--mix-synth mixes renders into labelled photos: give --data COCO.json with it")
    full = renders() if cfg.data == "synth" else coco_full_views(obj, Path(cfg.data), cfg.calib)
    train_idx, val_idx = split(len(full), cfg.seed)
    if cfg.val_data:   # validated on other frames: every labelled view of ``data`` trains
        train_idx, val_views = np.arange(len(full)), coco_full_views(obj, Path(cfg.val_data), cfg.calib)
    else:
        val_views = [full[i] for i in val_idx]
    pools = [train_idx]
    if cfg.mix_synth:
        synth = renders()
        pools.append(len(full) + split(len(synth), cfg.seed)[0])
        full = full + synth
    return full, pools, val_views


def draw(pools: list[np.ndarray], cfg: TrainConfig, rng: np.random.Generator) -> np.ndarray:
    """A batch's full-view indices: from one pool, or ``mix_synth`` of them from the renders' pool."""
    if len(pools) == 1:
        return rng.choice(pools[0], cfg.batch)
    k = int(rng.binomial(cfg.batch, cfg.mix_synth))
    return np.concatenate([rng.choice(pools[0], cfg.batch - k), rng.choice(pools[1], k)])


def _init_weights(model: nn.Module, ckpt_path: Path, names: tuple[str, ...] = (), images=None) -> list[dict]:
    """Start from another run's weights where the shapes fit: on a CPU budget this saves most of
    the training. A layer with one slice per keypoint (the output layers' rows, the hourglass's
    `merge_h` columns, which take the heatmaps back in) is copied slice by slice for the keypoints
    both objects name, so a point added to an object starts from random weights, the others from
    what they had learnt. A shipped ReNet .onnx serves too (``from_onnx``; ``images`` set its
    BatchNorm statistics). Returns the training runs behind that checkpoint (provenance)."""
    if ckpt_path.suffix == ".onnx" and ckpt_path.is_file():
        ckpt = checkpoint_like(ckpt_path, build_model, images)
    else:
        ckpt = load_checkpoint(ckpt_path, need=("model",))
    src = {k: v for k, v in ckpt["model"].items() if isinstance(v, torch.Tensor)}
    own = model.state_dict()
    fit = {k: v for k, v in src.items() if k in own and own[k].shape == v.shape}
    old_names = list(ckpt.get("keypoint_names") or [])
    shared = [n for n in names if n in old_names]
    new_idx = torch.tensor([names.index(n) for n in shared], dtype=torch.long)
    old_idx = torch.tensor([old_names.index(n) for n in shared], dtype=torch.long)
    for k, v in src.items():
        w = own.get(k)
        if not shared or k in fit or w is None or w.dim() != v.dim():
            continue
        for axis in range(min(w.dim(), 2)):         # 0: a keypoint per output row, 1: per input column
            others = [d for d in range(w.dim()) if d != axis]
            if (w.shape[axis], v.shape[axis]) == (len(names), len(old_names)) and \
                    [w.shape[d] for d in others] == [v.shape[d] for d in others]:
                w = w.clone()
                w.index_copy_(axis, new_idx, v.index_select(axis, old_idx))
                fit[k] = w
                break
    if not fit:
        raise UserError(f"{ckpt_path}: no weights fit this network; give a checkpoint of the same arch and config")
    own.update(fit)
    model.load_state_dict(own)
    return runs_of(ckpt, ckpt_path)


def _save(out: Path, model, opt, sched, step, history, cfg, obj, elapsed, before=(), init_sha=None,
          precision=None) -> None:
    runs = [*before, run_record(asdict(cfg), step, elapsed, out, precision, init_sha)]
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp, log = out.with_name(out.name + ".part"), out.with_suffix(".json.part")
    try:   # by way of temporary names: a run killed while it saves keeps the last checkpoint whole
        torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                    "step": step, "history": history, "train_config": asdict(cfg),
                    "net_config": CONFIGS[cfg.config].to_dict(), "keypoint_names": list(obj.keypoint_names),
                    "elapsed_s": elapsed, "provenance": runs}, tmp)
        log.write_text(json.dumps({"train_config": asdict(cfg), "history": history}, indent=1))
        tmp.replace(out)
        log.replace(out.with_suffix(".json"))
    finally:
        tmp.unlink(missing_ok=True)
        log.unlink(missing_ok=True)
