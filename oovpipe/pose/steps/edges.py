"""The estimate polished on the image's edges along the mesh's outline and creases
(``pose/edges.py``): the heatmaps bring the pose within a few pixels, the edges the last one."""

from __future__ import annotations

from dataclasses import dataclass, field

from oovpipe.geometry import Pose
from oovpipe.pose.edges import edge_polish, mesh_edges
from oovpipe.pose.steps import FilterStep


@dataclass
class EdgePolish(FilterStep):
    name: str = "edges"
    _edges: tuple = field(default=(None, None), repr=False)   # (mesh, its edges): kept while the mesh is the same

    def __call__(self, filt, ctx, pose: Pose) -> Pose | None:
        if ctx.settled:
            return None
        mesh = filt.obj.mesh
        if self._edges[0] is not mesh:
            self._edges = (mesh, mesh_edges(mesh))
        fit = edge_polish(ctx.frame.image, filt.camera, filt.obj, pose, filt.cfg.edge, self._edges[1])
        if fit.pose is pose or filt.score(ctx.heat, fit.pose) < filt.cfg.edge.keep_score * filt.score(ctx.heat, pose):
            return None
        ctx.edged = True
        return fit.pose
