"""Model names and where they resolve. A short name like ``s0.5`` (``hourglass_s0.5``) is the file
``<object>_s0.5.onnx`` in the first folder of the search path that has it: ``--models DIR``, then
the folders of ``OOVPIPE_MODELS`` (separated by ``os.pathsep``), then the models shipped with
oovpipe. A path to a file is used as it is."""

from __future__ import annotations

import json
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from oovpipe.errors import UserError

ENV_VAR = "OOVPIPE_MODELS"


def shipped_models_dir() -> Path | None:
    """The models shipped with oovpipe: ``oovpipe/shipped_models`` in an installed wheel (pyproject.toml
    maps the repository's ``models/`` folder there), else the repository's ``models/`` beside the
    package (a checkout, an editable install). A folder, not ``importlib.resources``' traversables:
    ONNX Runtime opens models by file path."""
    pkg = Path(__file__).resolve().parent
    repo = pkg.parent
    for d in (pkg / "shipped_models", repo / "models" if (repo / "pyproject.toml").exists() else None):
        if d is not None and d.is_dir():
            return d
    return None


@dataclass(frozen=True)
class ModelDir:
    """A folder of the search path and what put it there (``--models``, ``OOVPIPE_MODELS``, ``shipped``)."""

    path: Path
    source: str


def search_path(models: Sequence[Path] = ()) -> tuple[ModelDir, ...]:
    """The folders short model names resolve in, first to last: ``models`` (``--models``), the folders
    of ``OOVPIPE_MODELS``, the shipped folder. A folder given that does not exist is an error."""
    dirs = [ModelDir(Path(p), "--models") for p in models]
    dirs += [ModelDir(Path(p), ENV_VAR) for p in os.environ.get(ENV_VAR, "").split(os.pathsep) if p]
    for d in dirs:
        if not d.path.is_dir():
            raise UserError(f"{d.path}: no such models folder (from {d.source})")
    shipped = shipped_models_dir()
    if shipped is not None:
        dirs.append(ModelDir(shipped, "shipped"))
    return tuple(dirs)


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


def _as_dirs(dirs: Sequence[ModelDir | Path] | None) -> tuple[ModelDir, ...]:
    if dirs is None:
        return search_path()
    return tuple(d if isinstance(d, ModelDir) else ModelDir(Path(d), "--models") for d in dirs)


def find_model(name: str, object_name: str, dirs: Sequence[ModelDir | Path] | None = None) -> Path | None:
    """The file a short name resolves to in ``dirs`` (default: ``search_path()``), or None."""
    for d in _as_dirs(dirs):
        cand = d.path / f"{object_name}_{name}.onnx"
        if cand.is_file():
            return cand
    return None


def resolve_model(name: str, object_name: str, dirs: Sequence[ModelDir | Path] | None = None) -> Path:
    """A path to an existing file, or a short name resolved in ``dirs`` (default: ``search_path()``)."""
    p = Path(name)
    if is_model_file(name):
        if not p.exists():
            raise UserError(f"{p}: model file not found")
        return p
    dirs = _as_dirs(dirs)
    found = find_model(name, object_name, dirs)
    if found is None:
        have = sorted({m.name for m in list_models(dirs, object_name)})
        where = ", ".join(f"{d.path} ({d.source})" for d in dirs) or "no folder (set --models or OOVPIPE_MODELS)"
        raise UserError(f"model {name!r}: {object_name}_{name}.onnx not found in {where}; models for {object_name}: "
                        f"{', '.join(have) or 'none'} (train one with 'oovpipe train' and 'oovpipe export')")
    return found


@dataclass(frozen=True)
class ModelInfo:
    """One model file of the search path, as its ONNX metadata describes it (None where it does not
    say; ``turn``: how far its training turned the views, deg; ``M``: its heatmaps' side, px, where
    they are finer than its input, ``train --maps 2``; ``decoder``: an effnet's other than the
    U-Net, ``train --decoder``); ``shadowed``: a folder earlier in
    the search path has a file of the same name."""

    path: Path
    folder: ModelDir
    object: str
    name: str
    s: float | None = None
    arch: str | None = None
    config: str | None = None
    steps: str = "?"
    validation: dict | None = None
    shadowed: bool = False
    error: str | None = None
    turn: float | None = None
    M: int | None = None
    decoder: str | None = None

    def as_dict(self) -> dict:
        """For JSON: ``total_steps`` an int where the provenance gives it (else None, and ``steps``
        says what is known), NaN figures (no such views in validation) as None."""
        val = None if self.validation is None else {k: None if isinstance(v, float) and v != v else v
                                                    for k, v in self.validation.items()}
        return {"object": self.object, "name": self.name, "s": self.s, "arch": self.arch, "config": self.config,
                "total_steps": int(self.steps) if self.steps.isdigit() else None, "steps": self.steps,
                "validation": val, "turn": self.turn, "M": self.M, "decoder": self.decoder, "path": str(self.path),
                "folder": str(self.folder.path), "source": self.folder.source, "shadowed": self.shadowed,
                "error": self.error}


def _finer_maps(meta: dict) -> int | None:
    """A model's heatmaps' side M from its metadata where it is not its input's N, else None."""
    try:
        M, N = int(meta["M"]), int(meta["N"])
    except (KeyError, ValueError):
        return None
    return M if M != N else None


def trained_turn(meta: dict) -> float | None:
    """How far a model's training turned its views (deg, ``train --turn``), from its ONNX metadata;
    None where it does not say or says it unreadably."""
    try:
        return float(meta["turn"])
    except (KeyError, ValueError):
        return None


def read_metadata(path: Path) -> dict:
    """A model file's ONNX metadata map, read with ONNX Runtime (no torch, no onnx)."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL   # only the metadata is read
    opts.log_severity_level = 3
    sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    return dict(sess.get_modelmeta().custom_metadata_map)


def list_models(dirs: Sequence[ModelDir | Path] | None = None, object_name: str | None = None) -> list[ModelInfo]:
    """The model files in ``dirs`` (default: ``search_path()``), for ``object_name`` or all, in search
    order, each with what its metadata says. A file that cannot be read is listed with its error."""
    from oovpipe.nn.provenance import steps_label

    seen: set[tuple[str, str]] = set()
    out = []
    for d in _as_dirs(dirs):
        if not d.path.is_dir():
            continue
        for path in sorted(d.path.glob(f"{object_name}_*.onnx" if object_name else "*.onnx")):
            if path.name.endswith(".part.onnx"):   # an export under way
                continue
            try:
                meta, error = read_metadata(path), None
            except Exception as e:   # a broken file is listed as broken, the others still are
                meta, error = {}, str(e).splitlines()[0][:120]
            obj = object_name or meta.get("object") or path.stem.split("_")[0]
            if not path.stem.startswith(obj + "_"):
                obj = path.stem.split("_")[0]
            name = path.stem.removeprefix(obj + "_")
            try:
                s = float(meta["s"])
            except (KeyError, ValueError):
                s = None
            try:
                val = json.loads(meta["validation"])
            except (KeyError, ValueError):
                val = None
            out.append(ModelInfo(path, d, obj, name, s, meta.get("arch"), meta.get("config"), steps_label(meta) if meta else "?",
                                 val, (obj, name) in seen, error, trained_turn(meta), _finer_maps(meta),
                                 meta.get("decoder") if meta.get("decoder") not in (None, "unet") else None))
            seen.add((obj, name))
    return out
