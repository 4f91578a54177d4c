"""``oovpipe adapt``: the networks and the look learnt from a user's own unlabelled video."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from oovpipe.commands.common import parse_frames, progress
from oovpipe.errors import UserError


def adapt(
    recording: Annotated[Path, typer.Argument(help="MCAP recording of the user's video (poses not needed).")],
    frames: Annotated[str, typer.Option(help="The video's frames to learn from, e.g. 110-163 (the track runs from the "
                                             "recording's first frame to the last of them).")],
    net: Annotated[list[Path], typer.Option(help="A network to adapt: a checkpoint from 'oovpipe train' (or an exported "
                                                 "ReNet .onnx); give the s < 1 one and, if any, the s = 1 one (without one, the "
                                                 "preset's in-view network tracks, unchanged).")],
    out: Annotated[Path, typer.Option(help="Folder for each round's files (roundK/) and report.json.")],
    object: Annotated[str | None, typer.Option(help="Object (built-in or TOML file) [default: the recording's].")] = None,
    labels: Annotated[Path | None, typer.Option(help="The user's COCO keypoints labels, trained on beside the "
                                                     "pseudo-labels (e.g. from 'label --from-poses').")] = None,
    val: Annotated[Path | None, typer.Option(help="COCO labels of other frames, never trained on: each round's "
                                                  "figures (PCK).")] = None,
    rounds: Annotated[int, typer.Option(min=1, help="Rounds of track, check, bake, label, fine-tune.")] = 2,
    steps: Annotated[int, typer.Option(min=1, help="Fine-tuning steps of each network per round.")] = 300,
    lr: Annotated[float, typer.Option(help="Peak learning rate of each fine-tune.")] = 5e-4,
    threads: Annotated[int, typer.Option(min=1, help="torch CPU threads.")] = 2,
    preset: Annotated[str, typer.Option(help="The track's preset.")] = "default",
    set_: Annotated[list[str] | None, typer.Option("--set", help="A track setting NAME=VALUE (as 'track --set').")] = None,
    bake: Annotated[bool, typer.Option(help="Bake the faces the object's look lacks from the accepted frames.")] = True,
    min_edges: Annotated[float, typer.Option(help="Check: the least share of the mesh's edge samples on image edges.")] = 0.45,
    min_ncc: Annotated[float, typer.Option(help="Check: the least correlation with the object's pictures (where in view).")] = 0.8,
    max_offset: Annotated[float, typer.Option(help="Check: the networks' peaks' largest median distance from the "
                                                   "pose's keypoints, in object sizes.")] = 0.1,
) -> None:
    """Learn from a video without labels: in rounds, track it, keep the frames whose pose a
    label-free check confirms (the mesh's edges on image edges, the pictures' correlation, the
    networks' peaks near the pose), bake the faces the look lacks from them, write them as COCO
    pseudo-labels beside --labels, fine-tune each --net on both, and report the round (accepted
    share, PCK on --val). Each round's networks, labels and look land in OUT/roundK/.

    Example: [bold]oovpipe adapt runs/cube/cube.mcap --frames 110-163 --net checkpoints/cube_s0.5.pt
    --labels labels-0-79.json --val labels-80-109.json --out runs/adapt[/bold]
    """
    from dataclasses import replace

    from oovpipe.adapt import AdaptConfig, CheckConfig
    from oovpipe.adapt import adapt as run_adapt
    from oovpipe.io.mcap_source import McapSource
    from oovpipe.settings import parse_settings

    chosen = parse_frames(frames)
    if not chosen:
        raise UserError(f"--frames {frames!r}: give the frames to learn from, e.g. 110-163")
    for p, what in ((recording, "recording"), (labels, "--labels"), (val, "--val")):
        if p is not None and not p.is_file():
            raise UserError(f"{p}: no such file ({what})")
    named = McapSource(recording).object_name
    object_ref = object or named
    if object is not None and named is not None:
        from oovpipe.objects import load_object

        if load_object(object).name != named:
            raise UserError(f"{recording}: the recording is of {named!r}, not --object {object!r}; give its object")
    if object_ref is None:
        raise UserError(f"{recording}: the recording names no object; pass --object NAME|FILE.toml")
    cfg = AdaptConfig(frames=frozenset(chosen), labels=labels, val=val, rounds=rounds, steps=steps, lr=lr,
                      threads=threads, preset=preset, settings=parse_settings(set_ or []), bake=bake,
                      check=replace(CheckConfig(), min_edges=min_edges, min_ncc=min_ncc, max_offset=max_offset))
    with progress() as bar:
        tasks: dict[str, int] = {}

        def show(what: str, done: int, total: int) -> None:
            if what not in tasks:
                tasks[what] = bar.add_task(what, total=total, info="")
            bar.update(tasks[what], completed=done)

        rows = run_adapt(recording, object_ref, list(net), out, cfg, show, echo=bar.console.print)
    typer.echo(f"wrote {out / 'report.json'}: {len(rows)} rounds")
