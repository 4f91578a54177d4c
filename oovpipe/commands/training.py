"""``oovpipe train`` and ``oovpipe export``: the networks."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from oovpipe.commands.common import Arch, NetSize, progress
from oovpipe.errors import exit_code


def train(
    object: Annotated[str, typer.Argument(help="Built-in object (chair, screen, keyboard, chessboard) or a TOML file.")],
    s: Annotated[float, typer.Option("--s", help="Label scale s of eq. 2 (1, 0.5, 0.33, 0.25).")] = 0.5,
    arch: Annotated[Arch, typer.Option(help="Network architecture.")] = Arch.renet,
    config: Annotated[NetSize, typer.Option(help="Network size: lite (N=128, width 1/4) or paper (N=256).")] = NetSize.lite,
    data: Annotated[str, typer.Option(help="'synth' (rendered on the fly) or a COCO keypoints JSON.")] = "synth",
    val_data: Annotated[Path | None, typer.Option(help="A COCO keypoints JSON of other frames to validate on (then all "
                                                       "of --data trains) [default: a 20% split of --data].")] = None,
    mix_synth: Annotated[float, typer.Option(min=0.0, max=0.99, help="With --data COCO.json: this share of each batch "
                                                                     "from renders of OBJECT (as with --data synth).")] = 0.0,
    steps: Annotated[int, typer.Option(help="Optimiser steps.")] = 3000,
    batch: Annotated[int, typer.Option(help="Batch size (per process under torchrun).")] = 16,
    lr: Annotated[float, typer.Option(help="Peak learning rate of the one-cycle schedule.")] = 2e-3,
    sigma: Annotated[float, typer.Option(help="Label Gaussian sigma, heatmap px at N=128.")] = 4.0,
    full_views: Annotated[int, typer.Option(help="Rendered full views in the cache (80% train, 20% val).")] = 2000,
    seed: Annotated[int, typer.Option(help="Seed for data and weights.")] = 0,
    threads: Annotated[int, typer.Option(help="torch CPU threads.")] = 2,
    device: Annotated[str, typer.Option(help="torch device: cpu or cuda.")] = "cpu",
    val_every: Annotated[int, typer.Option(help="Validate and checkpoint every K steps.")] = 250,
    out: Annotated[Path | None, typer.Option(help="Checkpoint path [default: checkpoints/OBJECT[_hourglass]_sS.pt].")] = None,
    resume: Annotated[bool, typer.Option(help="Resume from OUT if it exists.")] = True,
    picture: Annotated[Path | None, typer.Option(help="Write a PNG of the first batch (image beside heatmaps).")] = None,
    init_from: Annotated[Path | None, typer.Option(help="Start from these weights where shapes fit (a .pt, or a ReNet .onnx).")] = None,
    full_circle: Annotated[bool, typer.Option(help="Views from all azimuths, not only the object's \\[views] envelope.")] = False,
    close_fraction: Annotated[float, typer.Option(min=0.0, max=1.0, help="Share of views rendered from close range.")] = 0.0,
    close_distance: Annotated[tuple[float, float], typer.Option(help="Close views: NEAR FAR distance, diameters.")] = (0.45, 1.0),
    visible: Annotated[tuple[float, float], typer.Option(help="Training crops: LO HI, the share of the keypoints in "
                                                              "view, drawn evenly between them.")] = (0.25, 1.0),
    stop_at: Annotated[int | None, typer.Option(help="End this run at step K (schedule of --steps kept; resumable).")] = None,
    precision: Annotated[str, typer.Option(help="auto (bf16 where the CPU/GPU has it natively, else fp32), fp32 or bf16.")] = "auto",
    camera_look: Annotated[bool, typer.Option(help="Make each sample look taken by a real camera (gray sensor, exposure, "
                                                   "vignetting, noise, blur, JPEG, glare, a hand over the edge).")] = False,
    perspective: Annotated[float, typer.Option(help="Planar objects: warp each sample by a random perspective, the corners "
                                                    "moved up to this share of the half side (e.g. 0.3): views the photos lack.")] = 0.0,
    rotate: Annotated[float, typer.Option(help="Turn the camera about its centre by up to this many degrees per sample "
                                               "(any object; photos need --calib): the object off the optical axis.")] = 0.0,
    turn: Annotated[float, typer.Option(help="Turn each sample in the image by up to this many degrees (180: any roll, "
                                             "for a camera held at any angle).")] = 30.0,
    maps: Annotated[int, typer.Option(help="Heatmaps of MAPS x N px a side: 1 (the paper's) or 2 (effnet-lite0 "
                                           "only: an s < 1 network's object on as many map px as at s = 1; --sigma stays in "
                                           "px of a 128 px map, so --sigma 2 draws 4 px blobs on 256 px maps).")] = 1,
    decoder: Annotated[str, typer.Option(help="effnet-lite0's decoder: unet, or canvas (--s 0.5 only: it decodes on "
                                               "eq. 2's canvas, the input's features in its middle, so a point in view "
                                               "peaks where its feature is).")] = "unet",
    calib: Annotated[Path | None, typer.Option(help="The photos' calibration (OpenCV / ROS YAML, ViSP XML): they are "
                                                    "undistorted as the tracker's frames are; needed by --rotate.")] = None,
) -> None:
    """Train a heatmap network on synthetic views (or COCO-labelled photos).

    Example: [bold]oovpipe train chair --s 0.5 --steps 3000[/bold]; under DDP:
    [bold]torchrun --nproc-per-node 2 -m oovpipe train chair --s 0.5[/bold]
    """
    from oovpipe.models import default_model_name
    from oovpipe.nn.train import TrainConfig
    from oovpipe.nn.train import train as run_train

    cfg = TrainConfig(object=object, s=s, arch=arch.value, config=config.value, data=data,
                      val_data=str(val_data) if val_data else None, mix_synth=mix_synth, steps=steps, batch=batch,
                      lr=lr, sigma=sigma, full_views=full_views, seed=seed, threads=threads, device=device,
                      val_every=val_every, init_from=str(init_from) if init_from else None,
                      full_circle=full_circle, close_fraction=close_fraction, precision=precision,
                      close_distance=close_distance, camera_look=camera_look, visible=visible,
                      perspective=perspective, rotate=rotate, calib=str(calib) if calib else None,
                      turn=turn, maps=maps, decoder=decoder)
    out = out or Path("checkpoints") / (default_model_name(Path(object).stem, s, arch.value) + ".pt")
    with progress() as bar:
        task = bar.add_task(f"train {out.name}", total=steps, info="")

        def show(row):
            val = {k[4:]: round(v, 3) for k, v in row.items() if k.startswith("val_")}
            bar.update(task, completed=row["step"], info=f"loss {row['loss']:.4f} " + (str(val) if val else ""))

        result = run_train(cfg, out, resume=resume, progress=show, picture=picture, stop_at=stop_at)
    if result.get("interrupted"):
        typer.echo(f"stopped at step {result['step']} of {steps}: saved {out}; the same command resumes it")
        raise typer.Exit(exit_code(result["interrupted"]))
    if result["history"]:
        typer.echo(f"saved {out} ({result['elapsed_s']:.0f} s); last validation: {result['history'][-1]}")

def export(
    ckpt: Annotated[Path, typer.Argument(help="Checkpoint from 'oovpipe train'.", exists=True, dir_okay=False)],
    out: Annotated[Path, typer.Argument(help="ONNX file to write, e.g. models/chair_s0.5.onnx.")],
    recipe: Annotated[str | None, typer.Option(help="The justfile recipe that makes OUT, kept in its provenance.")] = None,
) -> None:
    """Export a checkpoint to ONNX with its metadata (object, keypoints, s, N, M, arch, data, and the
    provenance: every training run behind it, its steps, time and starting checkpoint).

    Example: [bold]oovpipe export checkpoints/chair_s0.5.pt models/chair_s0.5.onnx[/bold]
    """
    from oovpipe.nn.export import export as run_export

    info = run_export(ckpt, out, recipe=recipe)
    typer.echo(f"wrote {out} (ONNX Runtime vs torch max |diff| {info['max_abs_diff']:.1e}; "
               f"object {info['object']}, s {info['s']}, N {info['N']}, arch {info['arch']}, "
               f"steps {info['total_steps']} in all)")
