"""One way to configure a track run. ``TrackConfig`` holds every setting: the networks, the
switching policy (``SwitchingConfig``), the pose stage's config with its nested ones (the particle
filter's ``polish`` and ``pnp``), the start. It is resolved in one order: the defaults, then the
object's ``[tracking]`` table, then the preset, then ``--set NAME=VALUE`` (every other flag of
``track`` is an alias of one such name). A name is a field of the run, of the switching policy or
of the stage (``particles``), nested ones dotted (``polish.iterations``); ``switching.`` and
``stage.`` prefixes are accepted too."""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field, fields, is_dataclass

from oovpipe.errors import UserError
from oovpipe.heatmaps.switching import PRESETS as NETWORK_PRESETS
from oovpipe.heatmaps.switching import SwitchingConfig
from oovpipe.pose.registry import TRACKERS
from oovpipe.settings import get_field, set_field

INITS = ("pnp", "gt")


@dataclass(frozen=True)
class TrackConfig:
    """``model``: the main (s < 1) network, a name (``s0.5`` -> ``<object>_s0.5.onnx``) or a path;
    ``in_view_model``: the in-view network, a name, a path, ``none`` or ``auto`` (the object's s1
    where one is shipped and the main network is s < 1, not with ``oracle``); ``oracle``: perfect
    heatmaps at the s the models name; ``tracker``: the pose stage (``TRACKERS``) and ``stage`` its
    config; ``init``: ``pnp`` (from the first frame's heatmaps) or ``gt``; ``threads``: ONNX
    Runtime threads per network (None: 1 with ``overlap`` and logging, else 2); ``overlap``: the
    next frame's networks (and the logging) in threads beside the pose stage; ``turns``: the main
    network's maps averaged over its input turned by that many quarter turns (1, 2 or 4; for a
    network trained with ``--turn 90``; each costs one more run of it)."""

    model: str = "s0.5"
    in_view_model: str = "auto"
    oracle: bool = False
    switching: SwitchingConfig = SwitchingConfig()
    tracker: str = "particle"
    stage: typing.Any = field(default_factory=lambda: TRACKERS["particle"][1]())
    init: str = "pnp"
    threads: int | None = None
    overlap: bool = True
    turns: int = 1

    def __post_init__(self):
        from oovpipe.heatmaps.onnx import check_turns

        check_turns(self.turns)
        if self.tracker not in TRACKERS:
            raise UserError(f"tracker {self.tracker!r}: choose one of {', '.join(TRACKERS)}")
        if not isinstance(self.stage, TRACKERS[self.tracker][1]):
            raise UserError(f"the {self.tracker} tracker's config must be a {TRACKERS[self.tracker][1].__name__}")
        if self.init not in INITS:
            raise UserError(f"init {self.init!r}: choose one of {', '.join(INITS)}")
        if self.threads is not None and self.threads < 1:
            raise UserError(f"threads {self.threads}: give at least 1")

    def as_dict(self) -> dict:
        """Every field, nested configs as tables (for the run's JSON and MCAP metadata)."""
        return dataclasses.asdict(self)


# name -> settings over the defaults (and over the object's [tracking]), as --set would give them:
# the network compositions of ``heatmaps.switching.PRESETS`` (one table of them), where a preset
# may also set any other field
PRESETS: dict[str, dict[str, object]] = {
    name: {**({"model": main} if main != TrackConfig.model else {}),
           **({"in_view_model": "none"} if in_view is None else {}), **({"oracle": True} if oracle else {})}
    for name, (main, in_view, oracle) in NETWORK_PRESETS.items()}


def resolve(obj=None, preset: str = "default", settings: dict | None = None) -> TrackConfig:
    """The run's config: the defaults, ``obj``'s ``[tracking]`` values, the preset, ``settings``
    (name -> value or command-line string), in that order."""
    if preset not in PRESETS:
        raise UserError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    settings = dict(settings or {})
    layers = [(object_settings(obj), f"object {obj.name}'s [tracking]" if obj else ""),
              (PRESETS[preset], f"preset {preset}"), (settings, "--set")]
    tracker = next((str(s["tracker"]) for s, _ in reversed(layers) if "tracker" in s), "particle")
    if tracker not in TRACKERS:
        raise UserError(f"tracker {tracker!r}: choose one of {', '.join(TRACKERS)}")
    cfg = TrackConfig(tracker=tracker, stage=TRACKERS[tracker][1]())
    for values, where in layers:
        values = {k: v for k, v in values.items() if k != "tracker"}
        if where.startswith("object") and tracker != "particle":
            values.pop("refine", None)   # the polish is the particle filter's
        cfg = apply(cfg, values, where)
    return cfg


def object_settings(obj) -> dict:
    """An object's ``[tracking]`` table as settings (its switching counts, its polish choice)."""
    if obj is None:
        return {}
    out = {"in_view_points": obj.in_view_points, "hand_over": obj.hand_over}
    if obj.refine is not None:
        out["refine"] = obj.refine
    return out | dict(obj.settings)


def names(cfg: TrackConfig) -> list[str]:
    """Every settable name of ``cfg``, nested ones dotted (for the error on an unknown one and --help)."""
    out = []

    def walk(obj, prefix):
        for f in fields(obj):
            value = getattr(obj, f.name)
            if is_dataclass(value):
                walk(value, f"{prefix}{f.name}.")
            else:
                out.append(prefix + f.name)

    for f in fields(cfg):
        value = getattr(cfg, f.name)
        if f.name in ("switching", "stage"):
            walk(value, "")
        elif not is_dataclass(value):
            out.append(f.name)
    return out


def apply(cfg: TrackConfig, settings: dict, where: str = "--set") -> TrackConfig:
    """``cfg`` with each ``name = value`` of ``settings`` set; a string is parsed by the field's type."""
    for key, value in settings.items():
        path = _path(cfg, key.replace("-", "_"), where)
        cfg = set_field(cfg, path, value, f"{where} {key}={value}" if where == "--set" else f"{where}: {key} = {value!r}")
    return cfg


def differences(cfg: TrackConfig, base: TrackConfig) -> list[str]:
    """``name=value`` for each setting of ``cfg`` that differs from ``base`` (for output names)."""
    a, b = _flat(cfg), _flat(base)
    return [f"{k}={_short(v)}" for k, v in a.items() if b.get(k) != v]


def _flat(cfg: TrackConfig) -> dict:
    out = {"tracker": cfg.tracker}
    for name in names(cfg):
        out[name] = get_field(cfg, _path(cfg, name, ""))
    return out


def _short(v) -> str:
    if isinstance(v, tuple):
        return ",".join(_short(x) for x in v)
    if isinstance(v, float):
        return f"{v:g}"
    return str(v).replace("/", "_")


def _path(cfg: TrackConfig, key: str, where: str) -> tuple[str, ...]:
    """The attribute path of a name: a run field, else the switching policy's, else the stage's."""
    parts = tuple(key.split("."))
    if parts[0] in ("switching", "stage") and len(parts) > 1:
        path = parts
    elif parts[0] in {f.name for f in fields(cfg)} - {"switching", "stage"}:
        path = parts
    elif parts[0] in {f.name for f in fields(cfg.switching)}:
        path = ("switching", *parts)
    else:
        path = ("stage", *parts)
    try:
        value = get_field(cfg, path)
    except KeyError:
        raise UserError(f"{key}: the {cfg.tracker} tracker has no such option ({where or 'a setting'}); "
                        f"known settings: {', '.join(names(cfg))}") from None
    if is_dataclass(value):
        raise UserError(f"{key} is a group ({where or 'a setting'}); set one of its fields, e.g. "
                        f"{key}.{fields(value)[0].name}=VALUE")
    return path
