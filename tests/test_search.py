"""Detection over positions and scales (``heatmaps/search.py``): a small object away from the
frame's centre is found on the first frame, after a jump, and by the shipped chair network."""

import numpy as np
import pytest
from conftest import ROOT
from scipy.spatial.transform import Rotation

from oovpipe.config import resolve
from oovpipe.frame import Frame
from oovpipe.geometry import Camera, Pose, apply_affine, pose_error, project
from oovpipe.heatmaps.base import Heatmaps
from oovpipe.heatmaps.oracle import OracleHeatmapper
from oovpipe.heatmaps.search import SearchConfig, detect, grid_crops, score
from oovpipe.heatmaps.switching import SwitchingConfig, SwitchingHeatmapper
from oovpipe.pose.particle_filter import ParticleConfig, ParticleFilter
from oovpipe.tracking import Tracker

CAM = Camera.from_fov(640, 480, 60.0)
OLD = SearchConfig(scales=(1.0,))   # the centre square alone: what detection looked at before


def small_pose(obj, px: float, where, az: float = -0.3, el: float = 0.4) -> Pose:
    """The object across about ``px`` frame px, its centre seen at frame px ``where``."""
    r = CAM.K[0, 0] * obj.diameter / px
    eye = obj.centre + r * np.array([np.cos(el) * np.cos(az - np.pi / 2), np.cos(el) * np.sin(az - np.pi / 2), np.sin(el)])
    pose = Pose.look_at(eye, obj.centre)
    ray = np.linalg.solve(CAM.K, [where[0], where[1], 1.0])
    turn = Rotation.align_vectors([ray / np.linalg.norm(ray)], [[0.0, 0.0, 1.0]])[0].as_matrix()   # z onto the ray
    return Pose(turn @ pose.R, turn @ pose.t)


class ScaleBoundOracle(OracleHeatmapper):
    """Perfect maps where the object spans at least ``least`` of the input with its centre in it,
    empty maps elsewhere: a network that sees the object only at the scales it was trained at."""

    least = 0.35

    def __call__(self, frame, A=None):
        heat = super().__call__(frame, A)
        q = apply_affine(heat.A, project(frame.camera, frame.gt, self.obj.keypoints))
        c = q.mean(0)
        if np.ptp(q, axis=0).max() >= self.least * self.N and ((c >= 0) & (c <= self.N - 1)).all():
            return heat
        return Heatmaps(np.zeros_like(heat.maps), heat.s, heat.N, heat.A)


def frame(obj, pose, i=0):
    return Frame(i, i, np.zeros((CAM.height, CAM.width, 3), np.uint8), CAM, pose)


def tracker(obj, search: SearchConfig) -> Tracker:
    return Tracker.from_parts(obj, SwitchingHeatmapper(ScaleBoundOracle(obj), obj, cfg=SwitchingConfig(search=search)),
                              ParticleFilter(ParticleConfig(particles=300)))


def test_grid_covers_the_frame_with_overlapping_squares():
    for scale in (0.5, 0.25):
        crops = grid_crops(640, 480, 128, scale, 0.5)
        side = scale * 480
        centres = np.array([apply_affine(np.linalg.inv(np.r_[A, [[0, 0, 1]]])[:2], np.array([[63.5, 63.5]]))[0]
                            for A in crops])
        xs, ys = np.unique(centres[:, 0].round(3)), np.unique(centres[:, 1].round(3))
        assert xs[0] - side / 2 == pytest.approx(-0.5) and xs[-1] + side / 2 == pytest.approx(639.5)
        assert ys[0] - side / 2 == pytest.approx(-0.5) and ys[-1] + side / 2 == pytest.approx(479.5)
        assert np.diff(xs).max() <= side / 2 + 1e-6 and np.diff(ys).max() <= side / 2 + 1e-6
    assert len(grid_crops(640, 480, 128, 1.0, 0.5)) == 1


@pytest.mark.parametrize("where", [(90.0, 80.0), (560.0, 400.0), (330.0, 250.0)])
def test_a_small_object_anywhere_is_found_on_the_first_frame(chair, where):
    """The chair across 70 px: the centre square sees nothing, so the filter never starts; the
    search finds it, and the first pose is the truth's."""
    gt = small_pose(chair, 70, where)
    est = tracker(chair, OLD)(frame(chair, gt).image, CAM, gt=gt)
    assert est.pose is None
    est = tracker(chair, SearchConfig())(frame(chair, gt).image, CAM, gt=gt)
    assert est.pose is not None and est.reinit
    e = pose_error(est.pose, gt, CAM, chair.keypoints)
    assert e.rot_deg < 3 and e.trans_pct < 3


def test_a_big_central_object_costs_one_look(chair):
    """Where the centre square sees the object clearly, nothing else is looked at."""
    seen = []

    class Counting(ScaleBoundOracle):
        def __call__(self, frame, A=None):
            seen.append(A)
            return super().__call__(frame, A)

    gt = small_pose(chair, 300, (320, 240))
    heat = detect(Counting(chair), frame(chair, gt))
    assert len(seen) == 1 and score(heat) > 0.9


class GradedOracle(OracleHeatmapper):
    """Perfect maps weakened by how far the square's centre is from the object's, in sides of the
    square: a coarser square near the object scores higher than one beside it, as a network's do."""

    def __call__(self, frame, A=None):
        heat = super().__call__(frame, A)
        q = apply_affine(heat.A, project(frame.camera, frame.gt, self.obj.keypoints)).mean(0)
        weight = max(0.0, 1.0 - np.linalg.norm(q - (self.N - 1) / 2) / self.N)
        return Heatmaps(heat.maps * weight, heat.s, heat.N, heat.A)


@pytest.mark.parametrize("where", [(90.0, 80.0), (560.0, 400.0)])
def test_smaller_squares_are_looked_at_only_inside_the_best_larger_ones(chair, where):
    """Where the larger squares' best stand out, the smaller ones are looked at only inside them:
    fewer runs, the same best square as over the whole grid; where none stands out (a network
    that sees the object at one scale alone), the whole grid as before."""
    gt = small_pose(chair, 70, where)
    runs = {}
    for kind in (GradedOracle, ScaleBoundOracle):
        for narrow in (0, 2):
            class Counting(kind):
                seen = 0

                def __call__(self, f, A=None):
                    type(self).seen += 1
                    return super().__call__(f, A)

            heat = detect(Counting(chair), frame(chair, gt), SearchConfig(accept=1.0, narrow=narrow, refine=False))
            runs[kind.__name__, narrow] = (Counting.seen, heat.A)
    full, narrowed = runs["GradedOracle", 0], runs["GradedOracle", 2]
    assert narrowed[0] < 0.7 * full[0] and np.allclose(narrowed[1], full[1])
    assert runs["ScaleBoundOracle", 2][0] == runs["ScaleBoundOracle", 0][0]
    assert np.allclose(runs["ScaleBoundOracle", 2][1], runs["ScaleBoundOracle", 0][1])


def test_a_jump_of_a_small_object_is_found_again(chair):
    """The object jumps across the frame: the square around the last pose and the centre square
    see nothing; the second look searches the frame and the track goes on from the new place."""
    a, b = small_pose(chair, 70, (100, 90)), small_pose(chair, 70, (540, 380), az=0.2)
    for search, found in ((OLD, False), (SearchConfig(), True)):
        t = tracker(chair, search)
        if search is OLD:   # start the old tracker where the object is (it cannot find it itself)
            t.stage.reset(CAM, chair, a)
            t.count, t.prior = 1, a
        else:
            assert t(frame(chair, a).image, CAM, gt=a).pose is not None
        for _ in range(2):
            t(frame(chair, a).image, CAM, gt=a)
        est = t(frame(chair, b).image, CAM, gt=b)
        e = pose_error(est.pose, b, CAM, chair.keypoints)
        assert (e.rot_deg < 3 and e.trans_pct < 3) == found, (search, e)


def test_search_is_a_setting(chair):
    cfg = resolve(chair, "default", {"search.scales": "1,0.5", "search.accept": "0.7"})
    assert cfg.switching.search == SearchConfig(scales=(1.0, 0.5), accept=0.7)
    with pytest.raises(Exception, match="search.scales"):
        resolve(chair, "default", {"search.scales": "0"})


@pytest.fixture(scope="module")
def corner_chair(chair):
    """A render of the chair across ~70 px near the top-left corner of a 640 x 480 frame."""
    from oovpipe.synth import backgrounds
    from oovpipe.synth.render import RenderConfig, render

    gt = small_pose(chair, 70, (110, 100))
    rng = np.random.default_rng(3)
    bg = backgrounds.sample(rng, "test", CAM.width, CAM.height)
    r = render(chair, CAM, gt, rng, RenderConfig(pool="test", blur_prob=0.0, noise_std=(0.0, 0.0)), background=bg)
    return r.image, gt


@pytest.mark.parametrize("search, found", [(OLD, False), (SearchConfig(), True)])
def test_the_shipped_chair_network_finds_a_small_chair_in_a_corner(chair, corner_chair, search, found):
    """The shipped s0.5 network on the centre square: the chair is ~19 input px, far below its
    training scale, and the start is far off; searched, it is found and the start is right."""
    image, gt = corner_chair
    t = Tracker(chair, settings={"in_view_model": "none", "particles": 300, "threads": 1,
                                 **({"search.scales": "1"} if search is OLD else {})},
                models=ROOT / "models")
    est = t(image, CAM, gt=gt)
    e = None if est.pose is None else pose_error(est.pose, gt, CAM, chair.keypoints)
    assert (e is not None and e.rot_deg < 10 and e.trans_pct < 5) == found, e


def test_a_one_thread_session_runs_the_squares_two_at_once_with_the_same_maps(chair, corner_chair):
    """``many`` on the shipped network: two threads on one session give each square the maps one
    run at a time gives it, in the same order."""
    from oovpipe.heatmaps.onnx import OnnxHeatmapper

    net = OnnxHeatmapper(ROOT / "models" / "chair_s0.5.onnx", threads=1)
    image, gt = corner_chair
    f = Frame(0, 0, image, CAM, gt)
    crops = grid_crops(CAM.width, CAM.height, net.N, 0.5, 0.5)[:6]
    net.parallel = 1
    one = net.many(f, crops)
    net.parallel = 2
    two = net.many(f, crops)
    assert len(two) == len(crops)
    for a, b, A in zip(one, two, crops):
        assert np.array_equal(a.maps, b.maps) and np.array_equal(b.A, A)
    assert not np.array_equal(one[0].maps, one[-1].maps)   # the squares differ: the order is checked
