"""Rerun logging: *where* output goes (file, spawned viewer, connection) is chosen by the caller;
this module says *what* is logged. World = object frame (z up), so the object stands still and
the camera moves. Entity tree: world/camera (Transform3D) -> world/camera/image (Pinhole, Image)
-> world/camera/image/{estimate,gt,keypoints}; heatmaps/ (the zoomed-out canvas); world/particles;
metrics/ (scalars)."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import matplotlib
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from scipy.spatial.transform import Rotation

from oovpipe.estimate import Diagnostics, Estimate
from oovpipe.evaluate.tracking import truth
from oovpipe.frame import Frame
from oovpipe.geometry import Camera, Pose, PoseError, project
from oovpipe.heatmaps.base import Heatmaps
from oovpipe.objects import ObjectModel

EST_COLOR = (255, 140, 0)
GT_COLOR = (0, 220, 90)
MAX_PARTICLES_LOGGED = 400


def blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(name="camera image (orange: estimate, green: ground truth)", origin="world/camera/image"),
                rrb.Spatial2DView(name="heatmaps on the zoomed-out canvas", origin="heatmaps"),
            ),
            rrb.Vertical(
                rrb.Spatial3DView(name="object and camera", origin="world"),
                rrb.TimeSeriesView(name="errors", origin="metrics/error"),
                rrb.Horizontal(rrb.TimeSeriesView(name="visible fraction, ESS / particles", origin="metrics/run"),
                               rrb.TimeSeriesView(name="steps that ran: how far each moved the pose (deg)",
                                                  origin="metrics/steps"),
                               rrb.TimeSeriesView(name="frames per second", origin="metrics/fps")),
                row_shares=[3, 2, 2],
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(state="collapsed", timeline="frame", play_state="following"),
        collapse_panels=True,
    )


def open_recording(target: str, path: str | None = None, app_id: str = "oovpipe") -> rr.RecordingStream:
    """``target``: ``save`` (to ``path``), ``spawn`` (a new viewer) or ``connect`` (a running one)."""
    rec = rr.RecordingStream(app_id)
    if target == "save":
        rec.save(path, default_blueprint=blueprint())
    elif target == "spawn":
        rec.spawn(default_blueprint=blueprint())
    else:
        rec.connect_grpc(default_blueprint=blueprint())
    return rec


def project_edges(camera: Camera, pose: Pose, obj: ObjectModel, edges: np.ndarray) -> np.ndarray:
    """Mesh edges in front of the camera as [E x 2 x 2] image segments."""
    Xc = pose.apply(obj.mesh.vertices)
    seg = Xc[edges]                                                   # [E x 2 x 3]
    front = (seg[..., 2] > 0.01).all(1)
    seg = seg[front]
    uv = seg[..., :2] / seg[..., 2:3] * camera.K[[0, 1], [0, 1]] + camera.K[:2, 2]
    return uv


def canvas_image(frame: Frame, heat: Heatmaps) -> np.ndarray:
    """[M x M x 3] uint8: the input image at scale s in the centre, heatmaps (max over points) on top."""
    M, s = heat.M, heat.s
    # frame px -> canvas px is linear (s M/N) A plus the image of the frame origin
    C = s * M / heat.N * heat.A
    C[:, 2] = heat.to_heatmap(np.zeros((1, 2)))[0]
    base = cv2.warpAffine(frame.image, C, (M, M), flags=cv2.INTER_AREA) // 2
    hm = heat.maps.max(0)
    color = cv2.applyColorMap((np.clip(hm, 0, 1) * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)[..., ::-1]
    a = np.clip(hm, 0, 1)[..., None] ** 0.5
    return (base * (1 - a) + color * a).astype(np.uint8)


class RerunLogger:
    """A sink: each frame's image, pose, heatmaps, particles and errors to a Rerun stream."""

    name = "log"

    scalar_batch = 30   # frames between two sends of the scalar series (a live viewer lags by at most this)

    def __init__(self, rec: rr.RecordingStream, obj: ObjectModel, log_heatmaps: bool = True, jpeg_quality: int = 80):
        self.rec, self.obj, self.log_heatmaps, self.q = rec, obj, log_heatmaps, jpeg_quality
        self.edges = obj.mesh.edges()
        self.names = list(obj.keypoint_names)
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        m = obj.mesh
        tri = m.vertices[m.faces].reshape(-1, 3)
        rec.log("world/object", rr.Mesh3D(vertex_positions=tri, triangle_indices=np.arange(len(tri)).reshape(-1, 3),
                                          vertex_colors=np.repeat(m.colors, 3, axis=0)), static=True)
        rec.log("world/object/keypoints", rr.Points3D(obj.keypoints, radii=0.012, colors=(255, 255, 0),
                                                     labels=self.names), static=True)
        self._camera_logged = None
        self.cmap = matplotlib.colormaps["viridis"]   # a copy per lookup: looked up once
        self._series: dict[str, list] = {}   # scalars per entity: (frame, capture ns, value), sent in batches
        self._flushed_at, self._now = 0, (0, 0)
        self._points_shown = False   # surface points are on the image (``log_frame`` clears them on a frame without)

    def _scalar(self, entity: str, value: float) -> None:
        self._series.setdefault(entity, []).append((*self._now, float(value)))

    def flush(self) -> None:
        """Send the scalar series kept since the last flush, as one column batch per entity (one
        message each instead of one per frame and series); ``log_frame`` does it every
        ``scalar_batch`` frames, the owner of the logger once at the end."""
        for entity, rows in self._series.items():
            if rows:
                f, ns, v = zip(*rows, strict=True)
                self.rec.send_columns(entity, indexes=[rr.TimeColumn("frame", sequence=f),
                                                       rr.TimeColumn("capture_time", timestamp=np.array(ns, "datetime64[ns]"))],
                                      columns=rr.Scalars.columns(scalars=v))
        self._series = {}
        self._flushed_at = self._now[0]

    def close(self) -> None:
        self.flush()

    def _jpeg(self, rgb: np.ndarray) -> rr.EncodedImage:
        # OpenCV's encoder is ~3x faster than the PIL path behind rr.Image(...).compress() (rerun 0.41)
        ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, self.q])
        return rr.EncodedImage(contents=buf.tobytes(), media_type="image/jpeg")

    def _pinhole(self, entity: str, camera: Camera, with_plane: float | None = None) -> None:
        self.rec.log(entity, rr.Pinhole(image_from_camera=camera.K, resolution=[camera.width, camera.height],
                                        camera_xyz=rr.ViewCoordinates.RDF,
                                        image_plane_distance=with_plane or 0.2 * self.obj.diameter))

    def __call__(self, frame: Frame, heat: Heatmaps, est: Estimate) -> None:
        err, vis = truth(frame, est.pose, self.obj)
        self.log_frame(frame, heat, est.pose, est.diagnostics, err, vis, est.timings, lost=est.lost)

    def log_frame(self, frame: Frame, heat: Heatmaps | None, est_pose: Pose | None, diag: Diagnostics,
                  err: PoseError | None, visible: float | None, timings: dict[str, float], lost: bool = False) -> None:
        rec = self.rec
        rec.set_time("frame", sequence=frame.index)
        rec.set_time("capture_time", timestamp=np.datetime64(int(frame.timestamp), "ns"))
        self._now = (frame.index, int(frame.timestamp))
        cam = frame.camera
        if self._camera_logged is not cam:
            self._pinhole("world/camera/image", cam)
            if frame.gt is not None:
                self._pinhole("world/gt_camera/image", cam, 0.1 * self.obj.diameter)
            self._camera_logged = cam
        rec.log("world/camera/image", rr.EncodedImage(contents=frame.jpeg, media_type="image/jpeg")
                if frame.jpeg is not None else self._jpeg(frame.image))
        if est_pose is not None:
            T = est_pose.inverse()  # camera in the object (world) frame
            rec.log("world/camera", rr.Transform3D(translation=T.t, mat3x3=T.R))
            rec.log("world/camera/image/estimate",
                    rr.LineStrips2D(project_edges(cam, est_pose, self.obj, self.edges), colors=EST_COLOR, radii=1.5))
        if frame.gt is not None:
            T = frame.gt.inverse()
            rec.log("world/gt_camera", rr.Transform3D(translation=T.t, mat3x3=T.R))
            rec.log("world/camera/image/gt",
                    rr.LineStrips2D(project_edges(cam, frame.gt, self.obj, self.edges), colors=GT_COLOR, radii=1.0))
        if heat is not None:
            # the s of the network whose maps the canvas shows, and how many networks ran (2: s1's support)
            self._scalar("metrics/run/heatmap_s", heat.s)
            self._scalar("metrics/run/networks", 1 + len(heat.support))
            peaks, conf = heat.peaks()
            rec.log("world/camera/image/keypoints",
                    rr.Points2D(peaks, radii=4, labels=self.names,
                                colors=np.c_[np.full((len(conf), 2), (255, 60)), (np.clip(conf, 0, 1) * 255)].astype(np.uint8)))
            if self.log_heatmaps:
                rec.log("heatmaps/canvas", self._jpeg(canvas_image(frame, heat)))
                hp = heat.to_heatmap(peaks)
                rec.log("heatmaps/peaks", rr.Points2D(hp, radii=1.5, labels=self.names, colors=(0, 200, 255)))
                corners = heat.to_heatmap(np.array([[-0.5, -0.5], [cam.width - 0.5, -0.5], [cam.width - 0.5, cam.height - 0.5],
                                                    [-0.5, cam.height - 0.5], [-0.5, -0.5]]))
                rec.log("heatmaps/frame_outline", rr.LineStrips2D([corners], colors=(255, 255, 255), radii=0.5))
                if frame.gt is not None:
                    rec.log("heatmaps/truth", rr.Points2D(heat.to_heatmap(project(cam, frame.gt, self.obj.keypoints)),
                                                          radii=1.0, colors=GT_COLOR))
        if diag.points is not None:   # the surface points followed from the last frame: kept green, the rest red
            pts = diag.points
            colors = np.where(pts.kept[:, None], np.array([[60, 220, 60]]), np.array([[230, 60, 60]])).astype(np.uint8)
            rec.log("world/camera/image/points", rr.Points2D(pts.followed, colors=colors, radii=1.5))
            self._scalar("metrics/points/followed", float(len(pts.followed)))
            self._scalar("metrics/points/kept", float(pts.kept.sum()))
            self._points_shown = True
        elif self._points_shown:   # none this frame: the last frame's are not this one's
            rec.log("world/camera/image/points", rr.Clear(recursive=False))
            self._points_shown = False
        if diag.particles is not None:
            t, q, w = diag.particles.t, diag.particles.q, diag.particles.weights
            sel = np.argsort(w)[-MAX_PARTICLES_LOGGED:]
            R = Rotation.from_quat(q[sel]).as_matrix()
            centres = -np.einsum("pji,pj->pi", R, t[sel])              # camera centres, object frame
            ww = w[sel] / max(w[sel].max(), 1e-12)
            colors = (self.cmap(ww)[:, :3] * 255).astype(np.uint8)
            rec.log("world/particles", rr.Points3D(centres, colors=colors, radii=0.004))
        if err is not None:
            self._scalar("metrics/error/rotation_deg", err.rot_deg)
            self._scalar("metrics/error/translation_pct", err.trans_pct)
            self._scalar("metrics/error/reprojection_px", min(err.reproj_px, 1000.0))
        if visible is not None:
            self._scalar("metrics/run/visible_fraction", visible)
        if diag.particles is not None:
            self._scalar("metrics/run/ess_fraction", diag.particles.ess / len(diag.particles.weights))
        for s in diag.steps:   # which object-specific steps ran, and how far each moved the pose
            self._scalar(f"metrics/steps/{s.name}_deg", s.rot_deg)
        if diag.steps:
            rec.log("steps", rr.TextLog(f"frame {frame.index}: " + ", ".join(
                f"{s.name} moved {s.rot_deg:.2f} deg, {1000 * s.trans_m:.1f} mm" for s in diag.steps), level="DEBUG"))
        total = timings.get("frame") or timings.get("heatmaps", 0.0) + timings.get("pose", 0.0)
        if total > 0:
            self._scalar("metrics/fps/pipeline", 1.0 / total)
        if frame.index - self._flushed_at >= self.scalar_batch:
            self.flush()
        if lost:
            rec.log("events", rr.TextLog(f"frame {frame.index}: track lost, re-initialising", level="WARN"))


class RerunSink:
    """A sink that logs every frame to Rerun: to the .rrd file ``path`` (written as ``path.part``
    and renamed when closed, so a file under the final name is always whole), or with ``spawn``
    to a new viewer, with ``connect`` to a running one. ``heatmaps``: log the maps too;
    ``background``: encode and log in a thread of its own, beside the next frame's work."""

    def __init__(self, path: str | Path | None = None, *, spawn: bool = False, connect: bool = False,
                 heatmaps: bool = True, background: bool = False):
        if (path is None) == (not (spawn or connect)) or (spawn and connect):
            raise ValueError("give a path, spawn=True or connect=True (one of them)")
        self.path = None if path is None else Path(path)
        self.spawn, self.connect, self.heatmaps, self.background = spawn, connect, heatmaps, background
        self.stream = self.logger = None

    @property
    def name(self) -> str:
        return self.logger.name if self.logger is not None else RerunLogger.name

    def open(self, obj: ObjectModel) -> None:
        """Start the stream and log the object (the tracker calls this when the sink is attached)."""
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.stream = open_recording("save", str(self.path) + ".part")
        else:
            self.stream = open_recording("spawn" if self.spawn else "connect")
        self.logger = RerunLogger(self.stream, obj, log_heatmaps=self.heatmaps)
        if self.background:
            from oovpipe.tracking import Background

            self.logger = Background(self.logger)

    def __call__(self, frame: Frame, heat: Heatmaps, est: Estimate) -> None:
        self.logger(frame, heat, est)

    def close(self) -> None:
        """Log every frame handed over (also after a second Ctrl-C), flush, and finish the file."""
        if self.stream is None:
            return
        try:
            while True:
                try:
                    self.logger.close()
                    break
                except KeyboardInterrupt:
                    continue
        finally:
            self.stream.flush()
            self.stream.disconnect()
            self.stream = None
            if self.path is not None:
                os.replace(str(self.path) + ".part", self.path)
