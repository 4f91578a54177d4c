"""Every shipped model says what budget made it (issue: equal-budget comparisons need it)."""

import re
from pathlib import Path

import onnxruntime as ort
import pytest

from oovpipe.nn.provenance import read, steps_label

ROOT = Path(__file__).resolve().parents[1]
MODELS = sorted((ROOT / "models").glob("*.onnx"))
RECIPES = set(re.findall(r"^([\w-]+)(?:\s[^:\n]*)?:", (ROOT / "justfile").read_text(), re.M))


@pytest.mark.parametrize("path", MODELS, ids=lambda p: p.stem)
def test_shipped_model_carries_its_provenance(path):
    meta = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).get_modelmeta().custom_metadata_map
    prov = read(meta)
    assert prov is not None, f"{path.name}: no provenance; run scripts/stamp_provenance.py or re-export with --recipe"
    runs = prov["history"]
    assert prov["runs"] == len(runs) >= 1 and prov["total_steps"] == sum(r["steps"] for r in runs)
    assert runs[-1]["steps"] == int(meta["steps"])         # the last run is the one that wrote the weights
    assert runs[-1]["s"] == float(meta["s"]) and runs[-1]["arch"] == meta["arch"]
    # a chain: each run starts from the checkpoint the one before wrote, or from the model exported
    # from it under its name (X.pt -> X.onnx, whose own history is those runs before)
    outs = [prev["out"].split(" ")[0] for prev in runs[:-1]]
    assert all(r["init_from"] in (out, Path(out).stem + ".onnx") for out, r in zip(outs, runs[1:]))
    assert runs[0]["init_from"] is None                     # it starts from scratch
    assert prov["recipe"] in RECIPES, f"{path.name}: recipe {prov['recipe']!r} is not in the justfile"
    assert steps_label(meta) == str(prov["total_steps"]) == meta["total_steps"]


def test_steps_label_of_a_model_without_provenance():
    assert steps_label({"steps": "1800"}) == "1800?" and steps_label({}) == "?"
    assert read({"provenance": "not json"}) is None
