"""The pose stages by name, each with its config dataclass: adding one is a class, a config and a
dict entry, and every config field is settable by name (``track --set FIELD=VALUE``)."""

from __future__ import annotations

import dataclasses
import typing

from oovpipe.errors import UserError
from oovpipe.pose.optimiser import Optimiser, OptimiserConfig
from oovpipe.pose.particle_filter import ParticleConfig, ParticleFilter
from oovpipe.pose.pnp import PnPConfig, PnPFromPeaks

TRACKERS = {"particle": (ParticleFilter, ParticleConfig), "optimise": (Optimiser, OptimiserConfig),
            "pnp": (PnPFromPeaks, PnPConfig)}


def make_stage(name: str, **options):
    """The stage ``name`` with its config's defaults replaced by ``options`` (values of the
    fields' types, or strings to parse, as from the command line)."""
    if name not in TRACKERS:
        raise UserError(f"unknown tracker {name!r}; choose one of {', '.join(TRACKERS)}")
    return TRACKERS[name][0](stage_config(name, options))


def stage_config(name: str, options: dict):
    """``TRACKERS[name]``'s config with ``options`` set, each checked against its field."""
    config = TRACKERS[name][1]
    fields = {f.name: f for f in dataclasses.fields(config)}
    hints = typing.get_type_hints(config)
    values = {}
    for key, value in options.items():
        if key not in fields:
            raise UserError(f"{key}: the {name} tracker has no such option; its fields (--set FIELD=VALUE): {', '.join(fields)}")
        values[key] = _parse(value, hints[key], f"--set {key}={value}") if isinstance(value, str) else value
    return config(**values)


def parse_settings(items: list[str]) -> dict[str, str]:
    """``["power=8", "refine=false"]`` -> ``{"power": "8", "refine": "false"}``."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise UserError(f"--set {item!r}: give FIELD=VALUE, e.g. --set particles=500")
        out[key.strip().replace("-", "_")] = value.strip()
    return out


def _parse(text: str, hint, where: str):
    """A command-line string as a value of the field's type (bool, int, float, str, optional, tuple)."""
    args = typing.get_args(hint)
    if type(None) in args:   # X | None
        if text.lower() in ("none", "auto", ""):
            return None
        hint = next(a for a in args if a is not type(None))
        args = typing.get_args(hint)
    try:
        if hint is bool:
            if text.lower() not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError(text)
            return text.lower() in ("true", "1", "yes")
        if typing.get_origin(hint) is tuple:
            return tuple(_parse(t, args[0], where) for t in text.split(",") if t.strip())
        if hint in (int, float, str):
            return hint(text)
    except ValueError:
        raise UserError(f"{where}: not a valid {getattr(hint, '__name__', hint)}") from None
    raise UserError(f"{where}: this option cannot be set from the command line")
