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
                     "chessboard": ["corners", "polish", "tilt", "corners"]}
    assert [s.name for s in steps_for(load_object("chair"), False, None)] == []
    obj = load_object("chair")
    seen = []
    pf = ParticleFilter(ParticleConfig(particles=300))
    tracker = Tracker.from_parts(obj, OracleHeatmapper(obj), pf)
    for f in recording("chair", 5):
        seen.append(tracker(f.image, f.camera, gt=f.gt).diagnostics.steps)
    assert all(len(st) == 1 and st[0].name == "polish" and st[0].rot_deg < 5 for st in seen), seen
