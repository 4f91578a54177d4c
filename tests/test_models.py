"""Where model names resolve: --models DIR, then OOVPIPE_MODELS, then the shipped models (found
from the package, whatever the working directory), and ``oovpipe models`` listing them."""

import json
import os
import shutil
import tomllib

import pytest
from conftest import ROOT
from typer.testing import CliRunner

from oovpipe.cli import app
from oovpipe.errors import UserError
from oovpipe.models import ENV_VAR, ModelDir, resolve_model, search_path, shipped_models_dir

runner = CliRunner()


@pytest.fixture
def elsewhere(tmp_path, monkeypatch):
    """An empty working directory (no models/ in it) and no OOVPIPE_MODELS."""
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    monkeypatch.delenv(ENV_VAR, raising=False)
    return cwd


@pytest.fixture
def mine(tiny_model, tmp_path) -> tuple:
    """Two folders of a user's own: a/ with chair_tiny.onnx, chair_s0.5.onnx and chair_other.onnx, b/ with
    chair_other.onnx (all the tiny 2-step model)."""
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    shutil.copy(tiny_model, a / "chair_tiny.onnx")
    shutil.copy(tiny_model, a / "chair_s0.5.onnx")
    shutil.copy(tiny_model, a / "chair_other.onnx")
    shutil.copy(tiny_model, b / "chair_other.onnx")
    return a, b


def test_the_shipped_models_are_found_from_any_directory(elsewhere):
    shipped = shipped_models_dir()
    assert shipped is not None and shipped.resolve() == (ROOT / "models").resolve()   # the checkout's models/
    assert search_path() == (ModelDir(shipped, "shipped"),)
    assert resolve_model("s0.5", "chair") == shipped / "chair_s0.5.onnx"
    from oovpipe.heatmaps.switching import HeatmapperChoice
    from oovpipe.objects import load_object

    assert HeatmapperChoice().resolve(load_object("chair")) == ("s0.5", "s1", False)   # the preset's s1 is there


def test_models_dirs_then_the_environment_then_the_shipped(elsewhere, mine, monkeypatch, tmp_path):
    a, b = mine
    shipped = shipped_models_dir()
    assert resolve_model("s0.5", "chair", search_path([a])) == a / "chair_s0.5.onnx"      # --models before shipped
    assert resolve_model("s1", "chair", search_path([a])) == shipped / "chair_s1.onnx"    # the rest still shipped
    monkeypatch.setenv(ENV_VAR, os.pathsep.join([str(b), str(a)]))
    assert [d.source for d in search_path()] == [ENV_VAR, ENV_VAR, "shipped"]
    assert resolve_model("other", "chair") == b / "chair_other.onnx"
    assert resolve_model("s0.5", "chair") == a / "chair_s0.5.onnx"                       # the environment before shipped
    monkeypatch.setenv(ENV_VAR, str(b))
    assert resolve_model("other", "chair", search_path([a])) == a / "chair_other.onnx"  # --models before the environment
    assert resolve_model(str(b / "chair_other.onnx"), "chair") == b / "chair_other.onnx"   # a path is a path
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "nope"))
    with pytest.raises(UserError, match=rf"^{tmp_path / 'nope'}: no such models folder \(from {ENV_VAR}\)"):
        search_path()


def test_track_takes_a_model_by_name_from_models_or_the_environment(elsewhere, mine, tiny_rec, monkeypatch):
    a, _ = mine
    args = ["track", str(tiny_rec), "--model", "tiny", "--in-view-model", "none", "--no-log", "--max-frames", "2",
            "--particles", "50"]
    r = runner.invoke(app, [*args, "--models", str(a)])
    assert r.exit_code == 0, r.output
    assert "(particle, tiny)" in r.output
    monkeypatch.setenv(ENV_VAR, str(a))
    r = runner.invoke(app, args)
    assert r.exit_code == 0 and "(particle, tiny)" in r.output, r.output


def test_an_unknown_name_lists_the_models_of_every_folder(elsewhere, mine, tiny_rec, monkeypatch):
    a, b = mine
    monkeypatch.setenv(ENV_VAR, str(b))
    r = runner.invoke(app, ["track", str(tiny_rec), "--model", "s7", "--no-log", "--models", str(a)])
    assert r.exit_code == 2, r.output
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and line.startswith("error: model 's7': chair_s7.onnx not found in "), line
    assert f"{a} (--models)" in line and f"{b} ({ENV_VAR})" in line and "(shipped)" in line
    have = line.split("models for chair: ")[1].split(" (train")[0].split(", ")
    assert {"tiny", "other", "s0.5", "s1", "hourglass_s0.5"} <= set(have)   # a's, b's and the shipped ones


def test_models_command_lists_each_model_with_its_s_and_steps(elsewhere, mine):
    a, _ = mine
    r = runner.invoke(app, ["models", "chair", "--models", str(a)])
    assert r.exit_code == 0, r.output
    assert f"{a} (--models)" in r.output and "(shipped)" in r.output
    rows = [[c.strip() for c in ln.split("│")[1:-1]] for ln in r.output.splitlines() if ln.startswith("│")]
    tiny = next(row for row in rows if row[1] == "tiny")
    assert tiny[:7] == ["chair", "tiny", "0.5", "renet", "tiny", "2", "30"]   # object, name, s, arch, config, steps, turn
    assert "s0.5 (shadowed)" in r.output                                  # the shipped s0.5: a's comes first
    r = runner.invoke(app, ["models", "--json", "--models", str(a)])
    assert r.exit_code == 0, r.output
    listed = json.loads(r.output)
    tiny = next(m for m in listed if m["name"] == "tiny")
    assert (tiny["object"], tiny["s"], tiny["total_steps"], tiny["source"], tiny["turn"]) == ("chair", 0.5, 2, "--models", 30.0)
    assert tiny["M"] is None and tiny["decoder"] is None                 # maps of its input's side, its own decoder
    assert set(tiny["validation"]) == {"val_in_pck05_vis>=0.8", "val_in_pck05", "val_out_pck10_vis<0.5"}
    shipped = {(m["object"], m["name"]) for m in listed if m["source"] == "shipped"}
    assert {("chair", "s0.5"), ("screen", "s1"), ("keyboard", "s0.5")} <= shipped   # all objects without OBJECT
    assert all(m["total_steps"] > 0 for m in listed if m["source"] == "shipped")


def test_the_wheel_carries_every_package_and_the_models_folder():
    """pyproject.toml lists the packages (package-dir maps models/ into the wheel): a new one must be listed."""
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    on_disk = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "oovpipe").rglob("__init__.py")}
    assert on_disk <= set(conf["packages"]), on_disk - set(conf["packages"])
    assert conf["package-dir"] == {"oovpipe.shipped_models": "models"}
    assert "*.onnx" in conf["package-data"]["oovpipe.shipped_models"]
