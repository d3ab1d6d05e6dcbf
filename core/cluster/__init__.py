"""Baking on a Dask cluster: the chunk runs go to the cluster's worker processes, the rest of
the bake (patches, the solve, the write) stays with the caller (docs/CLUSTER.md)."""
from .session import Cluster, ClusterError, connect

__all__ = ["Cluster", "ClusterError", "connect"]
