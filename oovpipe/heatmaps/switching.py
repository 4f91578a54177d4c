"""A heatmapper composed of two: the s < 1 network that predicts the points out of view, and an
optional in-view s = 1 network that places the points it sees more precisely. Given a frame and
the prior pose (the tracker's last one, None after a loss) it picks the network, the input
square and the close-up support, and returns the ``Heatmaps``. The presets name the compositions
the README's tables compare."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from oovpipe.errors import UserError
from oovpipe.frame import Frame
from oovpipe.geometry import Pose, in_image, project_ahead
from oovpipe.heatmaps.base import Heatmapper, Heatmaps, object_crop
from oovpipe.heatmaps.search import SearchConfig, detect
from oovpipe.models import ModelDir
from oovpipe.objects import ObjectModel

CROPS = ("object", "centre")


@dataclass(frozen=True)
class SwitchingConfig:
    """``crop``: the network's input square, ``object`` (around the object under the prior pose, see
    ``object_crop``) or ``centre`` (the fixed centre square); ``in_view_points``: from this many
    keypoints in the frame under the prior pose the in-view network runs alone; ``close_up_weight``:
    below that both run, the in-view maps counting this many times as support (0: the main alone);
    ``hand_over``: from ``in_view_points`` to this many more, the in-view network's maps have the
    main one's beside them (weight 1), as long as the close-ups have support at all. ``search``:
    where the object is looked for without a prior pose (``heatmaps/search.py``; ``search.scales=1``:
    the centre square alone)."""

    crop: str = "object"
    in_view_points: int = 4
    close_up_weight: float = 2.0
    hand_over: int = 0
    search: SearchConfig = SearchConfig()

    def __post_init__(self):
        if self.crop not in CROPS:
            raise UserError(f"crop {self.crop!r}: choose one of {', '.join(CROPS)}")


class SwitchingHeatmapper:
    """``main``: the s < 1 network (or any heatmapper); ``in_view``: the s = 1 one, or None (the
    main alone, with the same crop policy)."""

    def __init__(self, main: Heatmapper, obj: ObjectModel, in_view: Heatmapper | None = None,
                 cfg: SwitchingConfig = SwitchingConfig(), label: str = ""):
        self.main, self.obj, self.in_view, self.cfg, self.label = main, obj, in_view, cfg, label
        self.s, self.N, self.keypoint_names = main.s, main.N, main.keypoint_names

    def __getattr__(self, name):
        # what a single network tells (path, metadata, arch, object_name, M, check_object) is the main one's
        if name in ("main", "__setstate__"):
            raise AttributeError(name)
        return getattr(self.main, name)

    def without_support(self) -> SwitchingHeatmapper:
        """The same composition for a pose stage that does not weigh support maps: the close-ups
        run the main network alone."""
        return SwitchingHeatmapper(self.main, self.obj, self.in_view, replace(self.cfg, close_up_weight=0.0), self.label)

    def __call__(self, frame: Frame, prior: Pose | None = None) -> Heatmaps:
        if prior is None:   # the first frame, after a loss: the object may be anywhere, of any size
            return self.main(frame) if self.cfg.crop == "centre" else detect(self.main, frame, self.cfg.search)
        if self.in_view is None and self.cfg.crop == "centre":
            return self.main(frame)
        cam, kp = frame.camera, self.obj.keypoints
        uv = project_ahead(cam, prior, kp)   # a point behind the camera is not in view (NaN)
        net, role, support = self.main, "main", None
        in_view = in_image(uv, cam.width, cam.height).sum()
        weight = self.cfg.close_up_weight
        if self.in_view is not None and in_view >= self.cfg.in_view_points:
            net, role = self.in_view, "in_view"
            if in_view < self.cfg.in_view_points + self.cfg.hand_over and weight > 0:
                support, weight = self.main, 1.0   # just in: the main network's view of the points out of it too
        elif self.in_view is not None and weight > 0:
            support = self.in_view
        A = object_crop(uv, cam.width, cam.height, net.N, part=role == "in_view") if self.cfg.crop == "object" else None
        heat = replace(net(frame, A), role=role)
        if support is not None:
            same = A is None or (support.N == net.N and role == "main")
            A_s = A if same else object_crop(uv, cam.width, cam.height, support.N)
            heat = replace(heat, support=((support(frame, A_s), weight),))
        return heat

    def second_look(self, frame: Frame, heat: Heatmaps, pose: Pose | None = None) -> Heatmaps | None:
        """The same network's maps of the square where it sees the object best over the frame
        (``detect``: the centre square first, then squares that hold the object at its size under
        ``pose``, the stage's estimate), for a stage whose evidence collapsed in the square around
        the prior pose (the object may have jumped out of it); None where that is the square
        ``heat`` came from."""
        net = self.in_view if heat.role == "in_view" else self.main
        extent = np.inf
        if pose is not None:
            uv = project_ahead(frame.camera, pose, self.obj.keypoints)
            if np.isfinite(uv).all():
                extent = float(np.ptp(uv, axis=0).max())
        found = detect(net, frame, self.cfg.search, seen=replace(heat, support=()), extent=extent)
        if np.allclose(found.A, heat.A):
            return None
        return replace(found, role=heat.role)

    def run_views(self, images: np.ndarray) -> np.ndarray:
        """The main network on ready-cut N x N views [V x N x N x 3] uint8 (``compare``,
        ``evaluate-heatmaps``): [V x n x M x M]."""
        from oovpipe.heatmaps.onnx import images_to_input

        return self.main.run(images_to_input(images))


PRESETS = {   # name -> (main model, in-view model or None, oracle)
    "default": ("s0.5", "s1", False),
    "s0.5-alone": ("s0.5", None, False),
    "oracle": ("s0.5", None, True),
}


@dataclass(frozen=True)
class HeatmapperChoice:
    """Which networks a run composes: the preset's, with ``model`` / ``in_view_model`` (a name, a
    path, or ``none``) / ``oracle`` overriding its parts where given; ``model_dirs`` (``--models``):
    folders where short names resolve before ``OOVPIPE_MODELS``'s and the shipped one; ``turns``:
    the main network's maps averaged over that many quarter turns of its input (``OnnxHeatmapper``)."""

    preset: str = "default"
    model: str | None = None
    in_view_model: str | None = None
    oracle: bool | None = None
    threads: int = 2
    model_dirs: tuple[Path, ...] = ()
    turns: int = 1

    def resolve(self, obj: ObjectModel, models_dirs: Sequence[ModelDir | Path] | None = None) -> tuple[str, str | None, bool]:
        """(main model name, in-view model name or None, oracle). The preset's in-view s1 is dropped
        where the search path has none for the object, with oracle heatmaps, and when the main
        model is s = 1 itself. ``models_dirs``: the whole search path instead of
        ``models.search_path(model_dirs)``."""
        from oovpipe.models import find_model, is_model_file, scale_in_name, search_path

        models_dirs = search_path(self.model_dirs) if models_dirs is None else models_dirs

        if self.preset not in PRESETS:
            raise UserError(f"unknown preset {self.preset!r}; choose one of {', '.join(PRESETS)}")
        model, in_view, oracle = PRESETS[self.preset]
        model = self.model or model
        oracle = oracle if self.oracle is None else self.oracle
        explicit = self.in_view_model not in (None, "auto")
        if explicit:
            in_view = None if self.in_view_model == "none" else self.in_view_model
        elif in_view is not None and (oracle or (not is_model_file(model) and (scale_in_name(model) or 0.0) >= 1)
                                      or find_model(in_view, obj.name, models_dirs) is None):
            in_view = None   # (a file's own s is read from its metadata, in ``build``)
        return model, in_view, oracle

    def build(self, obj: ObjectModel, cfg: SwitchingConfig = SwitchingConfig(), where: str = "the input",
              models_dirs: Sequence[ModelDir | Path] | None = None, check: bool = True,
              networks: dict | None = None) -> SwitchingHeatmapper:
        """The composition for ``obj``, its short model names resolved in ``models_dirs`` (default:
        ``models.search_path(model_dirs)``); ``check``: that each network's keypoints are the
        object's (``where`` names the input in the error); ``networks``: the loaded networks of
        earlier builds, by (file, threads), taken from there and added to (a worker reads each once)."""
        from oovpipe.models import search_path

        models_dirs = search_path(self.model_dirs) if models_dirs is None else models_dirs
        model, in_view, oracle = self.resolve(obj, models_dirs)
        main, label = _network(model, obj, oracle, 0.5, self.threads, where if check else None, models_dirs, networks,
                               self.turns)
        if in_view is not None and self.in_view_model in (None, "auto") and main.s >= 1:
            in_view = None   # a file given by path is s = 1 itself, whatever its name says
        second = None
        if in_view is not None:
            try:
                second, second_label = _network(in_view, obj, oracle, 1.0, self.threads, where if check else None,
                                                models_dirs, networks)
                label += "+" + second_label
            except UserError:
                if self.in_view_model not in (None, "auto"):
                    raise
                second = None   # the preset's s1 is of another object of that name (a user's TOML): main alone
        return SwitchingHeatmapper(main, obj, second, cfg, label)


def _network(model: str, obj: ObjectModel, oracle: bool, default_s: float, threads: int, where: str | None,
             models_dirs: Sequence[ModelDir | Path], networks: dict | None = None,
             turns: int = 1) -> tuple[Heatmapper, str]:
    """The network that ``model`` names (with ``oracle``, perfect heatmaps at the s it names; ``turns``:
    ``OnnxHeatmapper``'s) and its label."""
    from oovpipe.models import oracle_name, resolve_model, scale_in_name

    if oracle:
        from oovpipe.heatmaps.oracle import OracleHeatmapper

        h = OracleHeatmapper(obj, s=scale_in_name(model) or default_s)
        return h, oracle_name(h.s)
    from oovpipe.heatmaps.onnx import OnnxHeatmapper

    path = resolve_model(model, obj.name, models_dirs)
    networks = {} if networks is None else networks
    st = path.stat()
    symmetry = obj.symmetry if turns > 1 else None
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns, threads, turns, symmetry)   # a file rewritten since is read again
    if key not in networks:
        networks[key] = OnnxHeatmapper(path, threads=threads, turns=turns, symmetry=symmetry)
    h = networks[key]
    if where is not None:
        h.check_object(obj, where)
    return h, path.stem.removeprefix(obj.name + "_")


def single(model: str, obj: ObjectModel, threads: int = 2, where: str = "the input",
           models_dirs: Sequence[ModelDir | Path] | None = None, check: bool = True,
           turns: int = 1) -> SwitchingHeatmapper:
    """One network alone, composed as the tracker composes it (``compare`` and ``evaluate-heatmaps``)."""
    return HeatmapperChoice(model=model, in_view_model="none", oracle=False, threads=threads, turns=turns).build(
        obj, SwitchingConfig(), where, models_dirs, check)
