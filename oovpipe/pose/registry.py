"""The pose stages by name, each with its config dataclass: adding one is a class, a config and a
dict entry, and every config field is settable by name (``track --set FIELD=VALUE``)."""

from __future__ import annotations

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
    """``TRACKERS[name]``'s config with ``options`` set (nested fields by a dotted name,
    ``polish.iterations``), each value checked against its field's type."""
    from dataclasses import fields

    from oovpipe.settings import get_field, set_field

    cfg = TRACKERS[name][1]()
    for key, value in options.items():
        path = tuple(key.split("."))
        try:
            get_field(cfg, path)
        except KeyError:
            known = ", ".join(f.name for f in fields(cfg))
            raise UserError(f"{key}: the {name} tracker has no such option; its fields (--set FIELD=VALUE): {known}") from None
        cfg = set_field(cfg, path, value, f"--set {key}={value}")
    return cfg
