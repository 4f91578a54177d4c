"""evaluate-heatmaps and compare end to end on a handful of views with tiny models."""

import json
import shutil

import numpy as np
from typer.testing import CliRunner

from oovpipe.cli import app
from oovpipe.evaluate.views import ViewSet, bin_of, make_test_views
from oovpipe.objects import load_object

runner = CliRunner()


def test_views_are_stratified_seeded_and_reload(tmp_path):
    obj = load_object("chair")
    a = make_test_views(obj, 14, 64, seed=3)
    b = make_test_views(obj, 14, 64, seed=3)
    assert np.array_equal(a.images, b.images)
    counts = np.bincount(bin_of(a.visible)[bin_of(a.visible) >= 0], minlength=7)
    assert counts.sum() == 14 and counts.min() == counts.max() == 2  # the same number per bin
    a.save(tmp_path / "v.npz")
    c = ViewSet.load(tmp_path / "v.npz")
    assert np.array_equal(c.images, a.images) and np.allclose(c.R, a.R) and c.object == "chair"


def test_compare_end_to_end(tiny_model, tmp_path):
    models = tmp_path / "models"
    models.mkdir()
    shutil.copy(tiny_model, models / "chair_s0.5.onnx")
    shutil.copy(tiny_model, models / "chair_s0.5b.onnx")
    out = tmp_path / "cmp"
    import os

    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        r = runner.invoke(app, ["compare", "s0.5", "s0.5b", "--views", "14", "--out", str(out)])
    finally:
        os.chdir(cwd)
    assert r.exit_code == 0, r.output
    res = json.loads((out / "results.json").read_text())
    assert set(res["models"]) == {"s0.5", "s0.5b", "oracle_s0.5", "epnp-gt"}
    assert res["models"]["oracle_s0.5"]["s"] == 0.5
    assert res["views"] == 14 and len(res["bins"]) == 7
    oracle = res["models"]["oracle_s0.5"]["rows"]
    # the oracle through the optimiser recovers poses well at every visibility
    assert np.nanmedian([row["rot_deg"] for row in oracle]) < 3.0
    assert all(row["fail"] <= 0.5 for row in oracle)
    # the two copies of one model give identical rows (same views, same procedure)
    assert res["models"]["s0.5"]["rows"] == res["models"]["s0.5b"]["rows"]
    assert (out / "plot.png").stat().st_size > 10_000
    assert any(p.name.startswith("poses-s0.5-") for p in out.iterdir())  # per-model cache


def test_evaluate_heatmaps_command(tiny_model, tmp_path):
    j = tmp_path / "e.json"
    r = runner.invoke(app, ["evaluate-heatmaps", str(tiny_model), "--views", "14", "--json", str(j)])
    assert r.exit_code == 0, r.output
    res = json.loads(j.read_text())
    assert [row["bin"] for row in res["rows"]] == [">=0.8", "0.5-0.8", "0.3-0.5", "<0.3"]
    assert sum(row["views"] for row in res["rows"]) == 14


def test_evaluate_heatmaps_on_a_recording(tmp_path):
    """--recording: the shipped chair model on the first 40 frames of the shipped recording, all
    with most of the chair in view: its in-view peaks are good there, and so is the pose the heatmap
    cost holds from the truth; a screen model is refused."""
    from conftest import ROOT

    from oovpipe.io.mcap_sink import RecordingWriter
    from oovpipe.io.mcap_source import McapSource

    src = McapSource(ROOT / "recordings" / "chair.mcap", max_frames=40)
    short = tmp_path / "short.mcap"
    with RecordingWriter(short, {"object": src.object_name}) as w:
        for f in src:
            w.calibration(f.camera, f.timestamp)
            w.image(f.image, f.timestamp)
            w.pose(f.gt, f.timestamp)
    j = tmp_path / "r.json"
    r = runner.invoke(app, ["evaluate-heatmaps", str(ROOT / "models" / "chair_s0.5.onnx"), "--recording", str(short), "--json", str(j)])
    assert r.exit_code == 0, r.output
    res = json.loads(j.read_text())
    top = res["rows"][0]
    assert res["views"] == 40 and top["views"] == 40
    assert top["in_pck05"] > 0.8
    # minimising the cost of these good maps from the true pose stays near it: frames the network holds
    assert top["gt_optimum_tracked"] >= 0.9 and res["gt_optimum_tracked"] == top["gt_optimum_tracked"]
    r = runner.invoke(app, ["evaluate-heatmaps", str(ROOT / "models" / "screen_s0.5.onnx"), "--recording", str(short)])
    assert r.exit_code == 2 and "chair" in r.output
