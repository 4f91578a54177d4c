"""Model names: ``s0.5`` -> models/<object>_s0.5.onnx, ``hourglass_s0.5`` -> models/<object>_hourglass_s0.5.onnx."""

from __future__ import annotations

import re
from pathlib import Path

from oovpipe.errors import UserError

MODELS_DIR = Path("models")


def format_s(s: float) -> str:
    return f"{s:.2f}".rstrip("0").rstrip(".") if s != 1 else "1"


def default_model_name(object_name: str, s: float, arch: str = "renet") -> str:
    prefix = "" if arch == "renet" else f"{arch}_"
    return f"{object_name}_{prefix}s{format_s(s)}"


def scale_in_name(name: str) -> float | None:
    """The label scale a model name or path names (``s0.25``, ``hourglass_s1``,
    ``models/chair_s0.5.onnx`` -> 0.25, 1.0, 0.5), or None."""
    m = re.fullmatch(r"(?:.*_)?s(\d+(?:\.\d+)?)", Path(name).name.removesuffix(".onnx"))
    return float(m.group(1)) if m else None


def oracle_name(s: float) -> str:
    """The label of perfect heatmaps drawn at label scale ``s`` (track --oracle, compare's rows)."""
    return f"oracle_s{s:g}"


def is_model_file(name: str) -> bool:
    """Whether ``name`` names a model file (an .onnx path, or any existing path), not a short name."""
    p = Path(name)
    return p.suffix == ".onnx" or p.exists()


def resolve_model(name: str, object_name: str, models_dir: Path = MODELS_DIR) -> Path:
    """A path to an existing file, or a short name resolved under ``models_dir``."""
    p = Path(name)
    if is_model_file(name):
        if not p.exists():
            raise UserError(f"{p}: model file not found")
        return p
    cand = models_dir / f"{object_name}_{name}.onnx"
    if not cand.exists():
        have = sorted(x.stem for x in models_dir.glob(f"{object_name}_*.onnx")) if models_dir.exists() else []
        raise UserError(f"model {name!r}: {cand} not found; models for {object_name}: {', '.join(have) or 'none'} "
                        "(train one with 'oovpipe train' and 'oovpipe export')")
    return cand
