"""A fleet of recordings (``track A B ...``, a folder, ``--workers N``, ``--ray``) and ``compare
--workers``: the same tables as one-by-one runs, a bad recording as its own row, the outputs valid."""

import json
import shutil
import sys

import pytest
from conftest import assert_one_line, oovpipe, rerun_verify

from oovpipe.objects import load_object
from oovpipe.synth.sequence import synthesize

ACCURACY = ("frames", "rot_median_deg", "rot_p95_deg", "trans_median_pct", "trans_p95_pct", "reproj_median_px",
            "reproj_p95_px", "tracked")


def _accuracy(summary: dict) -> dict:
    """A summary's figures that do not depend on the clock: overall and per visible bin."""
    return {"all": {k: summary["all"].get(k) for k in ACCURACY},
            "bins": [{k: b.get(k) for k in ("visible", *ACCURACY)} for b in summary["bins"]]}


@pytest.fixture(scope="module")
def fleet_dir(tiny_rec, tmp_path_factory):
    """Two folders of recordings: ``a/`` the tiny chair and an 8-frame chair of another seed,
    ``b/`` the tiny chair again (the same stem as in ``a/``) and a keyboard."""
    d = tmp_path_factory.mktemp("fleet")
    (d / "a").mkdir()
    (d / "b").mkdir()
    shutil.copy(tiny_rec, d / "a" / "tiny.mcap")
    shutil.copy(tiny_rec, d / "b" / "tiny.mcap")
    synthesize(load_object("chair"), d / "a" / "near.mcap", frames=8, seed=4, width=160, height=120)
    synthesize(load_object("keyboard"), d / "b" / "keyboard.mcap", frames=4, seed=0, width=160, height=120)
    return d


COMMON = ("--preset", "s0.5-alone", "--seed", "0", "--max-frames", "8")


def test_a_fleet_in_two_processes_gives_the_one_by_one_tables_and_a_row_per_bad_file(fleet_dir, tiny_model, tmp_path):
    models = tiny_model.parent
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap at all")
    missing = tmp_path / "gone.mcap"
    out = tmp_path / "out"
    recs = [fleet_dir / "a" / "tiny.mcap", fleet_dir / "a" / "near.mcap", bad, fleet_dir / "b" / "tiny.mcap", missing]
    r = oovpipe("track", *recs, *COMMON, "--models", models, "--rrd", out, "--workers", "2")
    assert r.returncode == 1, (r.stdout[-3000:], r.stderr[-3000:])
    assert "Traceback" not in r.stderr, r.stderr
    fleet = json.loads((out / "fleet.json").read_text())
    rows = {row["label"]: row for row in fleet["recordings"]}
    assert list(rows) == ["tiny", "near", "bad", "tiny-2", "gone"]   # the order given; a shared stem told apart
    assert (fleet["backend"], fleet["workers"]) == ("processes", 2)
    assert rows["bad"]["status"] == "error" and str(bad) in rows["bad"]["error"] and "MCAP" in rows["bad"]["error"]
    assert rows["gone"]["status"] == "error" and str(missing) in rows["gone"]["error"]
    for label in ("tiny", "near", "tiny-2"):
        row = rows[label]
        assert row["status"] == "done", row
        rrd = out / f"{label}-particle-s0.5.rrd"
        assert row["rrd"] == str(rrd) and (out / f"{label}-particle-s0.5.json").is_file()
        v = rerun_verify(rrd)
        assert v.returncode == 0, v.stderr
        # the same recording tracked alone, in this process, at the same seed
        rec = {"tiny": recs[0], "near": recs[1], "tiny-2": recs[3]}[label]
        alone = oovpipe("track", rec, *COMMON, "--models", models, "--no-log", "--summary-json", tmp_path / "alone.json")
        assert alone.returncode == 0, alone.stderr
        assert _accuracy(row["summary"]) == _accuracy(json.loads((tmp_path / "alone.json").read_text()))
    assert fleet["pooled"]["all"]["frames"] == 8 + 8 + 8
    for line in ("tiny", "near", "tiny-2", "pooled"):
        assert line in r.stdout
    assert f"bad: {bad}" in r.stdout.replace("\n", "")


def test_a_folder_in_one_process_and_a_recording_of_another_object(fleet_dir, tiny_model, tmp_path):
    r = oovpipe("track", fleet_dir / "b", *COMMON, "--models", tiny_model.parent, "--object", "chair", "--no-log",
                "--summary-json", tmp_path / "fleet.json", cwd=tmp_path)
    assert r.returncode == 1, (r.stdout[-3000:], r.stderr[-3000:])
    fleet = json.loads((tmp_path / "fleet.json").read_text())
    assert (tmp_path / "runs" / "fleet.json").is_file()     # beside the (default) outputs as well
    rows = {row["label"]: row for row in fleet["recordings"]}
    assert fleet["backend"] == "one process" and list(rows) == ["keyboard", "tiny"]   # a folder: in name order
    assert rows["keyboard"]["status"] == "error" and "'keyboard', not --object 'chair'" in rows["keyboard"]["error"]
    assert rows["tiny"]["status"] == "done" and rows["tiny"]["summary"]["all"]["frames"] == 8


@pytest.mark.parametrize("args, names", [
    (("--workers", "0"), ("--workers 0",)),
    (("--workers", "1000"), ("--workers 1000",)),
    (("--ray-address", "127.0.0.1:1"), ("--ray-address 127.0.0.1:1", "ray start --head")),
    (("--ray-address", "nohost"), ("--ray-address nohost", "HOST:PORT")),
])
def test_bad_fleet_settings_are_one_line_before_any_work(args, names, tiny_rec, tmp_path):
    r = oovpipe("track", tiny_rec, "--rrd", tmp_path / "out", *args)
    assert_one_line(r, *names)
    assert not (tmp_path / "out").exists()


def test_ray_missing_says_what_to_install(tiny_rec, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)     # import ray raises ImportError
    r = oovpipe("track", tiny_rec, tiny_rec, "--ray", "--rrd", tmp_path / "out")
    assert_one_line(r, "pip install 'oovpipe[ray]'")


def test_an_rrd_file_name_for_several_recordings_is_refused(tiny_rec, tmp_path):
    r = oovpipe("track", tiny_rec, tiny_rec, "--rrd", tmp_path / "one.rrd")
    assert_one_line(r, "--rrd", "names a folder")


def test_compare_sharded_over_two_processes_gives_the_same_table(tiny_model, tmp_path):
    args = ("compare", "s0.5", "--views", "35", "--models", tiny_model.parent, "--polish")
    one = oovpipe(*args, "--out", tmp_path / "one")
    two = oovpipe(*args, "--out", tmp_path / "two", "--workers", "2")
    assert one.returncode == 0 and two.returncode == 0, (one.stderr[-2000:], two.stderr[-2000:])
    a, b = (json.loads((tmp_path / d / "results.json").read_text())["models"] for d in ("one", "two"))
    assert list(a) == list(b) and len(a) >= 3
    for name in a:
        assert json.dumps(a[name]["rows"]) == json.dumps(b[name]["rows"]), name   # NaN for NaN too
    # the sharded run's caches are the one process's: a run over them computes nothing again
    again = oovpipe(*args, "--out", tmp_path / "two")
    assert again.returncode == 0
    assert json.loads((tmp_path / "two" / "results.json").read_text())["models"]["s0.5"]["rows"] == b["s0.5"]["rows"]


@pytest.mark.slow
def test_a_fleet_on_a_local_ray_gives_the_one_process_tables(fleet_dir, tiny_model, tmp_path):
    pytest.importorskip("ray", reason="the dev extra installs ray")
    models = tiny_model.parent
    recs = [fleet_dir / "a" / "tiny.mcap", fleet_dir / "a" / "near.mcap", tmp_path / "gone.mcap"]
    tables = {}
    for how, extra in (("one", ()), ("ray", ("--ray", "--workers", "2"))):
        r = oovpipe("track", *recs, *COMMON, "--models", models, "--no-log", "--rrd", tmp_path / how, *extra)
        assert r.returncode == 1, (r.stdout[-3000:], r.stderr[-3000:])
        fleet = json.loads((tmp_path / how / "fleet.json").read_text())
        tables[how] = [(row["label"], row["status"], row["summary"] and _accuracy(row["summary"]))
                       for row in fleet["recordings"]]
        if how == "ray":
            assert (fleet["backend"], fleet["workers"]) == ("ray", 2)
    assert tables["ray"] == tables["one"]
    assert [t[1] for t in tables["one"]] == ["done", "done", "error"]


def test_a_quoted_glob_and_an_empty_folder(fleet_dir, tiny_model, tmp_path):
    r = oovpipe("track", str(fleet_dir / "a" / "*.mcap"), *COMMON, "--models", tiny_model.parent, "--no-log",
                "--rrd", tmp_path / "out")
    assert r.returncode == 0, (r.stdout[-2000:], r.stderr[-2000:])
    rows = json.loads((tmp_path / "out" / "fleet.json").read_text())["recordings"]
    assert [row["label"] for row in rows] == ["near", "tiny"] and all(row["status"] == "done" for row in rows)
    (tmp_path / "empty").mkdir()
    assert_one_line(oovpipe("track", tmp_path / "empty"), str(tmp_path / "empty"), "without .mcap")
    assert_one_line(oovpipe("track", str(tmp_path / "none-*.mcap")), "no recording matches")
