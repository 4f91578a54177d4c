"""A network's maps averaged over quarter turns of its input (``OnnxHeatmapper(turns=)``,
``[tracking] turns``, ``compare --turns``)."""

import json
import logging

import numpy as np
import pytest
from conftest import ROOT, assert_one_line, oovpipe

from oovpipe.errors import UserError
from oovpipe.heatmaps.onnx import OnnxHeatmapper

SHIPPED = ROOT / "models" / "chair_s0.5.onnx"


def _inputs(seed: int = 0) -> np.ndarray:
    """Two 128 px inputs with content off their centre (a network is far from turn-invariant on them)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.2, 0.4, (2, 3, 128, 128)).astype(np.float32)
    x[:, :, 20:60, 70:120] = rng.uniform(0.6, 1.0, (2, 3, 40, 50))
    return x


def test_four_turns_make_the_maps_turn_with_the_input():
    """With every quarter turn averaged, a turned input's maps are the input's maps turned, as
    eq. 2 (a scaling about the input's centre) says a point's label turns; one run alone is not."""
    x = _inputs()
    turned = np.ascontiguousarray(np.rot90(x, 1, axes=(2, 3)))
    plain = OnnxHeatmapper(SHIPPED, threads=1)
    four = OnnxHeatmapper(SHIPPED, threads=1, turns=4)
    want = np.rot90(four.run(x), 1, axes=(2, 3))
    assert np.abs(four.run(turned) - want).max() < 1e-4 * max(1.0, np.abs(want).max())
    alone = np.abs(plain.run(turned) - np.rot90(plain.run(x), 1, axes=(2, 3))).max()
    assert alone > 0.05   # the network alone: the check above is the averaging's


def test_two_turns_are_the_mean_of_the_input_and_its_half_turn():
    x = _inputs(1)
    plain = OnnxHeatmapper(SHIPPED, threads=1)
    half = plain.run(np.ascontiguousarray(np.rot90(x, 2, axes=(2, 3))))
    want = (plain.run(x) + np.rot90(half, 2, axes=(2, 3))) / 2
    got = OnnxHeatmapper(SHIPPED, threads=1, turns=2).run(x)
    assert got.shape == want.shape and got.dtype == np.float32
    assert np.abs(got - want).max() < 1e-5


def test_other_turns_are_refused_and_a_network_trained_without_them_is_warned_of(caplog):
    with pytest.raises(UserError, match="turns 3"):
        OnnxHeatmapper(SHIPPED, threads=1, turns=3)
    with caplog.at_level(logging.WARNING, logger="oovpipe.heatmaps.onnx"):
        OnnxHeatmapper(SHIPPED, threads=1, turns=4)
    assert "chair_s0.5.onnx" in caplog.text and "turned" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="oovpipe.heatmaps.onnx"):
        OnnxHeatmapper(SHIPPED, threads=1)
    assert caplog.text == ""


def test_export_records_how_far_the_training_views_were_turned(tiny_model, caplog):
    """The recorded turn is read back: a network trained turned by less than 90 deg is warned of by it."""
    from oovpipe.nn.train import TURN_DEG

    assert float(OnnxHeatmapper(tiny_model, threads=1).metadata["turn"]) == TURN_DEG
    with caplog.at_level(logging.WARNING, logger="oovpipe.heatmaps.onnx"):
        OnnxHeatmapper(tiny_model, threads=1, turns=2)
    assert f"turned by up to {TURN_DEG:g} deg" in caplog.text


def test_the_tracker_setting_reaches_the_main_network(tiny_model):
    from oovpipe.tracking import Tracker

    t = Tracker("chair", settings={"turns": 2, "in_view_model": "none"}, models=tiny_model.parent)
    assert t.heatmapper.main.turns == 2
    with pytest.raises(UserError, match="turns 5"):
        Tracker("chair", settings={"turns": 5}, models=tiny_model.parent)


def test_compare_turns_keeps_its_rows_apart(tiny_model, tmp_path):
    """``compare --turns 4``: the model's poses in their own cache beside the plain ones (which are
    not recomputed), the row marked in results.json; a turns count other than 1, 2, 4: one line."""
    out = tmp_path / "cmp"
    args = ["compare", "s0.5", "--views", "7", "--no-references", "--threads", "1", "--out", out,
            "--models", tiny_model.parent]
    assert oovpipe(*args).returncode == 0
    plain = out / "poses-s0.5-optimise.npz"
    stamp = plain.stat().st_mtime_ns
    r = oovpipe(*args, "--turns", "4")
    assert r.returncode == 0, r.stderr
    assert plain.stat().st_mtime_ns == stamp
    a, b = np.load(plain), np.load(out / "poses-s0.5-optimise-turns4.npz")
    assert not (np.allclose(a["R"], b["R"]) and np.allclose(a["t"], b["t"]))
    res = json.loads((out / "results.json").read_text())
    assert res["models"]["s0.5"]["turns"] == 4 and res["config"]["turns"] == 4
    assert "(turns 4)" in r.stdout
    assert_one_line(oovpipe(*args, "--turns", "3"), "turns 3")


def test_a_symmetric_objects_turned_maps_come_back_twin_for_twin():
    """The shipped board's network labels a view by its picture's left and right, so a view's half
    turn comes back with every keypoint's map on its twin: aligned, the mean keeps the maps' peaks
    (unaligned, each map would hold half its blob at the twin's place)."""
    from oovpipe.evaluate.views import make_test_views
    from oovpipe.heatmaps.onnx import align_twins, images_to_input
    from oovpipe.objects import load_object

    obj = load_object("chessboard")
    tv = make_test_views(obj, 14, 128, 0)
    x = images_to_input(tv.images[np.where(tv.visible >= 0.8)[0][:4]])
    path = ROOT / "models" / "chessboard_s0.5.onnx"

    def peaks(turns, symmetry=None):
        m = OnnxHeatmapper(path, threads=1, turns=turns, symmetry=symmetry).run(x)
        return m.reshape(len(m), m.shape[1], -1).max(-1).mean(1)

    plain, aligned, mixed = peaks(1), peaks(2, obj.symmetry), peaks(2)
    assert (aligned > 0.85 * plain).all() and (mixed < 0.7 * plain).all(), (plain, aligned, mixed)
    m = np.random.default_rng(0).random((2, 9, 8, 8)).astype(np.float32)
    assert align_twins(m, m, None) is m and np.array_equal(align_twins(m[:, list(obj.symmetry)], m, obj.symmetry), m)
