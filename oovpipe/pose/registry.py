"""The pose stages by name: adding one is a class and a dict entry."""

from oovpipe.pose.optimiser import Optimiser
from oovpipe.pose.particle_filter import ParticleFilter
from oovpipe.pose.pnp import PnPFromPeaks

TRACKERS = {"particle": ParticleFilter, "optimise": Optimiser, "pnp": PnPFromPeaks}
