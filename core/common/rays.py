"""Embree through embreex: one BVH over the input triangles and batched float32 queries."""
import collections
import threading
import uuid

import numpy as np
from embreex import mesh_construction, rtcore_scene

from .arrays import row_dot


def lift(scene):
    """The offset that lifts a ray's origin off its surface in scene (RayCaster.eps)."""
    return 2e-5 * max(scene.extent, 1e-12)


class RayCaster:
    """One Embree BVH over a core.Scene's valid triangles and its mirrors and glass (vertices
    as float32), and batched
    queries on it: intersect (the nearest hit of each ray: triangle, barycentric u, v,
    distance, and optionally which side it hit) and visible (occlusion within a distance).
    Rays go in as origins and directions (n, 3), converted to float32 (a batch's copy),
    and results come out as (n,) arrays; triangle indices are the scene's, -1 for a miss.

    eps is the offset that lifts a ray's origin off the surface it leaves: 2e-5 x the
    scene's extent, so it scales with the scene and stays above float32 rounding there.

    Thread-safety: the BVH is built here, on the constructing thread; after that any number
    of threads may query at once. embreex releases the GIL while it traces, so queries from
    run_chunks' worker threads run in parallel."""

    def __init__(self, scene):
        self._scene = scene
        self._token = uuid.uuid4().hex  # names this BVH in other processes' caches (__reduce__)
        self._embree = rtcore_scene.EmbreeScene()
        keep = np.flatnonzero(scene.occluders)
        # None when every triangle is in the BVH: primitive ids are then triangle ids
        self._tri_of_prim = None if len(keep) == len(scene.valid) else keep
        verts = scene.vertices.astype(np.float32)
        mesh_construction.TriangleMesh(self._embree, verts, scene.triangles[keep].astype(np.int32))
        # offset that lifts ray origins off their surface: relative to the scene's size
        self.eps = lift(scene)
        # embreex commits the scene (builds the BVH) on its first query and is not guarded
        # against two threads doing that at once: make the first query here, on one thread
        one = np.zeros((1, 3), np.float32)
        self._embree.run(one, one + np.float32(1), output=1)

    def __reduce__(self):
        # another process (a cluster's worker) builds its own BVH of the scene, once
        return _caster_for, (self._token, self._scene)

    def intersect(self, origins, dirs, facing=False, far=None):
        """Nearest hits of rays origins, dirs (n, 3): triangle (n,) int64 or -1, u, v (n,)
        float32 and distance (n,) float32 (in units of each direction's length), and with
        facing=True also (n,) dirs . (unnormalised front normal of the hit): negative where
        the ray met the front side. far (n,) limits each ray's reach (hits beyond it are
        misses)."""
        origins, dirs = _batch(origins, dirs)
        kw = {} if far is None else dict(dists=_per_ray(np.minimum(far, 1e30), len(dirs)))
        out = self._embree.run(origins, dirs, output=1, **kw)
        prim = out["primID"]
        if self._tri_of_prim is None:
            tri = prim.astype(np.int64)
        else:
            hit = prim >= 0
            tri = np.full(len(prim), -1, np.int64)
            tri[hit] = self._tri_of_prim[prim[hit]]
        if not facing:
            return tri, out["u"], out["v"], out["tfar"]
        # embree's Ng points the way of the right-hand-rule normal (checked in the tests)
        return tri, out["u"], out["v"], out["tfar"], row_dot(dirs, out["Ng"])

    def visible(self, origins, dirs, dists):
        """(n,) bool: True where nothing blocks the ray origins, dirs (n, 3) within dists
        (n,) (infinite: unbounded)."""
        origins, dirs = _batch(origins, dirs)
        d = _per_ray(np.where(np.isfinite(dists), dists, 1e30), len(dirs))
        occ = self._embree.run(origins, dirs, dists=d, query="OCCLUDED")
        return occ == -1


def _batch(origins, dirs):
    """origins, dirs as contiguous float32 (n, 3). embreex reads them unchecked (no bounds
    checks, a one-row dirs broadcast): a mismatch would read past an array, so it is refused."""
    origins = np.ascontiguousarray(origins, np.float32)
    dirs = np.ascontiguousarray(dirs, np.float32)
    if origins.ndim != 2 or origins.shape[1] != 3 or dirs.shape != origins.shape:
        raise ValueError(f"rays need origins and directions of one shape (n, 3), got {origins.shape} and {dirs.shape}")
    return origins, dirs


def _per_ray(values, n):
    """values as a fresh contiguous float32 (n,): embreex writes each ray's distance into it."""
    values = np.array(values, np.float32).reshape(-1)
    if len(values) != n:
        raise ValueError(f"rays need one distance each: {len(values)} for {n} rays")
    return values


_casters = collections.OrderedDict()  # token -> RayCaster built in this process from a pickled one
_casters_lock = threading.Lock()


def _caster_for(token, scene):
    """The RayCaster a pickled one stands for, built once per process (the last few kept)."""
    with _casters_lock:
        caster = _casters.get(token)
        if caster is None:
            caster = RayCaster(scene)
            caster._token = token
            _casters[token] = caster
            while len(_casters) > 4:
                _casters.popitem(last=False)
        return caster
