"""evaluate-heatmaps and compare end to end on a handful of views with tiny models."""

import json
import shutil

import cv2
import numpy as np
from typer.testing import CliRunner

from oovpipe.cli import app
from oovpipe.evaluate.bins import PAPER
from oovpipe.evaluate.views import ViewSet, make_test_views
from oovpipe.objects import load_object

runner = CliRunner()


def test_views_are_stratified_seeded_and_reload(tmp_path):
    obj = load_object("chair")
    a = make_test_views(obj, 14, 64, seed=3)
    b = make_test_views(obj, 14, 64, seed=3)
    assert np.array_equal(a.images, b.images)
    counts = np.bincount(PAPER.of(a.visible)[PAPER.of(a.visible) >= 0], minlength=7)
    assert counts.sum() == 14 and counts.min() == counts.max() == 2  # the same number per bin
    a.save(tmp_path / "v.npz")
    c = ViewSet.load(tmp_path / "v.npz")
    assert np.array_equal(c.images, a.images) and np.allclose(c.R, a.R) and c.object == "chair"


def test_compare_end_to_end(tiny_model, tmp_path, monkeypatch):
    """28 views, 4 in each of the 7 visibility bins: each model's rows are those bins with their
    views, the references behave as they must per bin, and the plot draws every model's rows."""
    import matplotlib.figure

    models = tmp_path / "models"
    models.mkdir()
    shutil.copy(tiny_model, models / "chair_s0.5.onnx")
    shutil.copy(tiny_model, models / "chair_s0.5b.onnx")
    out = tmp_path / "cmp"
    drawn = []
    save = matplotlib.figure.Figure.savefig

    def keep(fig, *args, **kw):
        drawn.append((fig, kw.get("dpi") or fig.dpi))
        return save(fig, *args, **kw)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    r = runner.invoke(app, ["compare", "s0.5", "s0.5b", "--views", "28", "--out", str(out), "--models", str(models)])
    assert r.exit_code == 0, r.output
    res = json.loads((out / "results.json").read_text())
    assert set(res["models"]) == {"s0.5", "s0.5b", "oracle_s0.5", "epnp-gt"}
    assert res["models"]["oracle_s0.5"]["s"] == 0.5
    assert res["views"] == 28 and res["bins"] == ["0.3-0.4", "0.4-0.5", "0.5-0.6", "0.6-0.7", "0.7-0.8", "0.8-0.9", "0.9-1.0"]
    for m in res["models"].values():
        assert [row["visible"] for row in m["rows"]] == res["bins"] and [row["views"] for row in m["rows"]] == [4] * 7
    oracle = res["models"]["oracle_s0.5"]["rows"]
    # the oracle through the optimiser recovers poses in every bin (measured: 4 of 4, < 0.1 deg)
    assert all(row["success"] >= 0.75 and row["fail"] == 0 and row["rot_deg"] < 1.0 for row in oracle), oracle
    # EPnP on the true points in view fails where few are in view (measured: 3 of 4 in 0.3-0.4), never
    # in the top three bins: the rows are in the bins their views' visibility gives
    epnp = res["models"]["epnp-gt"]["rows"]
    assert epnp[0]["fail"] >= 0.5 and all(row["fail"] == 0 for row in epnp[-3:]), epnp
    # the two copies of one model give identical rows (same views, same procedure)
    assert res["models"]["s0.5"]["rows"] == res["models"]["s0.5b"]["rows"]
    assert any(p.name.startswith("poses-s0.5-") for p in out.iterdir())  # per-model cache
    # the plot: a panel per error, a line per model through its rows at the bins' centres (values
    # below a panel's floor drawn on it), saved as plot.png
    ((fig, dpi),) = drawn
    assert cv2.imread(str(out / "plot.png")).shape[:2] == tuple(round(v * dpi) for v in fig.get_size_inches()[::-1])
    centres = [float(b.split("-")[0]) + 0.05 for b in res["bins"]]
    keys = ("reproj_px", "trans_pct", "rot_deg")
    for ax, key, word in zip(fig.axes, keys, ("reprojection", "translation", "rotation"), strict=True):
        assert word in ax.get_title()
        lines = {ln.get_label(): ln for ln in ax.get_lines()}
        assert set(lines) == set(res["models"]), key
        for name, m in res["models"].items():
            x, y = (np.asarray(v, float) for v in lines[name].get_data())
            want = np.array([row[key] for row in m["rows"]], float)
            assert np.allclose(x, centres)
            floor = np.nanmin(y)
            assert all(np.isnan(w) and np.isnan(g) or np.isclose(g, w) or (w < g and np.isclose(g, floor))
                       for g, w in zip(y, want)), (key, name, y, want)


def test_evaluate_heatmaps_command(tiny_model, tmp_path):
    j = tmp_path / "e.json"
    r = runner.invoke(app, ["evaluate-heatmaps", str(tiny_model), "--views", "14", "--json", str(j)])
    assert r.exit_code == 0, r.output
    res = json.loads(j.read_text())
    assert [row["bin"] for row in res["rows"]] == ["0.8-1.0", "0.6-0.8", "0.4-0.6", "0.2-0.4", "0.0-0.2"]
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


def test_track_compare_and_evaluate_heatmaps_share_the_tracker_heatmapper(tiny_model, tiny_rec, tmp_path, monkeypatch):
    """The three commands get their heatmaps from the one composed heatmapper the tracker uses
    (``SwitchingHeatmapper``): its calls are counted while each command runs, per command."""
    from oovpipe.heatmaps.switching import SwitchingHeatmapper

    calls = []
    frame_call, views_call = SwitchingHeatmapper.__call__, SwitchingHeatmapper.run_views

    def on_frame(self, frame, prior=None):
        calls.append(("frame", self.label))
        return frame_call(self, frame, prior)

    def on_views(self, images):
        calls.append(("views", len(images)))
        return views_call(self, images)

    monkeypatch.setattr(SwitchingHeatmapper, "__call__", on_frame)
    monkeypatch.setattr(SwitchingHeatmapper, "run_views", on_views)
    monkeypatch.chdir(tmp_path)
    only_tiny = tmp_path / "models"   # chair_s0.5.onnx is the tiny one, and no chair_s1 there
    only_tiny.mkdir()
    shutil.copy(tiny_model, only_tiny / "chair_s0.5.onnx")
    seen = {}
    for name, args in (("track", ["track", str(tiny_rec), "--no-log", "--particles", "100", "--in-view-model", "none"]),
                       ("evaluate-heatmaps", ["evaluate-heatmaps", "s0.5", "--recording", str(tiny_rec)]),
                       ("compare", ["compare", "s0.5", "--views", "7", "--no-references", "--out", str(tmp_path / "c")])):
        calls.clear()
        r = runner.invoke(app, [*args, "--models", str(only_tiny)])
        assert r.exit_code == 0, (name, r.output)
        seen[name] = list(calls)
    assert [k for k, _ in seen["track"]] == ["frame"] * 12 and seen["track"][0][1] == "s0.5"
    assert [k for k, _ in seen["evaluate-heatmaps"]] == ["frame"] * 12
    assert seen["compare"] and all(k == "views" for k, _ in seen["compare"]) and sum(n for _, n in seen["compare"]) == 7


def test_a_polished_row_polishes_the_plain_rows_poses(monkeypatch):
    """``compare --polish``: a model's ``+corners`` row is its own row's poses, each polished on
    the corners in its view (the network and the stage do not run again); views without a pose
    stay without one, and the row's times are the plain row's with the polish's added."""
    from types import SimpleNamespace

    from oovpipe.evaluate import compare
    from oovpipe.geometry import Camera, Pose

    seen = []

    def polish(image, camera, obj, pose, A):
        seen.append((image[0, 0, 0], pose.t.copy()))
        return Pose(pose.R, pose.t + 1.0), 9

    monkeypatch.setattr(compare, "corner_polish", polish)
    V = 3
    tv = SimpleNamespace(images=np.arange(V, dtype=np.uint8)[:, None, None, None] * np.ones((1, 4, 4, 3), np.uint8),
                         A=np.tile(np.eye(2, 3), (V, 1, 1)), photos=None, camera=Camera(np.eye(3), 4, 4))
    plain = {"R": np.tile(np.eye(3), (V, 1, 1)), "t": np.arange(3 * V, dtype=float).reshape(V, 3),
             "ok": np.array([True, False, True]), "prior": np.array([False, False, True]), "ms_net": 2.0, "ms_stage": 5.0}
    got = compare._polished(plain, tv, load_object("chessboard"), 4)
    assert [int(i) for i, _ in seen] == [0, 2] and np.allclose(seen[1][1], plain["t"][2])
    assert np.allclose(got["t"][[0, 2]], plain["t"][[0, 2]] + 1.0) and np.allclose(got["t"][1], plain["t"][1])
    assert list(got["ok"]) == [True, False, True] and list(got["prior"]) == [False, False, True]
    assert got["ms_net"] == 2.0 and got["ms_stage"] >= 5.0
    assert plain["t"][0, 0] == 0.0   # the plain row's own poses are left as they were
