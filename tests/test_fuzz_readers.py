"""Fuzzed user files (issue 19): random and mutated bytes, text and structures into the readers of
calibrations, object TOML, COCO keypoints and MCAP recordings. Whatever comes in, the reader
returns or raises ``UserError``; any other exception is a bug (the CLI would print a traceback).

Examples are bounded (a few seconds per reader) and derandomised so that the suite is
reproducible; ``OOVPIPE_FUZZ_EXAMPLES=2000 pytest tests/test_fuzz_readers.py`` runs a longer,
random campaign."""

import json
import math
import os
import time
import tomllib
from importlib import resources
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from oovpipe.errors import UserError
from oovpipe.geometry import Camera
from oovpipe.io.calibration import load_calibration, save_calibration
from oovpipe.objects import load_object

EXAMPLES = int(os.environ.get("OOVPIPE_FUZZ_EXAMPLES", "0"))
FUZZ = settings(max_examples=EXAMPLES or 100, deadline=None, derandomize=not EXAMPLES, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def mutations(base: bytes, max_ops: int = 6):
    """``base`` with 1 to ``max_ops`` byte flips, insertions, deletions, overwrites or a truncation."""
    op = st.tuples(st.sampled_from(["flip", "insert", "delete", "overwrite", "truncate", "repeat"]),
                   st.floats(0, 1, exclude_max=True), st.binary(min_size=1, max_size=12))

    def apply(ops):
        b = bytearray(base)
        for kind, where, data in ops:
            i = int(where * max(len(b), 1))
            if kind == "flip" and b:
                b[i] ^= 1 << (data[0] % 8)
            elif kind == "insert":
                b[i:i] = data
            elif kind == "delete":
                del b[i:i + 1 + data[0] % 16]
            elif kind == "overwrite":
                b[i:i + len(data)] = data
            elif kind == "truncate":
                del b[i:]
            elif kind == "repeat":
                b[i:i] = b[i:i + 1 + data[0] % 64]
        return bytes(b)

    return st.lists(op, min_size=1, max_size=max_ops).map(apply)


def text_mutations(base: str, max_ops: int = 6):
    """``base`` with characters or whole tokens replaced, inserted or deleted (still text, so that
    the parser gets past its first byte and the checks behind it are reached)."""
    tokens = st.sampled_from(["0", "-1", "1e309", "nan", "inf", "[]", "{}", '""', "[1, 2]", "true", ":", "=", ",",
                              "\n", "[", "]", "{", '"', "'", "#", "!!opencv-matrix", "rows: 9", "data: [a]", "-"])
    op = st.tuples(st.sampled_from(["insert", "delete", "replace"]), st.floats(0, 1, exclude_max=True),
                   st.one_of(tokens, st.text(max_size=4)))

    def apply(ops):
        s = base
        for kind, where, tok in ops:
            i = int(where * max(len(s), 1))
            if kind == "insert":
                s = s[:i] + tok + s[i:]
            elif kind == "delete":
                s = s[:i] + s[i + 1 + len(tok):]
            else:
                s = s[:i] + tok + s[i + max(len(tok), 1):]
        return s

    return st.lists(op, min_size=1, max_size=max_ops).map(apply)


# values a JSON / TOML field might hold instead of the right one
SCALARS = st.one_of(st.none(), st.booleans(), st.integers(-10**20, 10**20), st.floats(allow_nan=True, allow_infinity=True),
                    st.text(max_size=8))
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.text(max_size=6), inner, max_size=4)),
                      max_leaves=12)


def replaced(tree, paths: list[tuple], value):
    """A deep copy of the JSON-like ``tree`` with the node at ``paths[i]`` (indices into nested
    lists / sorted dict keys) replaced by ``value`` or deleted (``value`` is ``...``)."""
    tree = json.loads(json.dumps(tree))
    if not paths:
        return tree
    where = paths[0]
    node = tree
    for k, step in enumerate(where):
        keys = sorted(node) if isinstance(node, dict) else list(range(len(node)))
        if not keys:
            return tree
        key = keys[step % len(keys)]
        child = node[key]
        if k == len(where) - 1 or not isinstance(child, (dict, list)) or not child:
            if value is ...:
                del node[key]
            else:
                node[key] = value
            return tree
        node = child
    return tree


def structure_mutations(base: dict):
    path = st.lists(st.integers(0, 50), min_size=1, max_size=5)
    return st.builds(replaced, st.just(base), st.lists(path, min_size=1, max_size=1),
                     st.one_of(VALUES, st.just(...)))


def toml_dumps(data: dict) -> str:
    """TOML for any JSON-like tree (inline tables; None as an empty table, TOML has no null)."""

    def val(v):
        if v is None:
            return "{}"
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int):
            return str(v) if abs(v) < 2**63 else str(float(v))
        if isinstance(v, float):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return "{" + ", ".join(f"{json.dumps(str(k))} = {val(x)}" for k, x in v.items()) + "}"

    return "\n".join(f"{json.dumps(str(k))} = {val(v)}" for k, v in data.items()) + "\n"


def only_user_errors(fn, *args):
    """Run a reader; a ``UserError`` is the right answer to bad input, a result is fine too. Either
    within seconds: a reader that crawls on a damaged file would look hung to a user."""
    t0 = time.monotonic()
    try:
        return fn(*args)
    except UserError as e:
        assert str(e).strip(), "an empty error message"
        return None
    finally:
        assert time.monotonic() - t0 < 10, f"the reader took {time.monotonic() - t0:.1f} s"


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


# ---- calibration ----

def _calibration_texts(work: Path) -> tuple[str, str]:
    save_calibration(Camera(np.array([[50.0, 0, 31.5], [0, 50, 23.5], [0, 0, 1]]), 64, 48,
                            np.array([0.1, -0.01, 0, 0, 0])), work / "good.yaml")
    ros = ("image_width: 64\nimage_height: 48\ncamera_name: cam\n"
           "camera_matrix: {rows: 3, cols: 3, data: [50, 0, 32, 0, 50, 24, 0, 0, 1]}\n"
           "distortion_model: plumb_bob\ndistortion_coefficients: {rows: 1, cols: 5, data: [0.1, 0, 0, 0, 0]}\n")
    return (work / "good.yaml").read_text(), ros


def test_fuzz_calibration(work):
    opencv, ros = _calibration_texts(work)
    for text in (opencv, ros):
        (work / "c.yaml").write_text(text)
        assert load_calibration(work / "c.yaml").width == 64     # the bases themselves read

    @FUZZ
    @given(st.one_of(text_mutations(opencv), text_mutations(ros), st.text(max_size=200),
                     mutations(opencv.encode()), mutations(ros.encode()), st.binary(max_size=200)))
    def check(content):
        path = work / "c.yaml"
        if isinstance(content, str):
            path.write_text(content, errors="surrogatepass")
        else:
            path.write_bytes(content)
        only_user_errors(load_calibration, path)

    check()


# ---- object TOML ----

def test_fuzz_object_toml(work):
    text = resources.files("oovpipe.objects").joinpath("data/chair.toml").read_text()
    data = tomllib.loads(text)
    (work / "mesh.obj").write_text("v 0 0 0\nv 0.4 0 0\nv 0 0.4 0\nv 0 0 0.4\nf 1 2 3\nf 1 3 4\nf 1 2 4\n")
    meshy = {**{k: v for k, v in data.items() if k != "parts"}, "mesh": "mesh.obj"}
    path = work / "o.toml"
    for tree in (data, meshy):
        path.write_text(toml_dumps(tree))
        assert load_object(path).keypoint_names == load_object("chair").keypoint_names   # the dumper is right

    @FUZZ
    @given(st.one_of(structure_mutations(data), structure_mutations(meshy), text_mutations(text),
                     mutations(text.encode(), 3), st.text(max_size=200),
                     st.dictionaries(st.sampled_from(["name", "keypoints", "parts", "mesh", "views", "tracking",
                                                      "target", "color"]), VALUES, max_size=6)))
    def check(content):
        if isinstance(content, dict):
            path.write_text(toml_dumps(content))
        elif isinstance(content, str):
            path.write_text(content, errors="surrogatepass")
        else:
            path.write_bytes(content)
        only_user_errors(load_object, path)

    check()


def test_fuzz_mesh_file(work):
    """The mesh an object TOML names: mutated OBJ text."""
    obj_text = "v 0 0 0\nv 0.4 0 0\nv 0 0.4 0\nv 0 0 0.4\nvt 0 0\nvt 1 0\nf 1/1 2/2 3/1\nf 1 3 4\nf 1 2 4\n"
    (work / "m.toml").write_text('name = "m"\nmesh = "m.obj"\n[keypoints]\nnames = ["a", "b", "c", "d"]\n'
                                 "points = [[0, 0, 0], [0.4, 0, 0], [0, 0.4, 0], [0, 0, 0.4]]\n")
    (work / "m.obj").write_text(obj_text)
    base = load_object(work / "m.toml")     # the base loads: the mutations start from a good mesh
    assert base.name == "m" and base.mesh.vertices.shape == (4, 3) and len(base.mesh.faces) == 3

    @FUZZ
    @given(st.one_of(text_mutations(obj_text), mutations(obj_text.encode())))
    def check(content):
        p = work / "m.obj"
        if isinstance(content, str):
            p.write_text(content, errors="surrogatepass")
        else:
            p.write_bytes(content)
        only_user_errors(load_object, work / "m.toml")

    check()


# ---- COCO keypoints ----

@pytest.fixture(scope="module")
def coco_base(work):
    """A COCO file of one photo of the keyboard (labels from a known pose, so that PnP succeeds) and its camera."""
    from oovpipe.geometry import Pose, project

    obj = load_object("keyboard")
    cam = Camera.from_fov(160, 120, 60.0)
    pose = Pose.look_at(np.array([0.1, -0.5, 0.6]), obj.centre)
    px = project(cam, pose, obj.keypoints)
    cv2.imwrite(str(work / "kb.png"), np.full((120, 160, 3), 90, np.uint8))
    data = {"images": [{"id": 1, "file_name": "kb.png", "width": 160, "height": 120}],
            "categories": [{"id": 1, "name": "keyboard", "keypoints": list(obj.keypoint_names)}],
            "annotations": [{"id": 1, "image_id": 1, "category_id": 1,
                             "keypoints": [round(float(v), 2) for p in px for v in (*p, 2)]}]}
    return obj, cam, data


@pytest.mark.parametrize("reader", ["coco_full_views", "coco_photos"])
def test_fuzz_coco(reader, work, coco_base):
    obj, cam, data = coco_base
    if reader == "coco_full_views":
        from oovpipe.nn.dataset import coco_full_views

        def read(path):
            return coco_full_views(obj, path)
    else:
        from oovpipe.labels import coco_photos

        def read(path):
            return coco_photos(path, cam, obj)

    path = work / f"{reader}.json"
    path.write_text(json.dumps(data))
    assert len(read(path)) == 1
    text = json.dumps(data)

    @FUZZ
    @given(st.one_of(structure_mutations(data), text_mutations(text), mutations(text.encode(), 3),
                     st.text(max_size=100), VALUES))
    def check(content):
        if isinstance(content, bytes):
            path.write_bytes(content)
        elif isinstance(content, str):
            path.write_text(content, errors="surrogatepass")
        else:
            path.write_text(json.dumps(content))
        only_user_errors(read, path)

    check()


# ---- MCAP ----

@pytest.fixture(scope="module")
def small_recording(work) -> bytes:
    """A real recording by our own synth: 3 frames of 48x36 with ground truth."""
    from oovpipe.synth.sequence import synthesize

    rec = work / "small.mcap"
    synthesize(load_object("screen"), rec, frames=3, seed=0, width=48, height=36)
    return rec.read_bytes()


def test_fuzz_mcap(work, small_recording):
    from oovpipe.io.mcap_source import McapSource

    path = work / "f.mcap"
    path.write_bytes(small_recording)
    assert len(list(McapSource(path))) == 3

    def read(p):
        src = McapSource(p)
        return [f.index for f in src], src.topics, src.calibration

    @FUZZ
    @given(st.one_of(mutations(small_recording), mutations(small_recording, 1),
                     st.binary(max_size=64).map(lambda b: small_recording[:8] + b)))
    def check(content):
        path.write_bytes(content)
        only_user_errors(read, path)

    check()
