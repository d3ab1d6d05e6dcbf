"""Embree through embreex: one BVH over the input triangles, batched float32 queries, and a
two-thread pool (embreex releases the GIL while it traces)."""
import concurrent.futures as cf
import threading

import numpy as np
from embreex import rtcore_scene, mesh_construction

from .progress import Cancelled


class RayCaster:
    def __init__(self, scene):
        self._embree = rtcore_scene.EmbreeScene()
        keep = np.flatnonzero(scene.valid)
        # None when every triangle is in the BVH: primitive ids are then triangle ids
        self._tri_of_prim = None if len(keep) == len(scene.valid) else keep
        verts = scene.vertices.astype(np.float32)
        mesh_construction.TriangleMesh(self._embree, verts, scene.triangles[keep].astype(np.int32))
        # offset that lifts ray origins off their surface: relative to the scene's size
        self.eps = 2e-5 * max(scene.extent, 1e-12)

    def intersect(self, origins, dirs, facing=False, far=None):
        """Nearest hits: (triangle or -1, u, v, distance), and with facing=True also
        dirs . (unnormalised front normal of the hit): its sign says which side was hit.
        far (n,) limits each ray's reach (hits beyond it are misses)."""
        dirs = np.ascontiguousarray(dirs, np.float32)
        kw = {} if far is None else dict(dists=np.ascontiguousarray(np.minimum(far, 1e30), np.float32))
        out = self._embree.run(np.ascontiguousarray(origins, np.float32), dirs, output=1, **kw)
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
        return tri, out["u"], out["v"], out["tfar"], np.einsum("ij,ij->i", dirs, out["Ng"])

    def visible(self, origins, dirs, dists):
        """True where nothing blocks the ray within dists."""
        d = np.where(np.isfinite(dists), dists, 1e30).astype(np.float32)
        occ = self._embree.run(np.ascontiguousarray(origins, np.float32),
                               np.ascontiguousarray(dirs, np.float32), dists=d, query="OCCLUDED")
        return occ == -1


def run_chunks(tasks, work, threads, tracker, stage, weight_of=None, span=(0.0, 1.0)):
    """Run work(task) for each task on a thread pool, in order of results by task index.

    The caller's thread keeps reporting progress and polling cancel; workers stop taking
    new chunks as soon as a cancel is seen, so a cancel lands within one chunk's time."""
    stop = threading.Event()
    results = [None] * len(tasks)
    weights = [1.0] * len(tasks) if weight_of is None else [weight_of(t) for t in tasks]
    total = float(sum(weights)) or 1.0

    def guarded(k):
        if stop.is_set():
            return k, None
        return k, work(tasks[k])

    done_w = 0.0
    with cf.ThreadPoolExecutor(max_workers=max(1, threads)) as pool:
        pending = {pool.submit(guarded, k) for k in range(len(tasks))}
        try:
            while pending:
                finished, pending = cf.wait(pending, timeout=0.2, return_when=cf.FIRST_COMPLETED)
                for f in finished:
                    k, r = f.result()
                    results[k] = r
                    done_w += weights[k]
                tracker.update(stage, span[0] + (span[1] - span[0]) * done_w / total)
                if tracker.cancelled():
                    stop.set()
                    for f in pending:
                        f.cancel()
                    raise Cancelled(f"bake cancelled during {stage}")
        except BaseException:
            stop.set()
            for f in pending:
                f.cancel()
            raise
    return results
