"""Ctrl-C (SIGINT) and kill (SIGTERM) while a command works: the outputs written so far are valid
(``rerun rrd verify``, a finished MCAP, a checkpoint that resumes), no ``.part`` file is left,
and the command says what it did. Each test starts the console script, waits until it is at
work (its output file grows), sends the signal and checks what is left.

All but one are ``slow`` (each runs a real process for seconds, some train); ``test_synth_stopped``
stays in the fast suite as its end-to-end check of a signal."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import ROOT, rerun_verify, rrd_rows

from oovpipe.errors import exit_code
from oovpipe.geometry import Camera
from oovpipe.io.calibration import save_calibration
from oovpipe.io.mcap_source import McapSource

CHAIR = ROOT / "recordings" / "chair.mcap"   # 300 frames, 640x480


def _default_sigint() -> None:
    # a job started in the background (nohup, &, some CI runners) ignores SIGINT, and a Python
    # started so keeps ignoring it: give the command the default, as a terminal would
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(*args, cwd=None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "oovpipe", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=cwd, env={**os.environ, "COLUMNS": "200"},
                            preexec_fn=_default_sigint)


def stop_when(proc: subprocess.Popen, ready, sig: signal.Signals, timeout: float = 120) -> tuple[int, str, str]:
    """Wait until ``ready()`` (the command is at work), send ``sig``, return (exit code, stdout, stderr)."""
    t0 = time.monotonic()
    while not ready():
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"the command ended (code {proc.returncode}) before it was stopped:\n{out[-2000:]}\n{err[-2000:]}")
        if time.monotonic() - t0 > timeout:
            proc.kill()
            pytest.fail("the command did not start working in time")
        time.sleep(0.02)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    return proc.returncode, out, err


def size_over(path: Path, nbytes: int):
    return lambda: path.exists() and path.stat().st_size > nbytes


def at_work_for(path: Path, seconds: float):
    """Ready once ``path`` has existed for ``seconds`` (Rerun writes its file in batches: its size
    may stay small until the end)."""
    seen = []

    def ready():
        if not path.exists():
            return False
        seen.append(time.monotonic()) if not seen else None
        return time.monotonic() - seen[0] >= seconds
    return ready


def no_part_files(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if ".part" in p.name]


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_track_stopped(sig, tmp_path):
    rrd, est, js = tmp_path / "t.rrd", tmp_path / "est.mcap", tmp_path / "s.json"
    # 50,000 particles: a run that lasts well beyond the 4 s wait on a fast machine too
    proc = start("track", CHAIR, "--oracle", "--particles", "50000", "--rrd", rrd, "--out-mcap", est,
                 "--summary-json", js)
    code, out, err = stop_when(proc, at_work_for(tmp_path / "t.rrd.part", 4.0), sig)
    assert code == exit_code(sig.name), (code, out[-2000:], err[-2000:])
    assert "Traceback" not in err, err
    summary = json.loads(js.read_text())
    n = summary["all"]["frames"]
    assert 0 < n < 300 and summary["interrupted"] == sig.name
    assert f"stopped by {sig.name} after {n} of 300 frames" in out
    assert not no_part_files(tmp_path)
    v = rerun_verify(rrd)
    assert v.returncode == 0, v.stderr
    rows = rrd_rows(rrd)   # the signal may land between logging a frame and counting it
    assert n <= rows["/world/camera/image:EncodedImage"] <= n + 1 and n <= rows["/world/camera:Transform3D"] <= n + 1
    from mcap.reader import make_reader

    with open(est, "rb") as f:   # a finished file: the summary section is there
        reader = make_reader(f)
        stats = reader.get_summary().statistics
    assert n <= stats.message_count <= n + 1   # the signal may land between writing a pose and counting it


@pytest.mark.slow
def test_replay_stopped(tmp_path):
    rrd = tmp_path / "r.rrd"
    code, out, err = stop_when(start("replay", CHAIR, "--rrd", rrd), size_over(rrd, 300_000), signal.SIGTERM)
    assert code == 143, (code, out[-2000:], err[-2000:])
    assert "interrupted (SIGTERM)" in err and "Traceback" not in err
    line = next(ln for ln in out.splitlines() if ln.startswith("wrote"))
    n = int(line.split(": ")[1].split()[0])
    assert 0 < n < 300 and "of 300 frames (stopped)" in line
    v = rerun_verify(rrd)
    assert v.returncode == 0, v.stderr
    assert n <= rrd_rows(rrd)["/world/camera/image:EncodedImage"] <= n + 1
    assert not no_part_files(tmp_path)


@pytest.mark.slow
def test_record_images_stopped(tmp_path):
    """Ctrl-C is how a recording ends: exit 0, a finished MCAP of the frames so far."""
    d = tmp_path / "imgs"
    d.mkdir()
    noise = np.random.default_rng(0).integers(0, 256, (480, 640, 3), np.uint8)   # large JPEGs: the file grows fast
    cv2.imwrite(str(d / "0000.png"), noise)
    for i in range(1, 2000):
        os.link(d / "0000.png", d / f"{i:04d}.png")
    cal = tmp_path / "cal.yaml"
    save_calibration(Camera.from_fov(640, 480), cal)
    out = tmp_path / "r.mcap"
    proc = start("record", "--images", d, "--calib", cal, "--out", out)
    code, stdout, err = stop_when(proc, size_over(tmp_path / "r.mcap.part", 1_000_000), signal.SIGINT)
    assert code == 0, (code, stdout[-2000:], err[-2000:])
    line = next(ln for ln in stdout.splitlines() if ln.startswith("wrote"))
    n = int(line.split(": ")[1].split()[0])
    assert 0 < n < 2000 and line.endswith("(stopped)")
    assert len(list(McapSource(out))) == n
    assert not no_part_files(tmp_path)


def test_synth_stopped(tmp_path):
    out = tmp_path / "s.mcap"
    proc = start("synth", "chair", "--out", out, "--frames", "3000", "--width", "160", "--height", "120")
    code, stdout, err = stop_when(proc, size_over(tmp_path / "s.mcap.part", 50_000), signal.SIGTERM)
    assert code == 143, (code, stdout[-2000:], err[-2000:])
    line = next(ln for ln in stdout.splitlines() if ln.startswith("wrote"))
    n = int(line.split(": ")[1].split()[0])
    assert 0 < n < 3000 and "of 3000 frames (stopped)" in line
    src = McapSource(out)
    assert not src.truncated and len(src) == n and src.has_ground_truth
    assert not no_part_files(tmp_path)


@pytest.mark.slow
def test_compare_stopped(tiny_model, tmp_path):
    """Stopped while it computes poses: the caches it kept are whole and load."""
    from oovpipe.evaluate.views import ViewSet

    out = tmp_path / "cmp"
    # the particle stage: slow enough per view that the signal lands while poses are computed
    proc = start("compare", tiny_model, "--views", "350", "--out", out, "--threads", "1", "--tracker", "particle")
    code, stdout, err = stop_when(proc, lambda: any(".part" not in p.name for p in out.glob("views-*.npz")), signal.SIGINT)
    assert code == 130, (code, stdout[-2000:], err[-2000:])
    assert "Traceback" not in err and "stopped; kept in" in stdout
    assert not no_part_files(tmp_path)
    kept = sorted(out.glob("*.npz"))
    assert kept and all(p.name in stdout.replace("\n", "") for p in kept)
    assert len(ViewSet.load(next(out.glob("views-*.npz"))).images) == 350
    for p in kept:
        np.load(p)   # whole files
    assert not (out / "results.json").exists()


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_train_stopped_and_resumed(sig, tmp_path):
    pytest.importorskip("torch")
    from oovpipe.nn.train import load_checkpoint

    ckpt, pic = tmp_path / "c.pt", tmp_path / "batch.png"
    args = ["train", "chair", "--config", "tiny", "--steps", "2000", "--batch", "2", "--full-views", "10",
            "--val-every", "1000", "--threads", "1", "--out", ckpt]
    proc = start(*args, "--picture", pic, cwd=tmp_path)    # the picture is drawn at step 0: the loop runs
    code, out, err = stop_when(proc, lambda: pic.exists() and pic.stat().st_size > 0, sig)
    assert code == exit_code(sig.name), (code, out[-2000:], err[-2000:])
    step = load_checkpoint(ckpt)["step"]
    assert 0 < step < 1000    # saved on the way out, not at a validation
    assert f"stopped at step {step} of 2000: saved {ckpt}" in out.replace("\n", "")
    assert not no_part_files(tmp_path)
    r = subprocess.run([sys.executable, "-m", "oovpipe", *map(str, args), "--stop-at", str(step + 2)], cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert load_checkpoint(ckpt)["step"] == step + 2


@pytest.mark.slow
@pytest.mark.parametrize("workers", [None, 2], ids=["one-process", "two-workers"])
def test_fleet_stopped(workers, tmp_path):
    """Ctrl-C in a fleet: the recordings under way finish their files with the frames tracked,
    fleet.json says which are done, every .rrd left is valid, and the exit code is SIGINT's."""
    out = tmp_path / "out"
    recs = []
    for k in range(3):
        (tmp_path / f"r{k}").mkdir()
        recs.append(tmp_path / f"r{k}" / "chair.mcap")
        recs[-1].symlink_to(CHAIR)
    proc = start("track", *recs, "--oracle", "--particles", "20000", "--rrd", out, "--no-heatmaps",
                 *(["--workers", str(workers)] if workers else []))
    code, stdout, err = stop_when(proc, at_work_for(out / "chair-particle-oracle_s0.5-particles=20000.rrd.part", 4.0),
                                  signal.SIGINT)
    assert code == exit_code("SIGINT"), (code, stdout[-2000:], err[-2000:])
    assert "Traceback" not in err, err
    fleet = json.loads((out / "fleet.json").read_text())
    status = [r["status"] for r in fleet["recordings"]]
    assert fleet["interrupted"] == "SIGINT" and len(status) == 3 and "interrupted" in status, status
    assert "stopped by SIGINT" in stdout
    assert not no_part_files(tmp_path)
    for r in fleet["recordings"]:
        if r["rrd"]:
            assert r["summary"]["all"]["frames"] > 0
            v = rerun_verify(Path(r["rrd"]))
            assert v.returncode == 0, v.stderr
