"""Render a camera trajectory into an MCAP recording with ground truth."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from oovpipe.geometry import Camera
from oovpipe.io.mcap_sink import RecordingWriter
from oovpipe.objects import ObjectModel
from oovpipe.synth import backgrounds
from oovpipe.synth.render import RenderConfig, render
from oovpipe.synth.trajectory import GENERATORS

FPS = 30
START_NS = 1_700_000_000_000_000_000  # a fixed epoch so that files are reproducible


def synthesize(obj: ObjectModel, out: Path, trajectory: str = "approach", frames: int = 300, seed: int = 0,
               width: int = 640, height: int = 480, hfov_deg: float = 60.0, pool: str = "test",
               jpeg_quality: int = 60, progress: Callable[[int], None] | None = None,
               closest: float | None = None) -> list[float]:
    """Write ``frames`` frames to ``out``; returns the visible fraction of each frame.

    The background is one test-pool image for the whole sequence (a static scene), and the
    renderer's light and noise are drawn once too, so that frames differ by the camera only.
    """
    rng = np.random.default_rng(seed)
    camera = Camera.from_fov(width, height, hfov_deg)
    poses = GENERATORS[trajectory](obj, frames, rng, **({} if closest is None else {"closest": closest}))
    # the background is out of focus, as behind a close object (and it keeps the files small)
    bg_full = cv2.GaussianBlur(backgrounds.sample(rng, pool, 2 * width, 2 * height), (0, 0), 2.0)
    cfg = RenderConfig(pool=pool, blur_prob=0.0, noise_std=(0.0, 0.0))
    meta = {"object": obj.name, "generator": "oovpipe synth",
            "params": json.dumps({"trajectory": trajectory, "frames": frames, "seed": seed, "width": width,
                                  "height": height, "hfov_deg": hfov_deg, "pool": pool}
                                 | ({} if closest is None else {"closest": closest}), sort_keys=True)}
    vis = []
    with RecordingWriter(out, meta, jpeg_quality=jpeg_quality) as w:
        w.calibration(camera, START_NS)
        for i, pose in enumerate(poses):
            ns = START_NS + i * 1_000_000_000 // FPS
            # the background pans slowly with the camera's heading so the scene is not pasted on
            dx = int((i / max(frames - 1, 1)) * width * 0.5)
            bg = bg_full[height // 2: height // 2 + height, dx: dx + width]
            r = render(obj, camera, pose, np.random.default_rng((seed, i)), cfg, background=bg)
            w.pose(pose, ns)
            w.image(r.image, ns)
            vis.append(r.visible_fraction)
            if progress:
                progress(i)
    return vis
