"""Embree through embreex: one BVH over the input triangles, batched float32 queries, and a
two-thread pool (embreex releases the GIL while it traces)."""
import itertools
import queue
import threading

import numpy as np
from embreex import rtcore_scene, mesh_construction

from .arrays import row_dot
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
        # embreex commits the scene (builds the BVH) on its first query and is not guarded
        # against two threads doing that at once: make the first query here, on one thread
        one = np.zeros((1, 3), np.float32)
        self._embree.run(one, one + np.float32(1), output=1)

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
        return tri, out["u"], out["v"], out["tfar"], row_dot(dirs, out["Ng"])

    def visible(self, origins, dirs, dists):
        """True where nothing blocks the ray within dists."""
        d = np.where(np.isfinite(dists), dists, 1e30).astype(np.float32)
        occ = self._embree.run(np.ascontiguousarray(origins, np.float32),
                               np.ascontiguousarray(dirs, np.float32), dists=d, query="OCCLUDED")
        return occ == -1


def run_chunks(tasks, work, threads, tracker, stage, weight_of=None, span=(0.0, 1.0), grow=None):
    """Run work(task) for each task on `threads` worker threads; results in task order.
    With grow (a threading.Event), one thread fewer until grow is set (another thread
    has a core busy until then).

    The caller's thread keeps reporting progress and polling cancel; workers stop taking
    new chunks as soon as a cancel is seen, so a cancel lands within one chunk's time.
    Workers take the next task index from a shared counter and report through a queue, so
    the caller's thread does O(1) work per finished chunk (concurrent.futures.wait re-arms
    every pending future each time it wakes, and holds the GIL meanwhile)."""
    n = len(tasks)
    results = [None] * n
    if n == 0:
        return results
    weights = [1.0] * n if weight_of is None else [weight_of(t) for t in tasks]
    total = float(sum(weights)) or 1.0
    stop = threading.Event()
    done = queue.SimpleQueue()
    next_task = itertools.count()
    taken = [0]
    lock = threading.Lock()

    def worker():
        while not stop.is_set():
            with lock:
                k = next(next_task)
                taken[0] = k + 1
            if k >= n:
                return
            try:
                results[k] = work(tasks[k])
            except BaseException as e:  # handed to the caller's thread, which re-raises it
                stop.set()
                done.put((k, e))
                return
            done.put((k, None))

    most = max(1, min(threads, n))
    first = most if grow is None or grow.is_set() else max(1, most - 1)
    pool = [threading.Thread(target=worker, daemon=True) for _ in range(first)]
    for t in pool:
        t.start()
    finished, done_w = 0, 0.0
    try:
        while finished < n:
            if len(pool) < most and grow.is_set() and taken[0] < n:
                pool.append(threading.Thread(target=worker, daemon=True))
                pool[-1].start()
            try:
                k, err = done.get(timeout=0.2 if len(pool) == most else 0.01)
            except queue.Empty:
                k, err = None, None
            if err is not None:
                raise err
            if k is not None:
                finished += 1
                done_w += weights[k]
            tracker.update(stage, span[0] + (span[1] - span[0]) * done_w / total)
            if tracker.cancelled():
                raise Cancelled(f"bake cancelled during {stage}")
    finally:
        stop.set()
        for t in pool:
            t.join()
    return results
