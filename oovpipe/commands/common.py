"""What the commands share: the choices of their options, the progress bar, where Rerun output goes."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer


class Arch(StrEnum):
    renet = "renet"
    hourglass = "hourglass"
    effnet_lite0 = "effnet-lite0"


class NetSize(StrEnum):
    lite = "lite"
    paper = "paper"
    tiny = "tiny"


class Trajectory(StrEnum):
    approach = "approach"
    orbit = "orbit"
    handheld = "handheld"


class PosesBy(StrEnum):
    auto = "auto"
    index = "index"
    stamp = "stamp"


class Tracker(StrEnum):
    particle = "particle"
    optimise = "optimise"
    pnp = "pnp"


ModelDirs = Annotated[list[Path] | None, typer.Option(
    "--models", exists=True, file_okay=False,
    help="A folder where model names (s0.5, hourglass_s0.5) resolve first (repeatable); then the folders of "
         "OOVPIPE_MODELS, then the models shipped with oovpipe ('oovpipe models' lists them).")]


def progress():
    """A rich progress bar: description, bar, done / total, time left, and a free ``info`` field."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                    TextColumn("{task.fields[info]}"))


def rerun_target(rrd: Path | None, spawn: bool, connect: bool, default: Path) -> tuple[str, Path | None]:
    if spawn and connect:
        raise typer.BadParameter("give --spawn or --connect, not both")
    if spawn:
        return "spawn", None
    if connect:
        return "connect", None
    return "save", rrd or default


def parse_frames(spec: str | None) -> set[int] | None:
    """``"0-79"`` or ``"0-79,90,100-109"`` (inclusive) -> frame indices; None: every frame."""
    if spec is None:
        return None
    out: set[int] = set()
    try:
        for part in spec.split(","):
            a, _, b = part.strip().partition("-")
            lo, hi = int(a), int(b) if b else int(a)
            if lo < 0 or hi < lo:
                raise ValueError
            out.update(range(lo, hi + 1))
    except ValueError:
        raise typer.BadParameter(f"--frames {spec!r}: give frame indices as FIRST-LAST (inclusive), e.g. 0-79 or 0-79,90") from None
    return out
