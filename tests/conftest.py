import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from oovpipe.objects import load_object
from oovpipe.synth.sequence import synthesize

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def chair():
    return load_object("chair")


@pytest.fixture(scope="session")
def tiny_rec(tmp_path_factory) -> Path:
    """A 12-frame chair approach at 160x120, made by our own synth."""
    out = tmp_path_factory.mktemp("rec") / "tiny.mcap"
    synthesize(load_object("chair"), out, frames=12, seed=1, width=160, height=120)
    return out


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory) -> Path:
    """A tiny-config ReNet trained for 2 steps and exported: models/chair_s0.5.onnx in a temp dir."""
    pytest.importorskip("torch")
    from oovpipe.nn.export import export
    from oovpipe.nn.train import TrainConfig, train

    d = tmp_path_factory.mktemp("models")
    cfg = TrainConfig(config="tiny", steps=2, batch=2, full_views=10, val_views=4, val_every=2, threads=1)
    import os

    cwd = os.getcwd()
    os.chdir(d)  # the full-view cache goes under runs/cache here
    try:
        train(cfg, d / "chair_s0.5.pt", resume=False)
    finally:
        os.chdir(cwd)
    (d / "models").mkdir()
    export(d / "chair_s0.5.pt", d / "models" / "chair_s0.5.onnx")
    return d / "models" / "chair_s0.5.onnx"


@pytest.fixture(scope="session")
def tiny_checkpoint(tiny_model) -> Path:
    """The checkpoint ``tiny_model`` was exported from (2 steps)."""
    return tiny_model.parent.parent / "chair_s0.5.pt"


def about(path, fragment: str) -> str:
    """A ``pytest.raises(match=...)`` pattern for an error about ``path``: the message starts with
    the path and says ``fragment`` after it, so that a temporary path (which holds the test's name)
    cannot match by itself."""
    return rf"^{re.escape(str(path))}\b.*{re.escape(fragment)}"


def oovpipe(*args, cwd=None, timeout: float = 180) -> subprocess.CompletedProcess:
    """The console script as a user runs it: ``python -m oovpipe ARGS`` in a subprocess."""
    return subprocess.run([sys.executable, "-m", "oovpipe", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)


def assert_one_line(r: subprocess.CompletedProcess, *names) -> str:
    """Exit 2 and exactly one non-empty line on stderr, no traceback, naming each of ``names``."""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2, (r.returncode, r.stderr[-3000:])
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr[-3000:]
    for name in names:
        assert str(name) in lines[0], lines[0]
    return lines[0]


def rerun_run(*args: str) -> subprocess.CompletedProcess:
    exe = shutil.which("rerun") or str(Path(__import__("sys").executable).parent / "rerun")
    return subprocess.run([exe, *args], capture_output=True, text=True, timeout=120)


def rerun_verify(path: Path) -> subprocess.CompletedProcess:
    return rerun_run("rrd", "verify", str(path))


def rrd_rows(path: Path) -> dict[str, int]:
    """What an .rrd holds, by ``rerun rrd print``: rows per entity and archetype, summed over its
    chunks, e.g. ``{"/world/camera:Transform3D": 12, "/world/camera/image:EncodedImage": 12, ...}``."""
    import re
    from collections import Counter

    r = rerun_run("rrd", "print", str(path))
    assert r.returncode == 0, r.stderr
    rows: Counter = Counter()
    for m in re.finditer(r"^Chunk\(\S+\) with (\d+) rows \([^)]*\) - (\S+) - data columns: \[(\w+):", r.stdout, re.M):
        rows[f"{m[2]}:{m[3]}"] += int(m[1])
    return dict(rows)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()


@pytest.fixture(scope="session")
def tiny_chessboard_model(tmp_path_factory) -> Path:
    """A tiny-config chessboard ReNet trained for 2 steps and exported."""
    pytest.importorskip("torch")
    import os

    from oovpipe.nn.export import export
    from oovpipe.nn.train import TrainConfig, train

    d = tmp_path_factory.mktemp("chessboard_models")
    cfg = TrainConfig(object="chessboard", config="tiny", steps=2, batch=2, full_views=10, val_views=4, val_every=2,
                      threads=1)
    cwd = os.getcwd()
    os.chdir(d)
    try:
        train(cfg, d / "chessboard_s0.5.pt", resume=False)
    finally:
        os.chdir(cwd)
    export(d / "chessboard_s0.5.pt", d / "chessboard_s0.5.onnx")
    return d / "chessboard_s0.5.onnx"
