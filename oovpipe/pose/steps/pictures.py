"""The estimate polished on the object's picture textures aligned to the image (``pose/picture.py``):
where a close-up shows a face but little of its outline, the face's picture holds the pose."""

from __future__ import annotations

from dataclasses import dataclass, field

from oovpipe.geometry import Pose
from oovpipe.pose.picture import picture_polish, wholly_in_view
from oovpipe.pose.steps import FilterStep


@dataclass
class PicturePolish(FilterStep):
    """Starts from the frame's estimate and, where that does not align, from the last frame's
    aligned pose (in a deep close-up the heatmaps may carry the estimate beyond the alignment's
    reach while the object itself moved little). With ``picture.when = "partial"`` it runs only
    while part of the object is out of the frame (with all of it in view its outline holds the
    pose, and the pictures would cost their time for little)."""

    name: str = "pictures"
    _last: Pose | None = field(default=None, repr=False)

    def __call__(self, filt, ctx, pose: Pose) -> Pose | None:
        if ctx.reinit:
            self._last = None
        if ctx.settled:
            return None
        cfg = filt.cfg.picture
        if cfg.when == "partial" and wholly_in_view(filt.camera, filt.obj, pose):
            self._last = None
            return None
        fit = picture_polish(ctx.frame.image, filt.camera, filt.obj, pose, cfg)
        if not fit.points and self._last is not None:
            fit = picture_polish(ctx.frame.image, filt.camera, filt.obj, self._last, cfg)
        if not fit.points or (cfg.keep_score > 0
                              and filt.score(ctx.heat, fit.pose) < cfg.keep_score * filt.score(ctx.heat, pose)):
            self._last = None
            return None
        self._last = fit.pose
        return fit.pose
