"""Where a model came from: every training run that made it (steps, wall time, the checkpoint it
started from and that file's hash), kept in the checkpoint and written into the ONNX metadata."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from oovpipe.io.files import whole


def file_sha256(path: str | Path, digits: int = 16) -> str:
    """The first ``digits`` hex digits of a file's SHA-256 (16: enough to tell two weights files
    apart; 64: the whole digest)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:digits]


def run_record(train_config: dict, steps: int, wall_s: float | None, out: str | Path, precision: str | None = None,
               init_sha256: str | None = None) -> dict:
    """One training run: what it trained, how long (None: not known), and from what."""
    c = train_config
    return {"out": Path(out).name, "object": Path(str(c.get("object", "?"))).stem, "arch": c.get("arch"),
            "s": c.get("s"), "data": c.get("data"), "steps": int(steps),
            "wall_s": None if wall_s is None else round(float(wall_s), 1),
            "lr": c.get("lr"), "threads": c.get("threads"), "precision": precision or c.get("precision"),
            "init_from": Path(c["init_from"]).name if c.get("init_from") else None, "init_sha256": init_sha256}


def runs_of(ckpt: dict, path: str | Path = "checkpoint") -> list[dict]:
    """The training runs behind a checkpoint, first to last. A checkpoint written before
    provenance was kept gives one run rebuilt from its step count, time and config."""
    runs = ckpt.get("provenance")
    if runs:
        return list(runs)
    hist = ckpt.get("history") or [{}]
    return [run_record(ckpt.get("train_config") or {}, ckpt.get("step", 0), ckpt.get("elapsed_s", 0.0), path,
                       hist[-1].get("precision"))]


def summary(runs: list[dict], recipe: str | None = None) -> dict:
    """What the ONNX metadata says: the total steps and wall time over all runs, the first run's
    starting point, the justfile recipe that makes the file, and the runs themselves."""
    return {"total_steps": int(sum(r["steps"] for r in runs)), "wall_s": round(sum(r["wall_s"] or 0 for r in runs), 1),
            "runs": len(runs), "init_from": runs[-1]["init_from"] if runs else None,
            "init_sha256": runs[-1]["init_sha256"] if runs else None, "recipe": recipe, "history": runs}


def read(meta: dict) -> dict | None:
    """The provenance in a model's metadata map, or None (a file exported before it was kept)."""
    try:
        p = json.loads(meta["provenance"])
    except (KeyError, TypeError, ValueError):
        return None
    return p if isinstance(p, dict) else None


def steps_label(meta: dict) -> str:
    """A table's budget column: the total steps over all runs ('22000'), or the last run's with a '?'."""
    p = read(meta)
    if p is not None:
        return str(p["total_steps"])
    return f"{meta['steps']}?" if "steps" in meta else "?"


def stamp(onnx_path: str | Path, prov: dict) -> None:
    """Write ``prov`` into an existing ONNX file's metadata (``provenance`` and ``total_steps``),
    the other keys and the weights untouched. Needs the ``onnx`` package (the train extra)."""
    import onnx

    m = onnx.load(str(onnx_path))
    keep = [(p.key, p.value) for p in m.metadata_props if p.key not in ("provenance", "total_steps")]
    del m.metadata_props[:]
    for k, v in [*keep, ("total_steps", str(prov["total_steps"])), ("provenance", json.dumps(prov))]:
        p = m.metadata_props.add()
        p.key, p.value = k, v
    onnx.checker.check_model(m)
    with whole(Path(onnx_path)) as tmp:
        onnx.save(m, str(tmp))
