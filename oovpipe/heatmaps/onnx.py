"""``OnnxHeatmapper``: the run-time heatmapper (ONNX Runtime; no torch)."""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

import cv2
import numpy as np

from oovpipe.errors import UserError
from oovpipe.frame import Frame
from oovpipe.heatmaps.base import Heatmaps, input_affine
from oovpipe.models import trained_turn
from oovpipe.objects import ObjectModel

log = logging.getLogger(__name__)
REQUIRED = ("object", "keypoint_names", "s", "N", "M", "arch")
TURNS = (1, 2, 4)   # quarter-turned copies of an input whose maps may be averaged (``OnnxHeatmapper``)


def check_turns(turns: int) -> int:
    """``turns`` if it is one of ``TURNS``, else a clear error."""
    if turns not in TURNS:
        raise UserError(f"turns {turns}: give 1 (the input as it is), 2 (and its half turn) or 4 (every quarter turn)")
    return turns


def align_twins(maps: np.ndarray, base: np.ndarray, symmetry: tuple[int, ...] | None) -> np.ndarray:
    """Each of ``maps`` [B x n x M x M] as it is or with every keypoint's map swapped for its twin's
    (``symmetry``), whichever agrees more with ``base`` (the same views' maps unturned). A network
    of a symmetric object labels a view canonically, by the picture's left and right
    (``pose.symmetry.canonical``), so the maps of a turned view come back twin for twin."""
    if symmetry is None:
        return maps
    swapped = maps[:, list(symmetry)]
    keep = (maps * base).sum((1, 2, 3)) >= (swapped * base).sum((1, 2, 3))
    return np.where(keep[:, None, None, None], maps, swapped)


def images_to_input(images: np.ndarray) -> np.ndarray:
    """[B x N x N x 3] uint8 -> [B x 3 x N x N] float32 in [0, 1]: the networks' input."""
    return images.transpose(0, 3, 1, 2).astype(np.float32) / 255


def to_input(image: np.ndarray, A: np.ndarray, N: int) -> np.ndarray:
    """[H x W x 3] uint8 -> [3 x N x N] float32 in [0, 1] through the affine ``A``."""
    x = cv2.warpAffine(image, A, (N, N), flags=cv2.INTER_AREA if A[0, 0] < 1 else cv2.INTER_LINEAR)
    return images_to_input(x[None])[0]


def session_options(threads: int):
    """ONNX Runtime options for one network: ``threads`` intra-op threads (0: its default) and no
    spin-waiting between runs: a second session's spinning threads (the in-view model's, or this
    one's while numpy works) take the cores from the running one."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 3
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    return opts


def _checked_metadata(path: Path, meta: dict, session) -> tuple[tuple[str, ...], float, int, int]:
    """(keypoint names, s, N, M) from a model's metadata, each checked against what it must be and
    against the graph's input [B x 3 x N x N] and output [B x n x M x M] where those are fixed."""
    fix = "re-export it with 'oovpipe export'"
    try:
        names = json.loads(meta["keypoint_names"])
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            raise ValueError
    except ValueError:
        raise UserError(f"{path}: ONNX metadata keypoint_names {meta['keypoint_names'][:40]!r} is not a JSON list of "
                        f"names; {fix}") from None
    try:
        s, N, M = float(meta["s"]), int(meta["N"]), int(meta["M"])
        if not (0 < s <= 1 and N > 0 and M > 0):
            raise ValueError
    except ValueError:
        raise UserError(f"{path}: ONNX metadata s {meta['s']!r}, N {meta['N']!r}, M {meta['M']!r} must be 0 < s <= 1 and "
                        f"whole numbers of pixels; {fix}") from None
    want_in, want_out = [3, N, N], [len(names), M, M]
    got_in, got_out = list(session.get_inputs()[0].shape[1:]), list(session.get_outputs()[0].shape[1:])
    for got, want, what in ((got_in, want_in, "input"), (got_out, want_out, "output")):
        if len(got) != 3 or any(isinstance(g, int) and g != w for g, w in zip(got, want)):
            raise UserError(f"{path}: the network's {what} is {got}, but its metadata says {want} (n keypoints, N, M); {fix}")
    return tuple(names), s, N, M


class OnnxHeatmapper:
    """:param path: an .onnx file written by ``oovpipe export``.
    :param threads: ONNX Runtime intra-op threads (0: its default).
    :param providers: execution providers; default: CUDA if available, else CPU (logged).
    :param turns: each input run as it is and turned by the other quarter turns of ``turns`` (1, 2
        or 4), the maps turned back and averaged: exact for any object, since eq. 2 scales about the
        input's centre, and worth it for a network trained on views turned that far (``train --turn 90``).
    :param symmetry: the object's (``ObjectModel.symmetry``), for ``align_twins`` of the turned maps."""

    def __init__(self, path: str | Path, threads: int = 2, providers: list[str] | None = None, turns: int = 1,
                 symmetry: tuple[int, ...] | None = None):
        import onnxruntime as ort

        self.path = Path(path)
        opts = session_options(threads)
        if providers is None:
            available = ort.get_available_providers()
            providers = [p for p in ("CUDAExecutionProvider",) if p in available] + ["CPUExecutionProvider"]
            if len(providers) == 1:
                log.info("ONNX Runtime: no GPU provider, running on the CPU")
        try:
            self.session = ort.InferenceSession(str(self.path), opts, providers=providers)
            # a batch of crops runs in one go on a GPU; on a few CPU cores a batch of 16 measured
            # no faster per crop than one at a time (ORT 1.32, 2 cores), and holds more memory
            on_cpu = self.session.get_providers()[0] == "CPUExecutionProvider"
            self.batch = 1 if on_cpu else 16
            # on the CPU a session of one thread runs two inputs at once where two cores are free
            self.parallel = 2 if on_cpu and threads == 1 and (os.cpu_count() or 1) >= 2 else 1
        except Exception as e:
            raise UserError(f"{self.path}: cannot load ONNX model ({type(e).__name__}); re-export it with 'oovpipe export'") from None
        meta = self.session.get_modelmeta().custom_metadata_map
        missing = [k for k in REQUIRED if k not in meta]
        if missing:
            raise UserError(f"{self.path}: ONNX metadata lacks {', '.join(missing)}; re-export it with 'oovpipe export'")
        self.metadata = dict(meta)
        self.object_name = meta["object"]
        self.arch = meta["arch"]
        self.keypoint_names, self.s, self.N, self.M = _checked_metadata(self.path, meta, self.session)
        self.input_name = self.session.get_inputs()[0].name
        b = self.session.get_inputs()[0].shape[0]
        self.fixed_batch = b if isinstance(b, int) else None   # a graph exported with a fixed batch
        self.turns, self.symmetry = check_turns(turns), symmetry
        trained = trained_turn(meta)
        if turns > 1 and (trained is None or trained < 90):
            log.warning("%s: %s; its maps of turned inputs may be worse than of the input as it is", self.path,
                        f"trained on views turned by up to {trained:g} deg" if trained is not None
                        else "does not record how far its training views were turned")

    def check_object(self, obj: ObjectModel, where: str = "the recording") -> None:
        """A model for another object, or with other keypoints, is a clear error."""
        if self.object_name != obj.name or self.keypoint_names != obj.keypoint_names:
            raise UserError(f"{self.path}: model is for {self.object_name!r} with {len(self.keypoint_names)} keypoints, "
                            f"but {where} is {obj.name!r} with {len(obj.keypoint_names)}; pick a {obj.name} model")

    def run(self, inputs: np.ndarray) -> np.ndarray:
        """[B x 3 x N x N] float32 -> [B x n x M x M] float32 (with ``turns`` > 1 the mean of the
        turned inputs' maps, each turned back)."""
        x = np.ascontiguousarray(inputs, np.float32)
        if self.turns == 1:
            return self.session.run(None, {self.input_name: x})[0]
        out = base = None
        for k in range(0, 4, 4 // self.turns):   # np.rot90 turns about the array's centre, as eq. 2 scales
            m = self.session.run(None, {self.input_name: np.ascontiguousarray(np.rot90(x, k, axes=(2, 3)))})[0]
            m = np.rot90(m, -k, axes=(2, 3))
            if base is None:
                out, base = m.copy(), m
            else:
                out += align_twins(m, base, self.symmetry)
        return np.ascontiguousarray(out / self.turns, np.float32)

    def __call__(self, frame: Frame, A: np.ndarray | None = None) -> Heatmaps:
        if A is None:
            A = input_affine(frame.camera.width, frame.camera.height, self.N)
        return Heatmaps(self.run(to_input(frame.image, A, self.N)[None])[0], self.s, self.N, A)

    def many(self, frame: Frame, affines: list[np.ndarray], batch: int | None = None) -> list[Heatmaps]:
        """``__call__`` for each affine, ``batch`` inputs per run (default ``self.batch``; ``oovpipe
        export`` writes a dynamic batch dimension; a graph with a fixed one runs that many at a time)."""
        batch = self.fixed_batch or batch or self.batch
        parts = [affines[i:i + batch] for i in range(0, len(affines), batch)]

        def one(part: list[np.ndarray]) -> list[Heatmaps]:
            x = np.stack([to_input(frame.image, A, self.N) for A in part])
            if self.fixed_batch and len(part) < batch:   # the last run padded to the fixed size
                x = np.concatenate([x, np.zeros((batch - len(part), *x.shape[1:]), x.dtype)])
            return [Heatmaps(m, self.s, self.N, A) for m, A in zip(self.run(x), part)]

        if self.parallel > 1 and len(parts) > 1:   # a session's run() may be called from threads at once
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(self.parallel, thread_name_prefix="oovpipe-search") as pool:
                done = list(pool.map(one, parts))
        else:
            done = [one(part) for part in parts]
        return [h for hs in done for h in hs]
