"""Fields of frozen config dataclasses set by name, from values or command-line strings (the
``--set NAME=VALUE`` of every stage and run config)."""

from __future__ import annotations

import typing
from dataclasses import fields, is_dataclass, replace

from oovpipe.errors import UserError


def parse_settings(items: list[str]) -> dict[str, str]:
    """``["power=8", "polish.iterations=5"]`` -> ``{"power": "8", "polish.iterations": "5"}``."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise UserError(f"--set {item!r}: give FIELD=VALUE (NAME=VALUE), e.g. --set particles=500 or --set polish.iterations=5")
        out[key.strip().replace("-", "_")] = value.strip()
    return out


def get_field(obj, path: tuple[str, ...]):
    """The value ``path`` names in nested config dataclasses; KeyError where a part is no field."""
    for p in path:
        if not is_dataclass(obj) or p not in {f.name for f in fields(obj)}:
            raise KeyError(p)
        obj = getattr(obj, p)
    return obj


def set_field(obj, path: tuple[str, ...], value, where: str):
    name = path[0]
    if len(path) > 1:
        return replace(obj, **{name: set_field(getattr(obj, name), path[1:], value, where)})
    hint = typing.get_type_hints(type(obj))[name]
    if isinstance(value, str):
        value = parse_value(value, hint, where)
    try:
        return replace(obj, **{name: value})
    except (TypeError, ValueError) as e:
        raise UserError(f"{where}: {e}") from None


def parse_value(text: str, hint, where: str):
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
            return tuple(parse_value(t, args[0], where) for t in text.split(",") if t.strip())
        if hint in (int, float, str):
            return hint(text)
    except ValueError:
        raise UserError(f"{where}: not a valid {getattr(hint, '__name__', hint)}") from None
    raise UserError(f"{where}: this setting cannot be given as text")
