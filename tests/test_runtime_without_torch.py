"""Run-time code (replay, track, compare) must import and run without torch."""

import subprocess
import sys

CODE = r"""
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name == "torch" or name.startswith("torch."):
            raise ImportError("torch is blocked in this test")
sys.meta_path.insert(0, Block())
import oovpipe.cli, oovpipe.commands.track, oovpipe.tracking, oovpipe.heatmaps.onnx, oovpipe.heatmaps.oracle
import oovpipe.pose.registry, oovpipe.io.mcap_source, oovpipe.io.rerun_log, oovpipe.evaluate.compare
from typer.testing import CliRunner
r = CliRunner().invoke(oovpipe.cli.app, ["track", sys.argv[1], "--model", sys.argv[2], "--no-log", "--tracker", "pnp"])
assert r.exit_code == 0, r.output
assert "torch" not in sys.modules
print("ok")
"""


def test_track_runs_without_torch(tiny_rec, tiny_model):
    r = subprocess.run([sys.executable, "-c", CODE, str(tiny_rec), str(tiny_model)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.strip().endswith("ok")
