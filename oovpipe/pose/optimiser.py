"""``optimise``: the paper's second tracker. Cost images C_i = -log of the normalised, smoothed
heatmaps; Phi(R, t) = sum_i C_i(p^s_i) minimised from the previous pose (first frame: PnP from
peaks) with damped Newton steps on analytic derivatives (cost-image derivatives times the
projection Jacobian), coarse to fine: heavy smoothing first for long-range support, then less.
The eps added before the log is about a map's peak, so that no point costs much more than
log 2 above a perfect hit: one wrong or missing mode cannot drag the pose."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from oovpipe.estimate import Diagnostics, Estimate
from oovpipe.frame import Frame
from oovpipe.geometry import Camera, Pose, quat_from_rotvec, quat_to_matrix
from oovpipe.heatmaps.base import Heatmaps, bilinear_cells, framed_cells, padded_maps
from oovpipe.objects import ObjectModel
from oovpipe.pose.pnp import PnPConfig, pose_from_heatmaps


@dataclass(frozen=True)
class OptimiserConfig:
    blur_sigmas: tuple[float, ...] = (8.0, 3.0, 0.0)   # heatmap px at M = 128: coarse to fine, first frame
    track_sigmas: tuple[float, ...] = (1.0,)           # from the previous frame's pose
    iterations: int = 15
    tol: float = 1e-5               # stop when a step lowers Phi by less than this fraction of it
    eps: float = 1e-2               # added to the normalised maps (peak ~1e-2 at sigma 4): bounds each point's cost
    lost_score: float = 0.05
    lost_frames: int = 5
    off_canvas: bool = True    # weak maps say "off the canvas": cost an off-canvas point by that
    edge_band: float = 6.0     # ... or by the cheapest cost this near the canvas edge (heatmap px at M = 128;
                               # s < 1 maps; the cost counterpart of ``Heatmaps.framed_off``)


def per_map(op, maps: np.ndarray) -> np.ndarray:
    """An OpenCV image operation on every map of [n x M x M] at once, the maps as the channels of
    one image (half the time of one call per map); more channels than OpenCV takes in turns."""
    out = []
    for i in range(0, len(maps), 512):
        x = op(np.ascontiguousarray(maps[i:i + 512].transpose(1, 2, 0)))
        out.append(x.reshape(x.shape[:2] + (-1,)).transpose(2, 0, 1))
    return np.ascontiguousarray(np.concatenate(out))


def cost_images(maps: np.ndarray, sigma: float, eps: float, on: np.ndarray | None = None) -> np.ndarray:
    """[n x M x M] heatmaps -> cost images [n x M x M] (their derivatives come from samples, see
    ``PoseCost.derivatives``). ``on``: [n] probability that each point lies on the canvas (the maps
    are scaled by it)."""
    m = maps.astype(np.float32, copy=False)
    if sigma > 0:
        m = per_map(lambda x: cv2.GaussianBlur(x, (0, 0), sigma), m)
    m = m / np.maximum(m.sum((1, 2), keepdims=True), 1e-12)
    if on is not None:
        m = m * on[:, None, None].astype(np.float32)
    return -np.log(m + eps)


def downsampled(heat: Heatmaps, factor: int) -> Heatmaps:
    """The same heatmaps on a grid ``factor`` times coarser (area average): a heavily smoothed
    cost needs no fine grid, and blurring the small maps is ``factor**2`` times cheaper."""
    if factor <= 1:
        return heat
    M = heat.M // factor
    maps = heat.maps[:, :M * factor, :M * factor]    # (OpenCV's area resize takes at most 4 channels here)
    small = maps.reshape(len(maps), M, factor, M, factor).mean((2, 4), dtype=np.float32)
    return Heatmaps(np.ascontiguousarray(small), heat.s, heat.N, heat.A)


class PoseCost:
    """Phi, its gradient and a Gauss-Newton-style Hessian in 6 parameters around a base pose: a
    rotation vector (rad) about the object centre, in camera axes, and a translation in object
    diameters. Every derivative is analytic: cost-image derivatives (sampled bilinearly) times the
    projection Jacobian."""

    def __init__(self, heat: Heatmaps, camera: Camera, obj: ObjectModel, sigma: float, eps: float,
                 off_canvas: bool = True, around: Pose | None = None, edge_band: float = 0.0):
        p_off = heat.off_canvas() if off_canvas else None
        factor = max(1, int(sigma // 2))
        heat = downsampled(heat, factor)
        # the band in this grid's px: an off-canvas point costs the cheapest cost this near the edge beside it
        self.band = int(round(edge_band * heat.M / 128)) if p_off is not None and heat.s < 1 else 0
        self.heat, self.K, self.obj = heat, camera.K, obj
        self.sigma, self.eps, self.p_off = sigma / factor, eps, p_off
        self.G = heat.s * heat.M / heat.N * heat.A[:, :2]  # d(heatmap px) / d(frame px)
        # the derivative stencil: heatmap-px offsets, as frame-px offsets for Heatmaps.sample
        self.offsets = _STENCIL @ np.linalg.inv(self.G).T
        self.lever = obj.keypoints - obj.centre
        self._dt = np.eye(3) * obj.diameter                       # d(X)/d(translation in diameters)
        self.origin = None
        if around is not None and p_off is not None:
            self._windows(around)
        else:
            self._full()

    def _full(self) -> None:
        """The cost images of the whole maps, framed (``Cp``) for ``Heatmaps.sample_padded``."""
        C = cost_images(self.heat.maps, self.sigma, self.eps, on=None if self.p_off is None else 1 - self.p_off)
        if self.p_off is None:
            # cost minus its maximum, so that off the map it reads 0, i.e. the map's highest cost
            self.cmax = C.max(axis=(1, 2))
            C, self.off = C - self.cmax[:, None, None], None
        else:
            # off the map reads -log of the map's off-canvas probability spread over one canvas
            # area (a weak map: cheap off the canvas)
            self.cmax, self.off = np.zeros(len(C)), self._off_cost()
        self.Cp = padded_maps(C, self.off)   # framed once for the many samples of this cost
        _band_frame(self.Cp, self.band, self.heat.M)
        self.origin = None

    def _off_cost(self) -> np.ndarray:
        return (-np.log(self.p_off / self.heat.M**2 + self.eps)).astype(np.float32)

    def _windows(self, around: Pose) -> None:
        """The cost images only in a ``WINDOW``-px square of each framed map around its keypoint's
        projection under ``around``: a refine from there samples little else, and a tenth of
        the pixels to blur and take the log of is most of its time. A sample outside its square
        turns this cost into the whole maps' (``_full``), so the values are those of ``_full``."""
        heat, n = self.heat, len(self.heat.maps)
        M, W, r = heat.M, min(WINDOW, heat.M + 2), _blur_radius(self.sigma)
        _, _, uv = self._project(around)
        _, _, x0, y0 = self._framed(uv)
        ox = np.clip(x0 - (W - 2) // 2, 0, M + 2 - W)
        oy = np.clip(y0 - (W - 2) // 2, 0, M + 2 - W)
        sums = _blurred_sums(heat.maps, self.sigma)
        on = (1 - self.p_off).astype(np.float32)
        Cp = np.empty((n, W, W), np.float32)
        Cp[:] = self._off_cost()[:, None, None]
        for i in range(n):   # rows / columns [a, b) of map i in the window, blurred from [a - r, b + r)
            (ra, rb), (ca, cb) = ((max(o - 1, 0), min(o - 1 + W, M)) for o in (oy[i], ox[i]))
            if ra >= rb or ca >= cb:
                continue
            pa, pb, qa, qb = max(ra - r, 0), min(rb + r, M), max(ca - r, 0), min(cb + r, M)
            m = heat.maps[i, pa:pb, qa:qb].astype(np.float32, copy=False)
            if self.sigma > 0:
                m = cv2.GaussianBlur(m, (2 * r + 1, 2 * r + 1), self.sigma)
            m = m[ra - pa:rb - pa, ca - qa:cb - qa] / np.maximum(sums[i], np.float32(1e-12)) * on[i]
            Cp[i, ra + 1 - oy[i]:rb + 1 - oy[i], ca + 1 - ox[i]:cb + 1 - ox[i]] = -np.log(m + self.eps)
            # a window on the canvas edge holds the band beside its frame (W > band), as ``_full`` frames it
            _band_frame(Cp[i:i + 1], self.band, M, int(ox[i]), int(oy[i]))
        self.cmax, self.Cp, self.origin = np.zeros(n), Cp, (ox, oy)

    def _framed(self, uv: np.ndarray):
        """Frame px [..., n, 2] -> framed heatmap px and their cells (``framed_cells``)."""
        return framed_cells(*self.heat.heatmap_xy(uv), self.heat.M + 2)

    def _sample(self, uv: np.ndarray) -> np.ndarray:
        """The cost at frame px [..., n, 2]: from the windows while every sample is inside its own."""
        if self.origin is None:
            return self.heat.sample_padded(uv, self.Cp)
        ox, oy = self.origin
        xf, yf, x0, y0 = self._framed(uv)
        W = self.Cp.shape[-1]
        if ((x0 < ox) | (x0 > ox + W - 2) | (y0 < oy) | (y0 > oy + W - 2)).any():
            self._full()
            return self.heat.sample_padded(uv, self.Cp)
        return bilinear_cells(self.Cp, xf - ox, yf - oy, x0 - ox, y0 - oy)

    def pose_at(self, base: Pose, x: np.ndarray) -> Pose:
        c, d = self.obj.centre, self.obj.diameter
        dR = quat_to_matrix(quat_from_rotvec(x[:3]))
        R = dR @ base.R
        t = base.R @ c + base.t - R @ c + d * x[3:]
        return Pose(R, t)

    def _project(self, pose: Pose):
        X = pose.apply(self.obj.keypoints)                       # [n x 3] camera frame
        Z = np.maximum(X[:, 2], 1e-6)
        uv = X[:, :2] / Z[:, None] * self.K[[0, 1], [0, 1]] + self.K[:2, 2]
        return X, Z, uv

    def cost(self, pose: Pose) -> float:
        _, _, uv = self._project(pose)
        return float((self._sample(uv[None])[0] + self.cmax).sum())

    def derivatives(self, pose: Pose) -> tuple[float, np.ndarray, np.ndarray]:
        """(Phi, gradient [6], PSD Hessian approximation [6 x 6]) at ``pose`` (x = 0)."""
        X, Z, uv = self._project(pose)
        # Bilinear interpolation commutes with shifts, so central differences of the sampled cost
        # at +-1 and +-2 heatmap px are exactly the sampled np.gradient images (first and
        # second derivatives), without differentiating whole maps.
        v = self._sample(uv[None] + self.offsets[:, None])   # [13 x n]
        c0 = v[0]
        gx, gy = (v[1] - v[2]) / 2, (v[3] - v[4]) / 2
        gxx, gyy = (v[5] - 2 * c0 + v[6]) / 4, (v[7] - 2 * c0 + v[8]) / 4
        gxy = (v[9] - v[10] - v[11] + v[12]) / 4
        fx, fy = self.K[0, 0], self.K[1, 1]
        n = len(Z)
        P = np.zeros((n, 2, 3))                                   # d(frame px) / dX
        P[:, 0, 0], P[:, 0, 2] = fx / Z, -fx * X[:, 0] / Z**2
        P[:, 1, 1], P[:, 1, 2] = fy / Z, -fy * X[:, 1] / Z**2
        v = self.lever @ pose.R.T                                 # R (X_obj - c): the lever of the rotation
        dX = np.empty((n, 3, 6))
        dX[:, :, :3] = -_skew(v)                                  # d(dR v)/d(omega) at 0 = -[v]x
        dX[:, :, 3:] = self._dt
        J = self.G @ (P @ dX)                                     # d(heatmap px) / dx   [n x 2 x 6]
        grad = gx @ J[:, 0] + gy @ J[:, 1]
        Hc = np.stack([np.stack([gxx, gxy], 1), np.stack([gxy, gyy], 1)], 1)   # [n x 2 x 2]
        w, V = np.linalg.eigh(Hc)
        Hc = (V * np.maximum(w, 1e-3)[:, None, :]) @ V.transpose(0, 2, 1)   # keep it positive definite
        JT = J.transpose(0, 2, 1)
        H = (JT @ Hc @ J).sum(0)
        return float((c0 + self.cmax).sum()), grad, H


# offsets (heatmap px) of the samples: centre, +-x, +-y, +-2x, +-2y, and the four diagonals
_STENCIL = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1], [2, 0], [-2, 0], [0, 2], [0, -2],
                     [1, 1], [-1, 1], [1, -1], [-1, -1]], np.float64)


def _band_frame(Cp: np.ndarray, band: int, M: int, ox: int = 0, oy: int = 0) -> None:
    """In place: the framed cost images ``Cp`` [k x W x W] (a window at framed px (ox, oy) of maps
    framed to M + 2; the whole of them by default) with their 1-px frame lowered to the cheapest
    cost within ``band`` px inside the canvas edge beside it, where the window holds that edge."""
    W = Cp.shape[-1]
    b = min(band, M)
    if b <= 0:
        return
    r = slice(max(0, 1 - oy), min(W, M + 1 - oy))   # the window's rows / columns on the canvas
    c = slice(max(0, 1 - ox), min(W, M + 1 - ox))
    if oy == 0:
        np.minimum(Cp[:, 0, c], Cp[:, 1:1 + b, c].min(1), out=Cp[:, 0, c])
    if oy + W == M + 2:
        np.minimum(Cp[:, -1, c], Cp[:, -1 - b:-1, c].min(1), out=Cp[:, -1, c])
    if ox == 0:
        np.minimum(Cp[:, r, 0], Cp[:, r, 1:1 + b].min(2), out=Cp[:, r, 0])
    if ox + W == M + 2:
        np.minimum(Cp[:, r, -1], Cp[:, r, -1 - b:-1].min(2), out=Cp[:, r, -1])


def _skew(v: np.ndarray) -> np.ndarray:
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2], S[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    S[..., 1, 0], S[..., 2, 0], S[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return S


WINDOW = 40   # framed heatmap px of each map's square in ``PoseCost._windows``


def _blur_radius(sigma: float) -> int:
    """The kernel radius OpenCV's ``GaussianBlur`` picks for a float image (ksize 0)."""
    return 0 if sigma <= 0 else (int(np.round(sigma * 8 + 1)) | 1) // 2


@functools.lru_cache(maxsize=8)
def _blur_weights(M: int, sigma: float) -> np.ndarray:
    """[M x M]: how much each pixel adds to the sum of its map blurred as ``cost_images`` blurs
    (the border reflected, 101), so that a map's blurred sum needs no blurred map."""
    r = _blur_radius(sigma)
    if r == 0:
        return np.ones((M, M))
    g = cv2.getGaussianKernel(2 * r + 1, sigma, cv2.CV_64F)[:, 0]
    w = np.zeros(M)
    for i in range(M):
        for k in range(-r, r + 1):
            j = abs(i + k)
            w[2 * (M - 1) - j if j > M - 1 else j] += g[k + r]
    return np.outer(w, w)


def _blurred_sums(maps: np.ndarray, sigma: float) -> np.ndarray:
    """[n]: the sum of each map [n x M x M] after ``cost_images``' blur."""
    return np.einsum("nij,ij->n", maps, _blur_weights(maps.shape[-1], float(sigma))).astype(np.float32)


def refine(heat: Heatmaps, camera: Camera, obj: ObjectModel, init: Pose, cfg: OptimiserConfig,
           sigmas: tuple[float, ...] | None = None, prior: np.ndarray | None = None) -> tuple[Pose, float]:
    """Coarse-to-fine minimisation of Phi from ``init`` by damped Newton steps (Levenberg-Marquardt
    on the analytic gradient and PSD Hessian); returns the pose and the final cost.

    ``prior``: [6] precisions of a Gaussian prior centred on ``init`` (rotation vector in rad,
    translation in object diameters): Phi + x^T diag(prior) x / 2, so that directions the heatmaps
    barely constrain (the tilt of a planar target) stay where the caller's estimate put them."""
    p = np.zeros(6) if prior is None else np.asarray(prior, float)
    pose, cost, x = init, np.inf, np.zeros(6)      # x: the summed steps away from init
    for sigma in sigmas or cfg.blur_sigmas:
        f = PoseCost(heat, camera, obj, sigma * heat.M / 128, cfg.eps, cfg.off_canvas, around=pose,
                     edge_band=cfg.edge_band)
        cost, g, H = f.derivatives(pose)
        cost, g, H = cost + 0.5 * p @ x**2, g + p * x, H + np.diag(p)
        lam = 1e-2
        for _ in range(cfg.iterations):
            A = H + lam * (np.diag(np.diag(H)) + 1e-6 * np.trace(H) / 6 * np.eye(6) + 1e-9 * np.eye(6))
            step = -np.linalg.solve(A, g)
            cand = f.pose_at(pose, step)
            c1 = f.cost(cand) + 0.5 * p @ (x + step) ** 2
            if c1 < cost:
                pose, lam, x = cand, max(lam * 0.3, 1e-6), x + step
                done = cost - c1 < cfg.tol * abs(cost) or np.abs(step).max() < 1e-7
                cost, g, H = f.derivatives(pose)
                cost, g, H = cost + 0.5 * p @ x**2, g + p * x, H + np.diag(p)
                if done:
                    break
            else:
                lam *= 10
                if lam > 1e8:
                    break
    return pose, float(cost)


class Optimiser:
    reads_support = False

    def __init__(self, cfg: OptimiserConfig = OptimiserConfig()):
        self.cfg = cfg

    def reset(self, camera: Camera, obj: ObjectModel, init: Pose | None) -> None:
        self.camera, self.obj, self.last, self.weak = camera, obj, init, 0

    def redetect(self, frame: Frame, heat: Heatmaps, previous: Estimate) -> Estimate | None:
        """None: it never reports a collapse; after a loss it starts again from the peaks itself."""
        return None

    def __call__(self, frame: Frame, heat: Heatmaps) -> Estimate:
        from oovpipe.pose.symmetry import symmetrized

        reinit = False
        heat = symmetrized(heat, self.obj)   # a point may show where its twin is: its cost reads either
        if self.last is None:
            self.last, _ = pose_from_heatmaps(heat, frame.camera, self.obj, PnPConfig(), image=frame.image)
            if self.last is None:
                return Estimate(None, 0.0)
            reinit = True
        pose, cost = refine(heat, frame.camera, self.obj, self.last, self.cfg,
                            self.cfg.blur_sigmas if reinit else self.cfg.track_sigmas)
        score = heat.score_at(frame.camera, pose, self.obj.keypoints)
        self.weak = self.weak + 1 if score < self.cfg.lost_score else 0
        lost = self.weak >= self.cfg.lost_frames
        if lost:
            self.weak = 0
            again, _ = pose_from_heatmaps(heat, frame.camera, self.obj, PnPConfig(), image=frame.image)
            pose = again or pose
        self.last = pose
        return Estimate(pose, score, Diagnostics(cost=float(cost)), lost=lost, reinit=reinit)
