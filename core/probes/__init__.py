"""Light probes: the light arriving at points in space, as L2 spherical harmonics, for
objects that move through a baked scene."""
