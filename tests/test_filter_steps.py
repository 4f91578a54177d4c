"""The particle filter is the paper's loop (predict, weigh, estimate, resample); what an object
needs beyond it are steps composed per object (``pose.steps.steps_for``), each reported in the
estimate's diagnostics."""

from oovpipe.evaluate.tracking import summarise
from oovpipe.heatmaps.oracle import OracleHeatmapper
from oovpipe.objects import load_object
from oovpipe.pose.particle_filter import ParticleConfig, ParticleFilter
from oovpipe.pose.steps import steps_for
from oovpipe.tracking import Tracker


def test_the_paper_filter_alone_tracks_the_chair_from_perfect_heatmaps(recording):
    obj = load_object("chair")
    frames = recording("chair", 60)
    pf = ParticleFilter(ParticleConfig(particles=600), steps=())
    ran = []

    class Steps:
        name = "steps"

        def __call__(self, frame, heat, est):
            ran.extend(s.name for s in est.diagnostics.steps)

    results = Tracker.from_parts(obj, OracleHeatmapper(obj), pf, sinks=[Steps()]).run(frames)
    s = summarise(results)["all"]
    assert pf.steps == () and ran == []
    assert s["tracked"] >= 0.95 and s["rot_median_deg"] < 2.0, s


def test_steps_are_composed_by_the_object_and_reported(recording):
    names = {n: [s.name for s in steps_for(load_object(n), None, None)] for n in ("chair", "keyboard", "screen", "chessboard")}
    assert names == {"chair": ["polish"], "keyboard": ["polish", "tilt"], "screen": [],
                     "chessboard": ["twin", "corners", "polish", "tilt", "corners"]}
    assert [s.name for s in steps_for(load_object("chair"), False, None)] == []
    obj = load_object("chair")
    seen = []
    pf = ParticleFilter(ParticleConfig(particles=300))
    tracker = Tracker.from_parts(obj, OracleHeatmapper(obj), pf)
    for f in recording("chair", 5):
        seen.append(tracker(f.image, f.camera, gt=f.gt).diagnostics.steps)
    assert all(len(st) == 1 and st[0].name == "polish" and st[0].rot_deg < 5 for st in seen), seen


class _TwinMixed:
    """Perfect heatmaps of the chessboard with three of its four pairs' maps swapped (tl and br,
    t and b, tr and bl): a network that labels the board as its turned twin does so."""

    def __init__(self, obj):
        self.oracle, self.obj = OracleHeatmapper(obj), obj
        self.s, self.N, self.keypoint_names = self.oracle.s, self.oracle.N, self.oracle.keypoint_names

    def __call__(self, frame, A=None):
        from dataclasses import replace

        heat = self.oracle(frame, A)
        perm = list(range(len(self.obj.keypoints)))
        for i in (0, 1, 2):
            j = self.obj.symmetry[i]
            perm[i], perm[j] = j, i
        return replace(heat, maps=heat.maps[perm])


def test_the_twin_step_reads_a_point_with_its_twin_and_keeps_the_tracks_twin(recording):
    """On twin-mixed maps the filter with the polish alone turns to the board's twin (measured:
    0% tracked, median rotation error 180 deg); with the twin's step before it (each map read with
    its twin's, the track keeping its own twin) it tracks the board (100%)."""
    from oovpipe.pose.steps.polish import Polish
    from oovpipe.pose.steps.twin import Twin

    obj = load_object("chessboard")
    frames = recording("chessboard", 20)
    tracked = {}
    for name, steps in (("alone", (Polish("always"),)), ("twin", (Twin(), Polish("always")))):
        pf = ParticleFilter(ParticleConfig(particles=300), steps=steps)
        results = Tracker.from_parts(obj, _TwinMixed(obj), pf, init="gt").run(frames)
        tracked[name] = summarise(results)["all"]["tracked"]
    assert tracked["twin"] >= 0.95 and tracked["alone"] <= 0.5, tracked


def test_the_twin_step_turns_an_estimate_that_flipped_back_to_the_tracks_twin():
    from types import SimpleNamespace

    import cv2
    import numpy as np

    from oovpipe.geometry import Pose, rotation_deg
    from oovpipe.pose.steps.twin import Twin
    from oovpipe.pose.symmetry import twin

    obj = load_object("chessboard")
    last = Pose(cv2.Rodrigues(np.array([0.2, -0.1, 0.3]))[0] @ np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 0.6]))
    filt, ctx = SimpleNamespace(obj=obj, last=last), SimpleNamespace(reinit=False)
    assert rotation_deg(Twin()(filt, ctx, twin(last, obj)).R, last.R) < 1e-3
    assert Twin()(filt, ctx, last) is last
    assert Twin()(filt, SimpleNamespace(reinit=True), twin(last, obj)) is None
