"""The three pose stages pass one shared suite on oracle heatmaps (exact Gaussians at the truth)."""

import numpy as np
import pytest
from conftest import ROOT

from oovpipe.evaluate.tracking import summarise
from oovpipe.geometry import Pose, apply_affine, in_image, invert_affine, project
from oovpipe.heatmaps.base import Heatmaps, input_affine
from oovpipe.heatmaps.oracle import OracleHeatmapper
from oovpipe.heatmaps.peaks import find_peaks
from oovpipe.heatmaps.switching import HeatmapperChoice, SwitchingConfig, SwitchingHeatmapper
from oovpipe.objects import load_object
from oovpipe.pose.optimiser import OptimiserConfig
from oovpipe.pose.registry import TRACKERS, make_stage
from oovpipe.synth.views import gaussian_heatmaps
from oovpipe.tracking import run_track


def composed(main, obj, in_view=None, **cfg):
    """The tracker's composed heatmapper around ``main`` (and ``in_view``), with ``SwitchingConfig(**cfg)``."""
    return SwitchingHeatmapper(main, obj, in_view, SwitchingConfig(**cfg))


@pytest.fixture(scope="module")
def clip(recording):
    """60 frames of the shipped chair recording as the camera comes close (visible 1.0 -> ~0.3)."""
    return recording("chair")[110:170]


@pytest.mark.parametrize("name", sorted(TRACKERS))
def test_stage_tracks_oracle_clip(name, clip):
    obj = load_object("chair")
    vis = [r for r in run_track(clip, OracleHeatmapper(obj), make_stage(name, **({"particles": 600} if name == "particle" else {})), obj)]
    s = summarise(vis)
    assert s["all"]["frames"] == 60
    assert min(r.visible for r in vis) < 0.5  # the clip does reach low visibility
    assert s["all"]["rot_median_deg"] < 1.0, s["all"]
    assert s["all"]["tracked"] >= 0.99, s["all"]


def test_particle_filter_is_repeatable_by_seed(clip):
    """The same seed gives the same poses (resampling included); another seed other poses; and
    the filter leaves numpy's global random stream as it found it."""
    obj = load_object("chair")
    hm = OracleHeatmapper(obj, sigma=8.0)

    def run(seed):
        rs = run_track(clip[:12], hm, make_stage("particle", particles=200, seed=seed, refine=False), obj)
        return np.array([r.pose.t for r in rs])

    np.random.seed(5)
    before = np.random.random()
    np.random.seed(5)
    a = run(1)
    assert np.random.random() == before
    assert np.array_equal(a, run(1))
    assert not np.array_equal(a, run(2))


@pytest.mark.parametrize("name", sorted(TRACKERS))
def test_stage_reports_no_pose_on_empty_heatmaps(name, clip):
    """Empty heatmaps (nothing detected) give no pose from a fresh stage, not a made-up one."""
    obj = load_object("chair")
    stage = make_stage(name)
    f = clip[0]
    stage.reset(f.camera, obj, None)
    A = input_affine(f.camera.width, f.camera.height, 128)
    est = stage(f, Heatmaps(np.zeros((10, 128, 128), np.float32), 0.5, 128, A))
    assert est.pose is None


@pytest.mark.parametrize("refine", [False, True])
def test_particle_filter_recovers_from_a_bad_init(clip, refine):
    """Initialised 12 deg / 10% off (an explicit init), the filter pulls back onto the truth: the
    plain filter over some frames, the refined one at once."""
    from scipy.spatial.transform import Rotation

    from oovpipe.pose.particle_filter import ParticleConfig, ParticleFilter

    obj = load_object("chair")
    f0 = clip[0]
    bad = Pose(Rotation.from_rotvec([0, np.radians(12), 0]).as_matrix() @ f0.gt.R, f0.gt.t * 1.1)
    stage = ParticleFilter(ParticleConfig(refine=refine))
    hm = OracleHeatmapper(obj)
    stage.reset(f0.camera, obj, bad)
    errs = []
    for f in clip[:30]:
        est = stage(f, hm(f))
        dR = est.pose.R @ f.gt.R.T
        errs.append(np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1))))
    assert errs[-1] < 2.0
    if refine:
        assert errs[0] < 1.0, errs[:3]
    else:
        assert errs[-1] < errs[0]


def test_heatmaps_mapping_and_sampling():
    A = input_affine(640, 480, 128)
    h = Heatmaps(np.zeros((2, 64, 64), np.float32), 0.5, 128, A)
    pts = np.array([[10.0, 20.0], [900.0, -300.0]])
    assert np.allclose(h.to_frame(h.to_heatmap(pts)), pts)
    # a point at the frame centre lands at the canvas centre
    assert np.allclose(h.to_heatmap(np.array([[319.5, 239.5]])), 31.5)
    maps = gaussian_heatmaps(h.to_heatmap(np.array([[100.0, 100.0], [500.0, 400.0]])), 64, 2.0)
    h = Heatmaps(maps, 0.5, 128, A)
    v = h.sample(np.array([[[100.0, 100.0], [500.0, 400.0]], [[5000.0, 0.0], [-5000.0, 0.0]]]))
    assert v[0, 0] > 0.95 and v[0, 1] > 0.95
    assert v[1, 0] == 0 and v[1, 1] == 0  # off the map reads 0
    peaks, val = h.peaks()
    assert np.allclose(peaks, [[100, 100], [500, 400]], atol=1.0)


def test_gaussian_labels_are_the_gaussian_of_the_distance_and_empty_off_the_canvas():
    pts = np.array([[20.3, 40.7], [63.2, 0.2], [70.0, 10.0], [-0.6, 30.0]])   # canvas: pixel centres 0..63
    maps = gaussian_heatmaps(pts, 64, 3.0)
    yy, xx = np.mgrid[0:64, 0:64]
    for i in range(2):
        want = np.exp(-((xx - pts[i, 0]) ** 2 + (yy - pts[i, 1]) ** 2) / (2 * 3.0**2))
        assert np.abs(maps[i] - want).max() < 1e-5
    assert maps.dtype == np.float32 and not maps[2].any() and not maps[3].any()


def test_subpixel_peaks():
    pts = np.array([[20.3, 40.7], [5.5, 60.2], [33.25, 12.6]])
    p, v = find_peaks(gaussian_heatmaps(pts, 64, 3.0))
    assert np.allclose(p, pts, atol=0.05) and (v > 0.9).all()
    maps = gaussian_heatmaps(np.array([[40.0, 40.0]]), 128, 4.0)[0] * 0.8
    maps[40:, 41:] += 0.05                                   # a blob on a shelf: the peak stays put
    p, _ = find_peaks(np.stack([maps, np.zeros((128, 128), np.float32)]))
    assert np.abs(p[0] - 40.0).max() < 0.5
    assert np.isfinite(p[1]).all()                           # an empty map: no NaN


def test_oracle_heatmaps_peak_at_projections(clip):
    obj = load_object("chair")
    f = clip[-1]
    h = OracleHeatmapper(obj)(f)
    peaks, val = h.peaks()
    truth = project(f.camera, f.gt, obj.keypoints)
    on = val > 0.5
    assert on.sum() >= 6  # most points, also out-of-view ones, are on the s = 0.5 canvas
    assert np.abs(peaks[on] - truth[on]).max() < 4.0  # frame px; a heatmap px is 7.5 frame px here


def test_off_canvas_reads_what_a_weak_map_says():
    """An off-canvas projection reads 1 - the map's maximum: for an empty map (the label of an
    off-canvas point) it is worth 1, for a confident one almost nothing."""
    A = input_affine(640, 480, 128)
    maps = gaussian_heatmaps(np.array([[64.0, 64.0], [10.0, 10.0]]), 128, 4.0)
    maps[1] *= 0.1                                    # a weak map: the network sees little of point 1
    h = Heatmaps(maps, 0.5, 128, A)
    off = h.off_canvas()
    assert np.allclose(off, [0.0, 0.9], atol=1e-3)
    far = np.array([[[5000.0, 0.0], [5000.0, 0.0]]])
    assert np.allclose(h.sample(far, off=off), [[0.0, 0.9]], atol=1e-3)
    assert np.allclose(h.sample(far), 0.0)


def test_off_canvas_reads_the_evidence_on_the_canvas_edge_beside_it():
    """With an edge band, a projection beyond the canvas reads the larger of 1 - the map's maximum
    and the map's values just inside the edge beside it (where a network puts a point just beyond
    its canvas); a map whose blob lies inside reads 1 - max there as before; s = 1 maps keep that."""
    A = input_affine(640, 480, 128)
    maps = gaussian_heatmaps(np.array([[2.0, 64.0], [64.0, 64.0]]), 128, 4.0) * 0.7
    h = Heatmaps(maps, 0.5, 128, A)
    left = h.to_frame(np.array([[-40.0, 64.0], [-40.0, 64.0]]))[None]
    right = h.to_frame(np.array([[200.0, 64.0], [200.0, 64.0]]))[None]
    assert np.allclose(h.evidence(left), 0.3, atol=1e-3)               # no band: 1 - max
    banded = h.evidence(left, edge_band=6.0)[0]
    assert banded[0] > 0.65 and abs(banded[1] - 0.3) < 1e-3           # the edge blob / an inside blob
    assert np.allclose(h.evidence(right, edge_band=6.0), 0.3, atol=1e-3)   # the other edge holds nothing
    s1 = Heatmaps(maps, 1.0, 128, A)
    assert np.allclose(s1.evidence(s1.to_frame(np.array([[-40.0, 64.0]] * 2))[None], edge_band=6.0), 0.3, atol=1e-3)


def test_edge_band_keeps_the_filter_off_a_network_like_canvas_edge(recording):
    """On maps like a network's, which put each point beyond the canvas as a weaker blob on the
    canvas edge, the plain off-canvas reading draws the pose toward those blobs (the object too
    small, too far); the edge band holds it. Keyboard frames 100-150, crossing the frame's edge."""

    class EdgeBlobs(OracleHeatmapper):
        def __call__(self, frame, A=None):
            h = super().__call__(frame, A)
            pts = h.to_heatmap(project(frame.camera, frame.gt, self.obj.keypoints))
            off = ~((pts >= 0) & (pts < self.N)).all(1)
            maps = h.maps.copy()
            maps[off] = 0.65 * gaussian_heatmaps(np.clip(pts[off], 2.0, self.N - 3.0), self.N, self.sigma)
            return Heatmaps(maps, h.s, h.N, h.A)

    obj = load_object("keyboard")
    frames = recording("keyboard", 150)[100:150]
    hm = EdgeBlobs(obj)
    assert sum(((hm(f).to_heatmap(project(f.camera, f.gt, obj.keypoints)) < 0).any(1)).sum() > 0 for f in frames) > 30
    for seed in (1, 2):
        plain, banded = (summarise(run_track(frames, hm, make_stage("particle", particles=500, edge_band=b, seed=seed,
                                                                     polish=OptimiserConfig(edge_band=b)),
                                             obj))["all"] for b in (0.0, 6.0))
        assert banded["tracked"] >= 0.98 and plain["tracked"] < 0.95, (plain, banded)
        assert banded["trans_median_pct"] < 0.8 * plain["trans_median_pct"], (plain, banded)


def test_support_maps_count_beside_the_maps_in_the_particle_weights(clip):
    """``evidence`` puts a support's values, times its weight, beside the maps' own; the particle
    filter weighs by it: with flat s0.5 maps (0.5 on and off the canvas: no information) and the
    truth's s = 1 maps as support, the particle at the truth weighs most, and without the support
    every particle weighs the same."""
    from oovpipe.pose.particle_filter import ParticleConfig, ParticleFilter

    obj, f = load_object("chair"), clip[-1]
    truth = OracleHeatmapper(obj, s=1.0)(f)
    empty = Heatmaps(np.full_like(truth.maps, 0.5), 0.5, truth.N, truth.A)
    uv = project(f.camera, f.gt, obj.keypoints)[None]
    both = Heatmaps(empty.maps, 0.5, empty.N, empty.A, support=((truth, 2.0),))
    e = both.evidence(uv)
    n = len(obj.keypoints)
    assert e.shape == (1, 2 * n)
    assert np.allclose(e[:, :n], empty.evidence(uv)) and np.allclose(e[:, n:], 2.0 * truth.evidence(uv))
    assert np.allclose(e[0, n:][in_image(uv[0], f.camera.width, f.camera.height)], 2.0, atol=0.05)

    pf = ParticleFilter(ParticleConfig(particles=200, seed=0))
    pf.reset(f.camera, obj, f.gt)
    pf.t[0], pf.q[0] = f.gt.t, f.gt.quat()
    w = pf._weights(both)
    assert w.argmax() == 0 and w[0] > 2 * np.median(w)
    assert np.allclose(pf._weights(empty), pf._weights(empty)[0])


def test_polish_for_keypoints_in_3d_and_for_a_plane_partly_out_of_the_frame(recording):
    """The Newton polish is on by default for the chair (10 points in 3D) and off for the screen
    (its two points on the stand close to the display's plane: the planar pose ambiguity);
    the keyboard's flat keypoints are polished only while part of the keyboard is out of the
    frame and the maps are s < 1 alone; --refine/--no-refine override it."""
    from oovpipe.pose.particle_filter import ParticleConfig, ParticleFilter
    from oovpipe.pose.steps.polish import keypoints_span_3d

    assert keypoints_span_3d(load_object("chair"))
    assert not keypoints_span_3d(load_object("screen")) and not keypoints_span_3d(load_object("keyboard"))
    cam = recording("chair")[0].camera
    for name, cfg, want in (("screen", None, False), ("chair", None, True), ("chair", False, False),
                            ("screen", True, True), ("keyboard", None, None), ("keyboard", False, False)):
        pf = ParticleFilter(ParticleConfig(refine=cfg))
        pf.reset(cam, load_object(name), None)
        assert pf.refine is want
        polish = [st for st in pf.steps if st.name == "polish"]   # the composed step agrees
        assert (polish[0].when if polish else "never") == {True: "always", None: "partial", False: "never"}[want]
    obj = load_object("keyboard")
    frames = recording("keyboard", 150)
    whole, part = frames[0], frames[120]
    kp_in = [in_image(project(f.camera, f.gt, obj.keypoints), f.camera.width, f.camera.height).all() for f in (whole, part)]
    assert kp_in == [True, False]
    oracle, oracle_s1 = OracleHeatmapper(obj), OracleHeatmapper(obj, s=1.0)
    pf = ParticleFilter()
    pf.reset(part.camera, obj, None)
    (polish,) = [st for st in pf.steps if st.name == "polish"]
    h = oracle(part)
    assert polish.now(pf, h, part.gt) and not polish.now(pf, oracle(whole), whole.gt)
    assert not polish.now(pf, oracle_s1(part), part.gt)                          # the in-view maps
    assert not polish.now(pf, Heatmaps(h.maps, h.s, h.N, h.A, support=((oracle_s1(part), 2.0),)), part.gt)


def test_polish_cost_reads_the_edge_band_past_the_canvas(clip, recording):
    """The polish prices a projection past an s < 1 canvas's edge as the particle weights read
    it: at the cheapest cost within the edge band inside that edge (the network's blob of a point
    just beyond it), not at the plain off-canvas cost; s = 1 maps keep the plain price; and the
    cost images made only around the keypoints are those of the whole maps, band included."""
    from oovpipe.pose.optimiser import PoseCost

    A = input_affine(640, 480, 128)
    maps = gaussian_heatmaps(np.array([[2.0, 64.0], [64.0, 64.0]]), 128, 4.0) * 0.7
    obj = load_object("chair")
    cam = clip[0].camera
    for s, banded_cheaper in ((0.5, True), (1.0, False)):
        h = Heatmaps(maps, s, 128, A)
        plain, band = (PoseCost(h, cam, obj, 1.0, 1e-2, edge_band=b) for b in (0.0, 6.0))
        left = h.to_frame(np.array([[-40.0, 64.0], [-40.0, 64.0]]))[None]
        c0, c6 = plain.heat.sample_padded(left, plain.Cp)[0], band.heat.sample_padded(left, band.Cp)[0]
        assert abs(c6[1] - c0[1]) < 1e-5                      # the map whose blob lies inside: as before
        assert bool(c6[0] < c0[0] - 0.1) == banded_cheaper   # the edge blob's map: its cost on the edge
        if banded_cheaper:
            assert abs(c6[0] - band.Cp[0, 65, 1:7].min()) < 1e-5   # (framed row 65: y = 64)
    rng = np.random.default_rng(5)
    edge = 0
    for f in recording("chair")[150:300:30]:
        heat = OracleHeatmapper(obj)(f)
        pts = heat.to_heatmap(project(f.camera, f.gt, obj.keypoints))
        off = ~((pts >= 0) & (pts < heat.M)).all(1)
        edge += off.sum()
        m = heat.maps.copy()
        m[off] = 0.65 * gaussian_heatmaps(np.clip(pts[off], 2.0, heat.M - 3.0), heat.M, 4.0)
        heat = Heatmaps(m + rng.uniform(0, 0.02, m.shape).astype(np.float32), heat.s, heat.N, heat.A)
        for sigma in (0.0, 1.0):
            whole = PoseCost(heat, f.camera, obj, sigma, 1e-2, edge_band=6.0)
            windows = PoseCost(heat, f.camera, obj, sigma, 1e-2, around=f.gt, edge_band=6.0)
            p = whole.pose_at(f.gt, rng.normal(0, [0.01] * 3 + [0.005] * 3))
            (c0, g0, H0), (c1, g1, H1) = whole.derivatives(p), windows.derivatives(p)
            assert windows.origin is not None
            assert abs(c0 - c1) < 1e-4 * abs(c0)
            assert np.allclose(g1, g0, rtol=1e-3, atol=1e-3 * np.abs(g0).max())
            assert np.allclose(H1, H0, rtol=1e-3, atol=1e-3 * np.abs(H0).max())
    assert edge >= 10   # these close-ups put points past the canvas


def spy_on(heatmapper, seen: list, what):
    """``heatmapper``, recording ``what(frame, heatmaps)`` of each call in ``seen``."""
    def call(frame, A=None):
        h = heatmapper(frame, A)
        seen.append(what(frame, h))
        return h
    call.N, call.s, call.keypoint_names = heatmapper.N, heatmapper.s, heatmapper.keypoint_names
    return call


def test_object_crop_frames_the_object():
    from oovpipe.heatmaps.base import object_crop

    W, H, N = 640, 480, 128
    centre = input_affine(W, H, N)
    # a small object, all of it in the frame, right of centre: seen whole, larger, across ~0.6 of the input
    pts = np.array([[420.0, 200.0], [520.0, 210.0], [470.0, 300.0], [430.0, 280.0]])
    A = object_crop(pts, W, H, N)
    q = apply_affine(A, pts)
    assert A[0, 0] > 1.5 * centre[0, 0]                     # zoomed in
    assert (q >= 0).all() and (q <= N - 1).all()
    assert np.ptp(q, axis=0).max() == pytest.approx(0.6 * N, rel=1e-6)
    corners = np.array([[0, 0], [N - 1, N - 1]], float)
    back = apply_affine(invert_affine(A), corners)           # the square stays inside the frame
    assert (back >= -0.5 - 1e-6).all() and (back[:, 0] <= W - 0.5 + 1e-6).all() and (back[:, 1] <= H - 0.5 + 1e-6).all()
    # a wide object (a keyboard at arm's length) wider than the centre square: the largest square, on it
    wide = np.array([[20.0, 200.0], [450.0, 210.0], [450.0, 300.0], [20.0, 290.0]])
    A = object_crop(wide, W, H, N)
    assert A[0, 0] == pytest.approx(centre[0, 0])
    assert apply_affine(A, wide)[:, 0].min() >= 0 > apply_affine(centre, wide)[:, 0].min()
    # part of the object out of the frame: the centre square, as in training's close-ups
    crossing = wide - [100, 0]
    assert np.allclose(object_crop(crossing, W, H, N), centre)
    # ... and for the in-view network (``part``) the square around the points still in the frame,
    # which holds them where the centre square cut them off; no point in the frame: the centre square
    crossing = np.array([[600.0, 200.0], [700.0, 210.0], [700.0, 300.0], [600.0, 290.0]])  # 2 in the frame
    A = object_crop(crossing, W, H, N, part=True)
    q = apply_affine(A, crossing[[0, 3]])
    assert (q >= 0).all() and (q <= N - 1).all()
    assert (apply_affine(centre, crossing[[0, 3]])[:, 0] > N - 1).all()
    assert np.allclose(object_crop(np.full((4, 2), np.nan), W, H, N, part=True), centre)


def test_track_crops_around_the_object_while_it_is_whole(recording):
    """While the whole screen is in the frame but wider than the centre square, the network's input
    is the square around it (under the previous pose), which holds all its keypoints; tracking with
    it stays exact, and --crop centre keeps the fixed square."""
    obj = load_object("screen")
    frames = recording("screen", 110)[70:110]
    seen = []
    spy = spy_on(OracleHeatmapper(obj), seen, lambda frame, h: (h.A, project(frame.camera, frame.gt, obj.keypoints)))
    rs = run_track(frames, spy, make_stage("particle", particles=600), obj)
    centre = input_affine(640, 480, 128)
    assert np.allclose(seen[0][0], centre)                     # the first frame: no pose yet
    def holds_all(A, p):
        q = apply_affine(A, p)
        return bool(((q >= 0) & (q <= 127)).all())

    inside = [holds_all(A, p) for A, p in seen[1:]]
    inside_centre = [holds_all(centre, p) for _, p in seen[1:]]
    assert sum(inside) > sum(inside_centre) + 10               # the corners the centre square cuts off
    assert summarise(rs)["all"]["tracked"] >= 0.99
    seen.clear()
    run_track(frames[:5], composed(spy, obj, crop="centre"), make_stage("particle", particles=600), obj)
    assert all(np.allclose(A, centre) for A, _ in seen)


def test_in_view_model_looks_at_the_part_of_the_object_in_the_frame(recording):
    """As the keyboard crosses the frame's edge, the in-view s = 1 network's input is the square
    centred on its keypoints still in the frame (under the previous pose), kept inside the frame,
    not the frame's centre square; the s0.5 network keeps the centre square (as its training's
    close-ups do), and tracking on oracle maps goes on through it."""
    obj = load_object("keyboard")
    frames = recording("keyboard", 150)[85:130]
    seen = []

    def spy(heatmapper):
        return spy_on(heatmapper, seen, lambda frame, h: (frame.index - 85, h.s, h.A))

    rs = run_track(frames, composed(spy(OracleHeatmapper(obj, s=0.5)), obj, spy(OracleHeatmapper(obj, s=1.0)),
                                    in_view_points=6, close_up_weight=0.0), make_stage("particle", particles=600), obj)
    cam = frames[0].camera
    centre = input_affine(cam.width, cam.height, 128)
    crossing = 0
    for i, s, A in seen:
        if s == 0.5 or i == 0:
            assert np.allclose(A, centre)
            continue
        uv = project(cam, rs[i - 1].pose, obj.keypoints)
        inside = in_image(uv, cam.width, cam.height)
        if inside.all():
            continue
        part = (uv[inside].min(0) + uv[inside].max(0)) / 2
        corners = apply_affine(invert_affine(A), np.array([[0.0, 0.0], [127.0, 127.0]]))
        mid = corners.mean(0)
        nearer = np.linalg.norm([(cam.width - 1) / 2, (cam.height - 1) / 2] - part) - np.linalg.norm(mid - part)
        assert nearer > -1e-6
        crossing += nearer > 20
        assert (corners >= -0.5 - 1e-6).all() and (corners <= [cam.width - 0.5 + 1e-6, cam.height - 0.5 + 1e-6]).all()
    assert crossing > 20
    assert summarise(rs)["all"]["tracked"] >= 0.9


def test_in_view_model_takes_the_frames_with_enough_keypoints_in_view(clip):
    """With ``in_view`` (an s = 1 network beside the s0.5 one), a frame's heatmaps come from it
    exactly when at least ``in_view_points`` keypoints lie in the frame under the previous pose, from
    the s0.5 one otherwise (the first frame, the close-ups); tracking on oracle maps stays exact
    across the switch."""
    obj = load_object("chair")
    used = []

    def spy(heatmapper):
        return spy_on(heatmapper, used, lambda frame, h: h.s)

    rs = run_track(clip, composed(spy(OracleHeatmapper(obj, s=0.5)), obj, spy(OracleHeatmapper(obj, s=1.0)),
                                  in_view_points=4, close_up_weight=0.0), make_stage("particle", particles=600), obj)
    cam = clip[0].camera

    def in_frame(pose):
        return int((in_image(project(cam, pose, obj.keypoints), cam.width, cam.height)
                    & (pose.apply(obj.keypoints)[:, 2] > 0)).sum())

    inside = [None] + [in_frame(r.pose) for r in rs[:-1]]
    assert used[0] == 0.5 and not rs[0].in_view_model
    assert all((s == 1.0) == (k >= 4) == r.in_view_model for s, k, r in zip(used[1:], inside[1:], rs[1:]))
    assert 10 < sum(r.in_view_model for r in rs) < len(rs) - 10      # both networks had their frames
    assert summarise(rs)["in_view_model_frames"] == sum(used[i] == 1.0 for i in range(len(rs)))
    assert summarise(rs)["all"]["tracked"] >= 0.99
    assert not any(r.support for r in rs) and summarise(rs)["support_frames"] == 0

    # with a support weight, the close-ups (and only they, after the first frame) run both networks
    used.clear()
    rs = run_track(clip, composed(spy(OracleHeatmapper(obj, s=0.5)), obj, spy(OracleHeatmapper(obj, s=1.0)),
                                  in_view_points=4, close_up_weight=2.0), make_stage("particle", particles=600), obj)
    inside = [None] + [in_frame(r.pose) for r in rs[:-1]]
    assert not rs[0].support and all(r.support == (k < 4) != r.in_view_model for k, r in zip(inside[1:], rs[1:]))
    assert 10 < sum(r.support for r in rs) == summarise(rs)["support_frames"]
    assert len(used) == len(rs) + sum(r.support for r in rs)           # one extra s = 1 call per close-up
    assert summarise(rs)["all"]["tracked"] >= 0.99
    # with a hand-over band, the frames with exactly in_view_points in view run the in-view network
    # with the s0.5 maps as support (weight 1); those with more, the in-view one alone
    used.clear()
    rs = run_track(clip, composed(spy(OracleHeatmapper(obj, s=0.5)), obj, spy(OracleHeatmapper(obj, s=1.0)),
                                  in_view_points=4, close_up_weight=2.0, hand_over=1), make_stage("particle", particles=600), obj)
    inside = [None] + [in_frame(r.pose) for r in rs[:-1]]
    assert 4 in inside and any(k > 4 for k in inside[1:]) and any(k < 4 for k in inside[1:])
    assert all((r.in_view_model, r.support) == (k >= 4, k <= 4) for k, r in zip(inside[1:], rs[1:]))
    assert len(used) == len(rs) + sum(r.support for r in rs)           # one extra call per frame with support
    assert summarise(rs)["all"]["tracked"] >= 0.99
    # a stage that does not read the support gets none, and the second network does not run for it
    used.clear()
    rs = run_track(clip, composed(spy(OracleHeatmapper(obj, s=0.5)), obj, spy(OracleHeatmapper(obj, s=1.0)),
                                  in_view_points=4, close_up_weight=2.0), make_stage("pnp"), obj)
    assert not any(r.support for r in rs) and len(used) == len(rs)


def test_presets_compose_the_networks_the_readme_compares(tmp_path, monkeypatch):
    """--preset default: the object's shipped s1 beside s0.5 (or beside the --model that replaces
    s0.5); nothing beside an s = 1 model, with oracle heatmaps, or where no s1 model is shipped;
    s0.5-alone and oracle take none; --in-view-model none and a name mean what they say."""
    models = tmp_path / "models"
    models.mkdir()
    (models / "chair_s1.onnx").write_bytes(b"")
    chair, keyboard = load_object("chair"), load_object("keyboard")

    def resolve(obj=chair, **kw):
        return HeatmapperChoice(**kw).resolve(obj, [models])

    assert resolve() == ("s0.5", "s1", False) and resolve(model="s0.25") == ("s0.25", "s1", False)
    assert resolve(model="s1")[1] is None and resolve(oracle=True)[1] is None
    assert resolve(preset="s0.5-alone") == ("s0.5", None, False) and resolve(preset="oracle") == ("s0.5", None, True)
    assert resolve(keyboard) == ("s0.5", None, False)                    # no keyboard_s1 there
    assert resolve(in_view_model="none")[1] is None and resolve(in_view_model="s0.33")[1] == "s0.33"
    assert resolve(preset="s0.5-alone", in_view_model="s1")[1] == "s1"
    from oovpipe.errors import UserError

    with pytest.raises(UserError, match="unknown preset 'fast'"):
        resolve(preset="fast")
    monkeypatch.chdir(tmp_path)   # the shipped models are found from the package, not the working directory
    assert HeatmapperChoice().resolve(chair) == ("s0.5", "s1", False)


def test_a_model_file_is_composed_by_its_own_s_not_its_name(tmp_path):
    """--model PATH: whether the preset's s1 runs beside it is the file's own s (its metadata), so
    that an s0.5 file named like chair_s3.onnx (a seed) keeps s1 beside it and an s1 file named
    like an s0.5 has none."""
    import shutil

    shipped = [ROOT / "models"]   # the preset's s1 from there, whatever the working directory
    chair = load_object("chair")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    s05_named_s3 = shutil.copy(ROOT / "models" / "chair_s0.5.onnx", tmp_path / "a" / "chair_s3.onnx")
    s1_named_s05 = shutil.copy(ROOT / "models" / "chair_s1.onnx", tmp_path / "b" / "chair_s0.5.onnx")
    kept = HeatmapperChoice(model=str(s05_named_s3), threads=1).build(chair, models_dirs=shipped)
    assert kept.s == 0.5 and kept.in_view is not None and kept.in_view.s == 1.0
    dropped = HeatmapperChoice(model=str(s1_named_s05), threads=1).build(chair, models_dirs=shipped)
    assert dropped.s == 1.0 and dropped.in_view is None
    assert HeatmapperChoice(model=str(s1_named_s05), in_view_model="s1", threads=1).build(chair, models_dirs=shipped).in_view is not None


def test_overlap_runs_the_next_frames_networks_beside_the_stage(clip):
    """With ``overlap`` the heatmaps of frame k + 1 are made in a second thread while the stage
    works on frame k, under the pose of frame k - 1 (one frame older than without overlap);
    tracking on oracle maps stays exact, and every frame is scored once, in order."""
    import threading

    obj = load_object("chair")
    seen = []

    class Spy(SwitchingHeatmapper):
        def __call__(self, frame, prior=None):
            seen.append((frame.index, prior, threading.current_thread() is threading.main_thread()))
            return super().__call__(frame, prior)

    frames = clip[:20]
    for overlap in (False, True):
        seen.clear()
        spy = Spy(OracleHeatmapper(obj), obj)   # the particle filter reads support: run_track keeps this one
        rs = run_track(frames, spy, make_stage("particle", particles=300), obj, overlap=overlap)
        assert [r.index for r in rs] == [f.index for f in frames]
        assert summarise(rs)["all"]["tracked"] >= 0.95
        assert all(main != overlap for _, _, main in seen)           # the worker thread makes them
        lag = 2 if overlap else 1
        for k, (index, prior, _) in enumerate(seen):
            assert index == frames[k].index
            if k < lag:
                assert prior is None
            else:
                assert np.allclose(prior.t, rs[k - lag].pose.t)       # the pose of frame k - lag
        assert all(r.timings["frame"] > 0 for r in rs)


def test_background_sink_handles_every_frame_and_reports_its_error(clip):
    from oovpipe.tracking import Background

    obj = load_object("chair")
    got = []

    class Sink:
        name = "log"

        def __call__(self, frame, heat, est):
            got.append(frame.index)

    bg = Background(Sink())
    rs = run_track(clip[:8], OracleHeatmapper(obj), make_stage("pnp"), obj, sinks=[bg], overlap=True)
    bg.close()
    assert got == [r.index for r in rs] and all("log" in r.timings for r in rs)

    class Broken(Sink):
        def __call__(self, frame, heat, est):
            raise RuntimeError("disk full")

    bg = Background(Broken())
    with pytest.raises(RuntimeError, match="disk full"):
        run_track(clip[:8], OracleHeatmapper(obj), make_stage("pnp"), obj, sinks=[bg])
        bg.close()


def test_the_presets_s1_steps_aside_where_it_is_of_another_object(tiny_model, tiny_chessboard_model, tmp_path):
    """An object of a user's own (a TOML) may share a built-in's name: the preset's s1 then does not
    fit its keypoints and the main network runs alone; an s1 asked for by name still fails loudly."""
    import shutil

    from oovpipe.errors import UserError

    models = tmp_path / "models"
    models.mkdir()
    shutil.copy(tiny_model, models / "chair_s0.5.onnx")
    shutil.copy(tiny_chessboard_model, models / "chair_s1.onnx")   # 9 chessboard points, not the chair's 10
    chair = load_object("chair")
    h = HeatmapperChoice().build(chair, SwitchingConfig(), models_dirs=[models])
    assert h.in_view is None and h.label == "s0.5"
    with pytest.raises(UserError, match="keypoints"):
        HeatmapperChoice(in_view_model="s1").build(chair, SwitchingConfig(), models_dirs=[models])


def test_windowed_cost_is_the_whole_maps_cost(clip):
    """A refine's cost images made only around the keypoints (``around``) give the cost, gradient
    and Hessian of the whole maps' cost images, on blurred and unblurred maps, with points on and
    off the canvas; a pose whose projections leave the windows falls back to the whole maps."""
    from oovpipe.pose.optimiser import PoseCost

    obj = load_object("chair")
    rng = np.random.default_rng(3)
    for f in clip[::15]:
        heat = OracleHeatmapper(obj)(f)
        heat = Heatmaps(heat.maps * rng.uniform(0.3, 1.0, (len(heat.maps), 1, 1)).astype(np.float32)
                        + rng.uniform(0, 0.02, heat.maps.shape).astype(np.float32), heat.s, heat.N, heat.A)
        for sigma in (0.0, 1.0, 1.5):
            whole = PoseCost(heat, f.camera, obj, sigma, 1e-2)
            windows = PoseCost(heat, f.camera, obj, sigma, 1e-2, around=f.gt)
            assert windows.origin is not None
            for _ in range(3):
                p = whole.pose_at(f.gt, rng.normal(0, [0.01] * 3 + [0.005] * 3))
                (c0, g0, H0), (c1, g1, H1) = whole.derivatives(p), windows.derivatives(p)
                assert abs(c0 - c1) < 1e-4 * abs(c0)
                assert np.allclose(g1, g0, rtol=1e-3, atol=1e-3 * np.abs(g0).max())
                assert np.allclose(H1, H0, rtol=1e-3, atol=1e-3 * np.abs(H0).max())
            assert windows.origin is not None   # nearby poses stay in the windows
            far = whole.pose_at(f.gt, np.r_[0.3, 0, 0, 0.4, 0, 0])
            assert abs(windows.cost(far) - whole.cost(far)) < 1e-4 * abs(whole.cost(far))
            assert windows.origin is None       # ... and a far one takes the whole maps


def test_the_optimiser_takes_a_256_px_network_with_many_points():
    # N = M = 256 (the paper's size, and lite256): the cost's coarser grid holds all nine maps
    from oovpipe.geometry import Camera, rotation_deg
    from oovpipe.pose.optimiser import refine

    obj, cam = load_object("chessboard"), Camera.from_fov(640, 480, 60)
    truth = Pose.look_at(obj.centre + np.array([0.05, -0.12, 0.3]), obj.centre)
    A = input_affine(640, 480, 256)
    h = Heatmaps(np.zeros((len(obj.keypoints), 256, 256), np.float32), 0.5, 256, A)
    h = Heatmaps(gaussian_heatmaps(h.to_heatmap(project(cam, truth, obj.keypoints)), 256, 8.0), 0.5, 256, A)
    start = Pose(Pose.from_rotvec(np.radians(4.0) * np.array([0.6, 0.0, 0.8]), np.zeros(3)).R @ truth.R, truth.t * 1.03)
    pose = refine(h, cam, obj, start, OptimiserConfig())[0]
    assert rotation_deg(pose.R, truth.R) < 1.0 and np.linalg.norm(pose.t - truth.t) < 0.01 * np.linalg.norm(truth.t)


@pytest.mark.parametrize("stage", ["optimise", "particle"])
def test_maps_finer_than_the_input_give_the_pose(stage):
    # M = 2N (train --maps 2): every stage reads a map pixel as half an input pixel; one that took
    # the maps for N x N would put the cube at twice its distance from the image centre
    from oovpipe.evaluate.compare import _solve
    from oovpipe.geometry import Camera, rotation_deg, scale_to_canvas

    obj, cam = load_object("chair"), Camera.from_fov(640, 480, 60)
    truth = Pose.look_at(obj.centre + np.array([0.4, -1.1, 0.5]), obj.centre + np.array([0.05, 0.02, 0.0]))
    A = input_affine(640, 480, 128)
    pts = scale_to_canvas(apply_affine(A, project(cam, truth, obj.keypoints)), 0.5, 128, 256)
    assert np.abs(pts - 128).max() > 30      # keypoints spread on the 256 px canvas, not near its centre
    heat = Heatmaps(gaussian_heatmaps(pts, 256, 4.0), 0.5, 128, A)
    assert heat.M == 256 and np.allclose(heat.to_heatmap(project(cam, truth, obj.keypoints)), pts)
    pose, _ = _solve(heat, cam, obj, stage)
    assert rotation_deg(pose.R, truth.R) < 1.5 and np.linalg.norm(pose.t - truth.t) < 0.02 * np.linalg.norm(truth.t)
