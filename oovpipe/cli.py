"""The ``oovpipe`` command line: the typer app, its error handling, and the commands registered
from ``oovpipe.commands`` (one module per group, each command thin over the library)."""

from __future__ import annotations

import logging
from typing import Annotated

import typer
from typer.core import TyperGroup

from oovpipe.commands import adapt, evaluate, models, objects, recordings, track, training
from oovpipe.errors import UserError, exit_code, signal_name


class _Group(TyperGroup):
    """Turns a ``UserError`` from any command into one red line and exit code 2, never a traceback;
    Ctrl-C or SIGTERM (after the command has finished its outputs and said what it kept) into
    one line and the shell's code for the signal (130, 143)."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except UserError as e:
            typer.secho(f"error: {e}", fg="red", err=True)
            raise typer.Exit(2) from None
        except KeyboardInterrupt as e:
            typer.secho(f"interrupted ({signal_name(e)})", fg="yellow", err=True)
            raise typer.Exit(exit_code(e)) from None


app = typer.Typer(cls=_Group, add_completion=False, no_args_is_help=True, rich_markup_mode="rich",
                  help="Camera pose of a known object from close-up views: heatmap CNN with out-of-view "
                       "points (Moolan-Feroze & Calway), particle filter / optimiser / PnP, MCAP in, Rerun out.")


@app.callback()
def main(verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Debug logging.")] = False) -> None:
    logging.basicConfig(level=logging.DEBUG if verbose else logging.WARNING, format="%(levelname)s: %(message)s")
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        from oovpipe.errors import raise_terminated

        signal.signal(signal.SIGTERM, raise_terminated)   # kill stops a run as Ctrl-C does


for command in (training.train, training.export, recordings.synth, recordings.zoom, recordings.inspect, recordings.replay,
                recordings.record, track.track, recordings.label, objects.texture, adapt.adapt):
    app.command()(command)
app.command("evaluate-heatmaps")(evaluate.evaluate_heatmaps)
app.command()(evaluate.compare)
app.command()(models.models)
