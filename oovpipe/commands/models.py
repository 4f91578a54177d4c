"""``oovpipe models``: the models that names resolve to, from each file's ONNX metadata."""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from oovpipe.commands.common import ModelDirs


def _figure(val: dict | None, key: str) -> str:
    v = (val or {}).get(key)
    return "-" if not isinstance(v, float) or v != v else f"{v:.2f}"   # NaN: no such views in validation


def models(
    object: Annotated[str | None, typer.Argument(help="Only this object's models (chair, screen, ...); all by default.")] = None,
    models: ModelDirs = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the list as JSON instead of tables.")] = False,
) -> None:
    """List the models a name like s0.5 can resolve to: per folder of the search path (--models, then
    OOVPIPE_MODELS, then the shipped models), each file's object, name, s, arch, config (with the
    maps' side where finer than the input's, and a decoder other than the U-Net), total training
    steps (all runs), how far its training turned the views (turn, deg: 90 for --turns 4) and
    validation PCK (in view at >= 0.8 visible, in view, out of view at < 0.5 visible). The first
    folder that has a name wins; a later file of that name is marked shadowed.

    Example: [bold]oovpipe models chair[/bold]; [bold]OOVPIPE_MODELS=~/my-models oovpipe models --json[/bold]
    """
    import json

    from rich.console import Console
    from rich.table import Table

    from oovpipe.models import list_models, search_path

    dirs = search_path(models or ())
    found = list_models(dirs, object)
    if json_out:
        typer.echo(json.dumps([m.as_dict() for m in found], indent=1))
        return
    con = Console(width=None if sys.stdout.isatty() else 140)
    for d in dirs:
        rows = [m for m in found if m.folder == d]
        if not rows:
            con.print(f"{d.path} ({d.source}): no models" + (f" for {object}" if object else ""))
            continue
        t = Table(title=f"{d.path} ({d.source})", title_justify="left")
        for c, just in (("object", "left"), ("name", "left"), ("s", "right"), ("arch", "left"), ("config", "left"),
                        ("steps", "right"), ("turn", "right"), ("val in@.05 vis>=.8", "right"), ("val in@.05", "right"),
                        ("val out@.1 vis<.5", "right")):
            t.add_column(c, justify=just)
        for m in rows:
            name = m.name + (" (shadowed)" if m.shadowed else "") + (f" [red]unreadable: {m.error}[/red]" if m.error else "")
            config = (m.config or "-") + (f", maps {m.M} px" if m.M else "") + (f", {m.decoder} decoder" if m.decoder else "")
            t.add_row(m.object, name, "-" if m.s is None else f"{m.s:g}", m.arch or "-", config, m.steps,
                      "-" if m.turn is None else f"{m.turn:g}",
                      _figure(m.validation, "val_in_pck05_vis>=0.8"), _figure(m.validation, "val_in_pck05"),
                      _figure(m.validation, "val_out_pck10_vis<0.5"))
        con.print(t)
    if not dirs:
        con.print("no models folder: none is shipped here; give --models DIR or set OOVPIPE_MODELS")
