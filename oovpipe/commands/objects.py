"""The commands that make objects: texture (bake an object's look from a recording with poses)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from oovpipe.commands.common import parse_frames
from oovpipe.errors import UserError


def texture(
    object: Annotated[str, typer.Argument(help="Object (built-in or TOML file) whose mesh has planar faces.")],
    recording: Annotated[Path, typer.Argument(help="MCAP recording of the object with its poses (/object/pose).")],
    out: Annotated[Path, typer.Option(help="Folder for NAME.toml, NAME.obj/.mtl, NAME.png and NAME-views.png.")],
    frames: Annotated[str | None, typer.Option(help="Frames to bake from, by index (0 = first): e.g. 0-79 or "
                                                    "0-79,90 [default: every frame with a pose].")] = None,
    size: Annotated[int, typer.Option(min=16, help="Each face's square tile, px.")] = 256,
    max_frames: Annotated[int | None, typer.Option(help="Read at most this many frames.")] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace OUT/NAME.toml if it exists.")] = False,
) -> None:
    """Bake an object's look from real frames with known poses: each planar face, where it faces the
    camera and is not hidden, unwarped into a square tile, the views blended by how squarely and
    closely each sees it; writes an atlas, an OBJ + MTL with UVs into it and an object TOML that
    uses them (same keypoints, frame and envelope), and NAME-views.png (real frames over renders).

    Example: [bold]oovpipe texture cube runs/cube.mcap --out runs/cube_textured --frames 0-79[/bold]
    """
    import tomllib

    import cv2

    from oovpipe.io.mcap_source import McapSource
    from oovpipe.objects import load_object, object_file
    from oovpipe.objects.bake_texture import BakeConfig, bake, comparison, write_textured_object

    obj = load_object(object)
    source = tomllib.loads(object_file(object).read_text())
    if (out / f"{obj.name}.toml").exists() and not overwrite:
        raise UserError(f"{out / (obj.name + '.toml')} exists; pass --overwrite to replace it")
    chosen = parse_frames(frames)
    src = McapSource(recording, max_frames=max_frames)
    if not src.has_ground_truth:
        raise UserError(f"{recording}: no poses (/object/pose) in the recording; record them with "
                        "`oovpipe record --poses FILE` (or `oovpipe synth`)")

    def selected():
        return (f for f in src if chosen is None or f.index in chosen)

    baked = bake(obj, selected(), BakeConfig(size=size))
    header = (f"# baked by `oovpipe texture {object} {recording.name}{' --frames ' + frames if frames else ''}` "
              f"from {len(baked.frames)} frames ({baked.frames[0]}-{baked.frames[-1]}) of {recording.name}\n")
    toml = write_textured_object(source, obj.mesh, baked, out, header)
    baked_obj = load_object(toml)
    picks = {baked.frames[round(k * (len(baked.frames) - 1) / 3)] for k in range(4)}
    shown = [f for f in selected() if f.index in picks and f.gt is not None]
    cv2.imwrite(str(out / f"{obj.name}-views.png"), cv2.cvtColor(comparison(baked_obj, shown), cv2.COLOR_RGB2BGR))
    faces = ", ".join(f"{100 * s:.0f}%/{v}" for s, v in zip(baked.seen, baked.views))
    typer.echo(f"wrote {toml} (+ .obj, .mtl, .png, -views.png): {len(baked.facets)} faces from {len(baked.frames)} "
               f"frames; each face's texels seen / frames: {faces}")
