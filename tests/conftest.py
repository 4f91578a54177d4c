import contextlib
import logging
import os
import re
import shutil
import subprocess
import sys
import traceback
import warnings
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest
from hypothesis import settings

from oovpipe.objects import load_object
from oovpipe.synth.sequence import synthesize

ROOT = Path(__file__).resolve().parents[1]
REQUIRE_TORCH = os.environ.get("OOVPIPE_REQUIRE_TORCH", "") not in ("", "0")

# no per-example deadline: a test's verdict never rests on a timing (a loaded machine runs an example slowly)
settings.register_profile("oovpipe", deadline=None)
settings.load_profile("oovpipe")
_torch_skips: list[str] = []


def pytest_configure(config):
    """``OOVPIPE_REQUIRE_TORCH=1`` (CI): a torch that does not import stops the run at once, and a
    test or module skipped for want of torch fails it (``pytest.importorskip("torch")`` would
    otherwise turn some 50 tests into quiet skips)."""
    if REQUIRE_TORCH:
        try:
            import torch  # noqa: F401
        except Exception as e:  # noqa: BLE001 - whatever breaks the import, CI must say so
            raise pytest.UsageError(f"OOVPIPE_REQUIRE_TORCH is set but torch does not import: {e!r}") from None


def _note_torch_skip(report) -> None:
    if REQUIRE_TORCH and report.skipped and "torch" in str(report.longrepr):
        _torch_skips.append(report.nodeid)


def pytest_runtest_logreport(report):
    _note_torch_skip(report)


def pytest_collectreport(report):
    _note_torch_skip(report)


def pytest_terminal_summary(terminalreporter):
    if _torch_skips:
        terminalreporter.write_line(f"OOVPIPE_REQUIRE_TORCH: {len(_torch_skips)} skipped for want of torch: "
                                    + ", ".join(_torch_skips[:10]), red=True)


def pytest_sessionfinish(session, exitstatus):
    if _torch_skips and session.exitstatus == 0:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


@pytest.fixture(scope="session", autouse=True)
def render_cache(tmp_path_factory):
    """One cache of rendered full views for the whole session (training's ``runs/cache``), in a
    temporary folder: every in-process training of the same object, count and seed renders its
    views once, and no test writes under the working directory."""
    from oovpipe.nn import dataset

    d = tmp_path_factory.mktemp("render_cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(dataset, "CACHE_DIR", d)
        yield d


@pytest.fixture(scope="session")
def recording():
    """Decoded frames of the shipped recordings, decoded once per session:
    ``recording("chair", 200)`` is the first 200 frames of recordings/chair.mcap (a list; do not
    change its frames)."""
    from oovpipe.io.mcap_source import McapSource

    cache: dict[tuple[str, int | None], list] = {}

    def frames(name: str, max_frames: int | None = None) -> list:
        if (name, max_frames) not in cache:
            longer = [v for (n, m), v in cache.items() if n == name and (m is None or (max_frames or 1e9) <= m)]
            cache[name, max_frames] = (longer[0][:max_frames] if longer else
                                       list(McapSource(ROOT / "recordings" / f"{name}.mcap", max_frames=max_frames)))
        return cache[name, max_frames]

    return frames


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
    train(cfg, d / "chair_s0.5.pt", resume=False)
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


class Run(NamedTuple):
    """What a command gave: its exit code, stdout and stderr (as ``subprocess.CompletedProcess`` names them)."""
    returncode: int
    stdout: str
    stderr: str


class _StderrAtEmit(logging.Handler):
    """Logging's warnings onto whatever ``sys.stderr`` is when they are emitted (the runner's), as
    the console script's ``logging.basicConfig`` puts them on its stderr."""

    def emit(self, record):
        sys.stderr.write(self.format(record) + "\n")


def oovpipe(*args, cwd=None, env=None) -> Run:
    """A command as a user runs it, in this process: typer's ``CliRunner`` on ``oovpipe.cli.app``,
    stdout and stderr apart, logged warnings, Python warnings and an unexpected exception's
    traceback on stderr too (a real process would print them). ``console`` starts the real console script, for
    what needs a process (signals, what C libraries write to fd 2, the entry point itself)."""
    from typer.testing import CliRunner

    from oovpipe.cli import app

    handler = _StderrAtEmit(logging.WARNING)
    handler.setFormatter(logging.Formatter("%(levelname)s: %(message)s"))
    root = logging.getLogger()
    root.addHandler(handler)
    try:
        with (contextlib.chdir(cwd) if cwd is not None else contextlib.nullcontext(),
              warnings.catch_warnings(record=True) as caught):
            warnings.simplefilter("default")   # Python's default filters: what a process shows
            for quiet in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
                warnings.simplefilter("ignore", quiet)
            r = CliRunner().invoke(app, [str(a) for a in args], env=env)
    finally:
        root.removeHandler(handler)
    stderr = r.stderr + "".join(warnings.formatwarning(w.message, w.category, w.filename, w.lineno) for w in caught)
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        stderr += "Traceback (most recent call last):\n" + "".join(traceback.format_exception(r.exception))
    return Run(r.exit_code, r.stdout, stderr)


def console(*args, cwd=None, timeout: float = 180) -> subprocess.CompletedProcess:
    """The console script as a user runs it: ``python -m oovpipe ARGS`` in a subprocess."""
    return subprocess.run([sys.executable, "-m", "oovpipe", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)


def assert_one_line(r: Run | subprocess.CompletedProcess, *names) -> str:
    """Exit 2 and exactly one non-empty line on stderr, no traceback, naming each of ``names``."""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2, (r.returncode, r.stderr[-3000:])
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr[-3000:]
    for name in names:
        assert str(name) in lines[0], lines[0]
    return lines[0]


def rerun_run(*args: str) -> subprocess.CompletedProcess:
    exe = shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")
    return subprocess.run([exe, *args], capture_output=True, text=True, timeout=120)


def rerun_verify(path: Path) -> subprocess.CompletedProcess:
    return rerun_run("rrd", "verify", str(path))


def rrd_rows(path: Path) -> dict[str, int]:
    """What an .rrd holds, by ``rerun rrd print``: rows per entity and archetype, summed over its
    chunks, e.g. ``{"/world/camera:Transform3D": 12, "/world/camera/image:EncodedImage": 12, ...}``."""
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
    from oovpipe.nn.export import export
    from oovpipe.nn.train import TrainConfig, train

    d = tmp_path_factory.mktemp("chessboard_models")
    cfg = TrainConfig(object="chessboard", config="tiny", steps=2, batch=2, full_views=10, val_views=4, val_every=2,
                      threads=1)
    train(cfg, d / "chessboard_s0.5.pt", resume=False)
    export(d / "chessboard_s0.5.pt", d / "chessboard_s0.5.onnx")
    return d / "chessboard_s0.5.onnx"
