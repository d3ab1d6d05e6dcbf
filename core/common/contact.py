"""Contact: which points of a surface lie pressed against another one (a box standing on a
floor, a book on a table, a cabinet against a wall). Rays from such a point start a lift
off its face, which is already on the far side of the touching surface: they see what lies
behind it (the sky under a floor) where Cycles, whose rays start right at the point, sees
the touching surface itself and no light. Pressed points take no light at all.

A point is pressed where another surface, facing it, lies within CONTACT_LIFTS ray lifts of
it along its normal: a face lying flat on another, or a hoof or a ball's lowest point resting
on a floor. Rays cannot tell two coincident surfaces apart, so the test is made against a BVH
of every triangle pushed a little along its own normal: a point's own face and its
neighbours move behind it, a touching face moves in front of it, and one short ray along -n
from the point finds it.

Two faces back to back (the shared wall of two rooms modelled side by side, each room facing
in) meet that test as well: coincident with opposite normals, they are locally the same as a
box's bottom on a floor. What tells them apart is what the point's own rays start in: a
floor point under a box starts inside the box, and the first surface straight ahead of it is
met from its back; a wall point starts in its room, and meets the room's far wall from its
front. So a touching point counts as pressed only where the first surface straight ahead of
its lifted point is met from its back, or none is met (a box pushed against an outer wall,
its side's rays starting out in the open behind the wall).
"""
import numpy as np
from embreex import mesh_construction, rtcore_scene

from .parallel import machine_threads, run_chunks
from .progress import Tracker
from .rays import RayCaster

# a surface within this many ray lifts (RayCaster.eps) of a point, facing it, touches the point
CONTACT_LIFTS = 4
CHUNK = 1 << 17  # points one thread tests at a time


class Contact:
    """pressed(tri, points) for points on triangles of `scene`; eps is the rays' lift; the
    points are tested on `threads` threads (default: the machine's). caster: the scene's
    RayCaster, for the test of what a touching point starts in (built at the first test if
    not given)."""

    def __init__(self, scene, eps, threads=None, caster=None):
        self.scene = scene
        self._caster = caster
        self.threads = threads or machine_threads()
        self.reach = CONTACT_LIFTS * float(eps)
        self._tris = np.flatnonzero(scene.valid)
        self._embree = None
        self._build()

    def _build(self):
        scene = self.scene
        if len(self._tris):
            n = scene.normal[self._tris]
            pushed = scene.vertices[scene.triangles[self._tris]] + self.reach * n[:, None, :]
            self._embree = rtcore_scene.EmbreeScene()
            mesh_construction.TriangleMesh(self._embree, pushed.reshape(-1, 3).astype(np.float32),
                                           np.arange(3 * len(self._tris), dtype=np.int32).reshape(-1, 3))
            one = np.zeros((1, 3), np.float32)  # commits the BVH here, on one thread
            self._embree.run(one, one + np.float32(1), output=1)

    def release(self):
        """Let the BVH of pushed triangles go until the next pressed() call builds it again:
        at a million triangles it holds 125 MiB, and a bake's last test is long done when
        its corners' gather starts (a lightmap's texels ask again later)."""
        self._embree = None

    def pressed(self, tri, points):
        """(n,) bool: points (n, 3) on the triangles tri (n,) that another surface touches."""
        tri = np.asarray(tri, np.int64)
        out = np.zeros(len(tri), bool)
        if self._embree is None:
            self._build()
        if self._embree is None:
            return out
        ask = np.flatnonzero(self.scene.valid[tri])
        if not len(ask):
            return out

        def work(rows):
            n = self.scene.normal[tri[rows]]
            res = self._embree.run(np.ascontiguousarray(points[rows], np.float32), np.ascontiguousarray(-n, np.float32),
                                   dists=np.full(len(rows), 2 * self.reach, np.float32), output=1)
            prim = res["primID"]
            other = self._tris[np.maximum(prim, 0)]
            # any side that faces the point: a point of a hoof's steep face at the contact, or
            # at the bottom of a groove folded tighter than 90 degrees, starts its rays behind it too
            touched = (prim >= 0) & (np.einsum("ij,ij->i", self.scene.normal[other], n) < 0)
            hit = np.flatnonzero(touched)
            if len(hit):
                touched[hit] = self._enclosed(points[rows[hit]], n[hit])
            return touched

        if self._caster is None:  # built here, on the calling thread, the first time it is needed
            self._caster = RayCaster(self.scene)
        parts = [ask[a:a + CHUNK] for a in range(0, len(ask), CHUNK)]
        out[ask] = np.concatenate(run_chunks(parts, work, self.threads, Tracker(), "contact", local=True))
        return out

    def _enclosed(self, points, normals):
        """(n,) bool: whether the first surface straight ahead of each point (n, 3), lifted
        off its face as its rays are, along its normal (n, 3), is met from its back, or none
        is met."""
        c = self._caster
        n = np.asarray(normals, np.float64)
        tri, _, _, _, facing = c.intersect(np.asarray(points, np.float64) + c.eps * n, n, facing=True)
        return (tri < 0) | (facing > 0)
