"""``particle``: the paper's tracker. Particles are (t, q) with q a unit quaternion (xyzw);
weights w = sum_i h_i(p^s_i), the heatmap values at each particle's scaled projections (or a
log-likelihood product); systematic resampling; estimate = weighted mean t and
Markley's weighted quaternion average. Vectorised over particles and points."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oovpipe.errors import UserError
from oovpipe.estimate import Diagnostics, Estimate, Particles, Step
from oovpipe.frame import Frame
from oovpipe.geometry import (
    Camera,
    Pose,
    average_quaternions,
    quat_from_rotvec,
    quat_multiply,
    quat_to_matrix,
    rays_batch,
    rotvec_from_matrix,
)
from oovpipe.heatmaps.base import Heatmaps
from oovpipe.objects import ObjectModel
from oovpipe.pose.appearance import appearance_scores
from oovpipe.pose.edges import EdgeConfig
from oovpipe.pose.optimiser import OptimiserConfig
from oovpipe.pose.picture import PictureConfig
from oovpipe.pose.pnp import PnPConfig, pose_from_heatmaps
from oovpipe.pose.points import PointsConfig
from oovpipe.pose.steps import FrameContext, steps_for
from oovpipe.pose.steps.polish import Polish, polish_by_shape
from oovpipe.pose.target import MIN_CORNERS

WEIGHTINGS = ("sum", "loglik")
MOTIONS = ("random_walk", "constant_velocity")


@dataclass(frozen=True)
class ParticleConfig:
    """Noise scales per frame: translation as a fraction of the object diameter, rotation in deg."""

    particles: int = 1000
    trans_noise: float = 0.02
    rot_noise_deg: float = 2.0
    weighting: str = "sum"
    power: float = 12.0           # weights are raised to this power (1: the paper's plain sum; see
                                  # ``ParticleFilter``)
    motion: str = "random_walk"
    init_trans: float = 0.05      # spread around the initial pose
    init_rot_deg: float = 5.0
    lost_score: float = 0.05      # mean heatmap value at the estimate below which a frame is weak
    lost_frames: int = 5          # this many weak frames in a row: re-initialise
    collapse: float = 0.5         # a score below this share of the recent median: try to re-detect now
    score_window: int = 10        # frames in that median
    refine: bool | None = None    # polish the estimate by the optimiser's Newton steps (None: by the
                                  # keypoints' shape, ``pose.steps.polish.polish_by_shape``)
    off_canvas: bool = True       # an off-canvas projection reads 1 - the map's maximum, not 0
    edge_band: float = 6.0        # ... or the map's evidence this near the canvas edge (heatmap px at
                                  # M = 128; 0: off; see ``Heatmaps.framed_off``)
    refine_prior: float = 0.0     # weight of the motion noise as a prior on the polish (0: none)
    corners: bool | None = None   # polish on a chessboard target's corners in the frame (None: when the object has one)
    edges: bool | None = None     # polish on the image's edges along the mesh (None: the object's [tracking] edges)
    pictures: bool | None = None  # ... then on the mesh's pictures (None: the object's [tracking] pictures)
    points: bool | None = None    # follow points on the mesh's surface from the last frame first (None: [tracking] points)
    seed: int = 0
    polish: OptimiserConfig = OptimiserConfig()   # the polish's Newton steps (``--set polish.iterations=5``)
    pnp: PnPConfig = PnPConfig()                  # the start and re-detection from the heatmaps' peaks
    edge: EdgeConfig = EdgeConfig()               # the edge polish's search (``--set edge.search_px=15``)
    picture: PictureConfig = PictureConfig()      # the picture polish's alignment (``--set picture.min_ncc=0.8``)
    point: PointsConfig = PointsConfig()          # the surface points' search (``--set point.min_points=20``)

    def __post_init__(self):
        for name, value, choices in (("weighting", self.weighting, WEIGHTINGS), ("motion", self.motion, MOTIONS)):
            if value not in choices:
                raise UserError(f"particle tracker: {name} {value!r}; choose one of {', '.join(choices)}")
        if self.particles < 1:
            raise UserError(f"particle tracker: particles {self.particles}; give at least 1")


class ParticleFilter:
    """The paper's tracker. The weight of a particle is its summed heatmap evidence to the power
    ``power``: the sharper the weights, the nearer the weighted mean comes to the best particles,
    and the fewer survive resampling (the power sweep is in docs/experiments.md)."""

    reads_support = True

    def __init__(self, cfg: ParticleConfig = ParticleConfig(), steps: tuple | None = None):
        """``steps``: the object-specific steps (``pose.steps``); None: ``steps_for`` the object at
        ``reset``; ``()``: the paper's filter alone."""
        self.cfg = cfg
        self.rng = np.random.default_rng(cfg.seed)
        self.composed = steps

    def reset(self, camera: Camera, obj: ObjectModel, init: Pose | None) -> None:
        self.camera, self.obj = camera, obj
        # the polish: True always, None per frame (a plane partly out of view), False never
        by_shape = {"always": True, "partial": None, "never": False}[polish_by_shape(obj)]
        self.refine = by_shape if self.cfg.refine is None else self.cfg.refine
        self.corners = (obj.target_corners is not None) if self.cfg.corners is None else self.cfg.corners
        edges = obj.edges if self.cfg.edges is None else self.cfg.edges
        pictures = obj.pictures if self.cfg.pictures is None else self.cfg.pictures
        if pictures and not len(obj.mesh.pictures):
            raise UserError(f"pictures=true: object {obj.name}'s mesh has no picture textures to align; "
                            "drop the setting or give an object with pictures (docs/objects.md)")
        points = obj.points if self.cfg.points is None else self.cfg.points
        self.steps = (steps_for(obj, self.cfg.refine, self.corners, edges, pictures, points) if self.composed is None
                      else self.composed)
        self.t = self.q = None
        self._R, self._R_of = None, None   # rotation matrices of the particles, for the q they are of
        self.velocity = (np.zeros(3), np.zeros(3))
        self.weak = 0
        self.scores: list[float] = []
        self.last: Pose | None = None
        self.locked = False   # the last pose rested on a target's corners (a given start counts)
        if init is not None:
            self._spread(init, self.cfg.init_trans, self.cfg.init_rot_deg)
            self.locked = self.corners

    def _spread(self, pose: Pose, trans: float, rot_deg: float) -> None:
        P, d = self.cfg.particles, self.obj.diameter
        self.t = pose.t + self.rng.normal(0, trans * d, (P, 3))
        self.q = quat_multiply(quat_from_rotvec(self.rng.normal(0, np.radians(rot_deg), (P, 3))), pose.quat())
        self.w = np.full(P, 1.0 / P)
        self.last = pose

    def _rotations(self) -> np.ndarray:
        """The particles' rotation matrices [P x 3 x 3], computed once per set of quaternions."""
        if self._R_of is not self.q:
            self._R, self._R_of = quat_to_matrix(self.q), self.q
        return self._R

    def _move(self) -> None:
        """Random walk (or constant velocity plus noise), rotations about the object centre."""
        P, d, c = len(self.t), self.obj.diameter, self.obj.centre
        R = self._rotations()
        dv, dw = self.velocity if self.cfg.motion == "constant_velocity" else (np.zeros(3), np.zeros(3))
        qn = quat_multiply(quat_from_rotvec(dw + self.rng.normal(0, np.radians(self.cfg.rot_noise_deg), (P, 3))), self.q)
        Rn = quat_to_matrix(qn)
        # keep the object centre fixed under the rotation noise: t' = t + R c - R' c
        self.t = self.t + ((R - Rn).reshape(3 * P, 3) @ c).reshape(P, 3) + dv + self.rng.normal(0, self.cfg.trans_noise * d, (P, 3))
        self.q = qn
        self._R, self._R_of = Rn, qn

    def _weights(self, heat: Heatmaps) -> np.ndarray:
        x, y, depth = rays_batch(self._rotations(), self.t, self.obj.keypoints)   # [P x n] each
        h = heat.evidence_of_rays(self.camera.K, x, y, self.cfg.off_canvas, self.cfg.edge_band)   # [P x n], or [P x 2n] with a support
        behind = (depth <= 0).any(1)
        if self.cfg.weighting == "sum":
            w = h.sum(1) ** self.cfg.power
        else:
            logw = np.log(h + 1e-3).sum(1)
            w = np.exp(logw - logw.max())
        w[behind] = 0
        return w

    def _shift_cloud(self, old: Pose, new: Pose) -> None:
        """Move every particle by the correction that takes ``old`` to ``new`` (left-multiplied, in camera axes)."""
        dR = new.R @ old.R.T
        dt = new.t - dR @ old.t
        self.q, self.t = quat_multiply(Pose(dR, np.zeros(3)).quat(), self.q), self.t @ dR.T + dt

    def _resample(self, w: np.ndarray) -> np.ndarray:
        """Systematic resampling: P evenly spaced positions from one offset of this filter's
        generator, each taking the particle whose cumulative weight passes it."""
        P = len(w)
        cum = np.cumsum(w)
        cum[-1] = 1.0
        return np.minimum(np.searchsorted(cum, (self.rng.random() + np.arange(P)) / P), P - 1)

    def _redetect(self, frame: Frame, heat: Heatmaps, pose: Pose | None, score: float,
                  on_corners_now: bool = False, margin: float = 2.0) -> tuple[Pose, float] | None:
        """PnP on the peaks of ``heat``; when its pose scores at least ``margin`` times ``score``
        (and above ``lost_score``), and for a target rests on its corners, the particles are
        spread around it: (pose, score), else None. ``on_corners_now``: ``pose`` rests on the corners too (the
        heatmaps fade in an approach, or the frame jumped to another view): the image must then
        look more like the candidate (a lattice turned or shifted also rests on corners)."""
        cand, fit = pose_from_heatmaps(heat, frame.camera, self.obj, self.cfg.pnp, prefer=pose, image=frame.image)
        on_corners = fit.corners >= MIN_CORNERS
        if cand is None or (self.corners and not on_corners):   # a target in view shows its corners
            return None
        if self._score(heat, cand) < max(margin * score, self.cfg.lost_score):
            return None
        if on_corners_now and pose is not None:
            theirs, mine = appearance_scores(frame.image, self.camera, self.obj, [cand, pose])
            if theirs <= mine:
                return None
        self._spread(cand, self.cfg.init_trans, self.cfg.init_rot_deg)
        if self.refine and not on_corners:   # the polish moves the fresh cloud along
            polished = Polish("always")(self, FrameContext(frame, heat, True), cand)
            self._shift_cloud(cand, polished)
            cand = polished
        self.velocity, self.last, self.locked = (np.zeros(3), np.zeros(3)), cand, on_corners
        return cand, self._score(heat, cand)

    def redetect(self, frame: Frame, heat: Heatmaps, previous: Estimate) -> Estimate | None:
        """A second look at a frame whose score collapsed, on other heatmaps of it (the tracker's
        centre square): the re-detected estimate, or None."""
        heat = self._maps(heat)
        found = self._redetect(frame, heat, previous.pose, previous.score)
        if found is None:
            return None
        pose, score = found
        self.scores[-1:] = [score]
        steps = (*previous.diagnostics.steps, Step.between("redetect", previous.pose, pose)) if previous.pose is not None else ()
        return Estimate(pose, score, Diagnostics(Particles(self.t.copy(), self.q.copy(), self.w, float(len(self.w))),
                                                 steps=steps), reinit=True)

    def score(self, heat: Heatmaps, pose: Pose) -> float:
        """The mean heatmap value at the pose's projected keypoints (for the steps)."""
        return self._score(heat, pose)

    def _score(self, heat: Heatmaps, pose: Pose) -> float:
        """The mean heatmap value at the pose's projected keypoints."""
        return heat.score_at(self.camera, pose, self.obj.keypoints)

    def _init_from(self, frame: Frame, heat: Heatmaps) -> bool:
        pose, _ = pose_from_heatmaps(heat, frame.camera, self.obj, self.cfg.pnp, image=frame.image)
        if pose is None:
            return False
        self._spread(pose, self.cfg.init_trans, self.cfg.init_rot_deg)
        return True

    def __call__(self, frame: Frame, heat: Heatmaps) -> Estimate:
        """The paper's filter: predict, weigh, estimate, resample; between the estimate and the
        resampling the object's steps (``self.steps``) and, where the score collapsed, a re-detection."""
        self.camera = frame.camera
        heat = self._maps(heat)
        reinit = self.t is None
        if reinit and not self._init_from(frame, heat):
            return Estimate(None, 0.0)
        if not reinit:
            self._move()                                   # 1. predict
        w, ess = self._weigh(heat)                         # 2. weigh
        pose = self._mean(w)                               # 3. estimate
        ctx = FrameContext(frame, heat, reinit)
        pose, steps = self._run_steps(ctx, pose)
        pose, score, found = self._check(ctx, pose, steps)
        if found:   # re-detected: the cloud was spread afresh around the pose
            w, ess, reinit = self.w, float(len(self.w)), True
        diag = Diagnostics(particles=Particles(self.t.copy(), self.q.copy(), w, float(ess)), steps=tuple(steps),
                           points=ctx.points)
        if not found:
            self._resample_cloud(w)                        # 4. resample
            self.locked = ctx.locked
        lost = self._follow(frame, heat, pose, score, ctx.locked)
        return Estimate(pose, score, diag, lost=lost, reinit=reinit, collapsed=ctx.collapsed)

    def _maps(self, heat: Heatmaps) -> Heatmaps:
        """The frame's heatmaps as the steps have the filter read them (a twin's: each map with its twin's)."""
        for step in self.steps:
            heat = step.maps(self, heat)
        return heat

    def _weigh(self, heat: Heatmaps) -> tuple[np.ndarray, float]:
        """The particles' normalised weights (uniform where none has evidence) and their ESS."""
        w = self._weights(heat)
        total = w.sum()
        w = np.full(len(w), 1.0 / len(w)) if not np.isfinite(total) or total <= 0 else w / total
        return w, float(1.0 / np.sum(w**2))

    def _mean(self, w: np.ndarray) -> Pose:
        """The weighted mean pose of the cloud."""
        return Pose.from_quat(average_quaternions(self.q, w), w @ self.t)

    def _run_steps(self, ctx: FrameContext, pose: Pose) -> tuple[Pose, list[Step]]:
        """Each of the object's steps in turn on the estimate, the cloud moved along by each change."""
        ran = []
        for step in self.steps:
            new = step(self, ctx, pose)
            if new is None:
                continue
            ran.append(Step.between(step.name, pose, new))
            if new is not pose:
                self._shift_cloud(pose, new)
                pose = new
        return pose, ran

    def _check(self, ctx: FrameContext, pose: Pose, steps: list[Step]) -> tuple[Pose, float, bool]:
        """(pose, score, re-detected). Where the score collapsed (a cut, the next photo), PnP on this
        frame's peaks re-detects the object, taken when it explains the heatmaps clearly better. A
        pose on a target's own corners stands while the heatmaps fade (an approach) and is questioned
        only when they no longer see the object there at all (a jump to another view)."""
        score = self._score(ctx.heat, pose)
        recent = np.median(self.scores) if self.scores else None
        weak = score < self.cfg.lost_score
        fell = recent is not None and score < self.cfg.collapse * recent
        unlocked = self.locked and not ctx.locked   # the corners followed so far are not there: a jump?
        found = None
        ctx.collapsed = False
        if not ctx.reinit and (weak or unlocked or (fell and not ctx.locked)):
            found = self._redetect(ctx.frame, ctx.heat, pose, score, ctx.locked, margin=1.0 if unlocked else 2.0)
            if found is None:
                ctx.collapsed = True
            else:
                steps.append(Step.between("redetect", pose, found[0]))
                pose, score = found
        self.scores = (self.scores + [score])[-self.cfg.score_window:]
        return pose, score, found is not None

    def _resample_cloud(self, w: np.ndarray) -> None:
        idx = self._resample(w)
        cached = self._R_of is self.q
        self.t, self.q = self.t[idx], self.q[idx]
        if cached:
            self._R, self._R_of = self._R[idx], self.q

    def _follow(self, frame: Frame, heat: Heatmaps, pose: Pose, score: float, locked: bool) -> bool:
        """The velocity, the last pose, and the weak-frame count; True (lost) after ``lost_frames``
        weak frames in a row, when the filter re-initialises from this frame's peaks (and the
        tracker looks at the centre square next frame)."""
        if self.last is not None:
            dR = rotvec_from_matrix(pose.R @ self.last.R.T)
            self.velocity = (pose.t - self.last.t, dR)
        self.last = pose
        self.weak = self.weak + 1 if score < self.cfg.lost_score and not locked else 0
        lost = self.weak >= self.cfg.lost_frames
        if lost:
            self.weak = 0
            if not self._init_from(frame, heat):
                self._spread(pose, 4 * self.cfg.init_trans, 4 * self.cfg.init_rot_deg)
        return lost
