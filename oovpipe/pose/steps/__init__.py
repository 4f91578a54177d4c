"""The particle filter's object-specific steps, run on each frame's estimate between the paper's
weighing and resampling: what a near-symmetric object, a target's corners, a plane's tilt or 3D
keypoints need beyond the filter. ``steps_for`` composes them per object; a filter given
``steps=()`` is the paper's alone.

A step (``FilterStep``) is ``name`` and ``__call__(filt, ctx, pose) -> Pose | None``: the estimate
after it (the filter moves its cloud along where it changed), or None where it did not run on this
frame; and ``maps(filt, heat) -> Heatmaps``: the frame's heatmaps as the filter weighs them (as
given, unless the step reads them otherwise, as a twin's does). ``ctx`` carries what the steps of
one frame tell each other (``FrameContext``).
"""

from __future__ import annotations

from dataclasses import dataclass

from oovpipe.frame import Frame
from oovpipe.geometry import Pose
from oovpipe.heatmaps.base import Heatmaps


@dataclass
class FrameContext:
    """One frame's state across its steps: ``reinit`` (the filter started afresh on it),
    ``locked`` (the pose rests on a target's corners), ``settled`` (a step fixed the pose: the
    later ones do not run), ``polished`` (the heatmap polish ran), ``edged`` (the edge polish moved
    the estimate)."""

    frame: Frame
    heat: Heatmaps
    reinit: bool
    locked: bool = False
    settled: bool = False
    polished: bool = False
    edged: bool = False
    points: object = None     # the surface points followed from the last frame (``estimate.SurfacePoints``)
    collapsed: bool = False   # (set by the filter: the score collapsed and no re-detection took)


class FilterStep:
    """The contract of a step (see the module): each step's class derives from it."""

    name: str

    def maps(self, filt, heat: Heatmaps) -> Heatmaps:
        """The heatmaps the filter weighs on this frame: as given."""
        return heat

    def __call__(self, filt, ctx: FrameContext, pose: Pose) -> Pose | None:
        raise NotImplementedError


def steps_for(obj, refine: bool | None, corners: bool | None, edges: bool = False,
              pictures: bool = False, points: bool = False) -> tuple[FilterStep, ...]:
    """The steps ``obj`` needs, in order: a near-symmetric object's twin (its maps read with their
    twins'; the track keeps its own twin); a printed target's corners followed from the last frame;
    the Newton polish (``refine``: True, False, or None: always where the keypoints span 3D, for a
    plane while it is partly out of the frame, near a plane never); a plane's other tilt after the
    polish; the target's corner polish; with ``edges``, the polish on the image's edges along the
    mesh, before the Newton polish, which then runs only where the edges did not move the estimate
    (they bring it further), and with ``points`` before them the pose of the surface points followed
    from the last frame; with ``pictures``, the polish on the mesh's pictures last.
    ``corners`` None: when the object has a ``[target]``."""
    from oovpipe.pose.solvers import is_planar
    from oovpipe.pose.steps.corners import CornerFollow, CornerPolish
    from oovpipe.pose.steps.edges import EdgePolish
    from oovpipe.pose.steps.pictures import PicturePolish
    from oovpipe.pose.steps.points import FollowPoints
    from oovpipe.pose.steps.polish import Polish, polish_by_shape
    from oovpipe.pose.steps.tilt import TiltFlip
    from oovpipe.pose.steps.twin import Twin

    on_target = (obj.target_corners is not None) if corners is None else corners
    when = polish_by_shape(obj) if refine is None else ("always" if refine else "never")
    out: list = [Twin()] if obj.symmetry is not None else []
    if on_target:
        out.append(CornerFollow())
    if points:
        out.append(FollowPoints())
    if edges:
        out.append(EdgePolish())
    if when != "never":
        out.append(Polish(when, unless_edged=edges))
        if is_planar(obj.keypoints):
            out.append(TiltFlip())
    if on_target:
        out.append(CornerPolish())
    if pictures:
        out.append(PicturePolish())
    return tuple(out)
