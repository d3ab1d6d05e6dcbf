"""Patches: each triangle split into n x n congruent sub-triangles.

The regular split lets a ray hit (triangle, barycentric u, v) be mapped to its patch by
arithmetic alone, so rays are traced against the input triangles, not the patches.
Within a triangle with split n, cell (i, j) has a lower patch with corners
(i, j), (i+1, j), (i, j+1) and, when i + j < n - 1, an upper patch with corners
(i+1, j), (i+1, j+1), (i, j+1), all in units of 1/n of the barycentric (u, v) axes.
"""
import numpy as np

# a triangle smaller than the patch size is one patch; the near field around it (the lengths
# in Patches.width) reaches this many times its longest edge, up to the patch size: the
# window room's 0.35 m triangles under its 0.46 m patch size came out 1.65 % RMS per corner
# at medium with the patch size there, 1.72 % with their own edge; a level of 4 m rooms made
# of 0.3 m triangles, whose patch size from the preset's count is 124 m, took everything in a
# room for near (every corner a gap's, every hit across the room followed)
WIDTH_EDGES = 2.0


def longest_edges(corners):
    """(n,) the longest edge of each of n triangles given by their corners (n, 3, 3)."""
    return np.max(np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2), axis=1)


def cell_areas(scene, n):
    """(T,) the area of each triangle's cells under its split n (T,), before any refinement."""
    return scene.area / np.maximum(n, 1) ** 2


def per_area(area, full, patch_area, fewest):
    """(n,) int64 samples of some kind for patches of area (n,): `full` at half the preset's
    patch area (patch_area) and above; below it `full` x twice the area's share, rounded up to
    `full` over a power of two (so the patches fall into a few classes) and at least `fewest`
    x full. A mesh finer than the preset's patches then takes the preset's samples per unit
    area, not per triangle. patch_area None: `full` everywhere."""
    area = np.asarray(area, np.float64)
    if patch_area is None:
        return np.full(area.shape, int(full), np.int64)
    share = np.clip(2 * area / patch_area, fewest, 1.0)
    halvings = np.floor(-np.log2(share) + 1e-9)
    return np.ceil(full / 2.0 ** halvings).astype(np.int64)


def split_counts(scene, patch_size):
    """Sub-division n per triangle: edges no longer than patch_size, but slivers are not
    cut into more patches than their area needs."""
    longest = longest_edges(scene.vertices[scene.triangles])
    by_edge = np.ceil(longest / patch_size)
    by_area = np.ceil(2 * np.sqrt(2 * scene.area) / patch_size)
    n = np.maximum(1, np.minimum(by_edge, by_area)).astype(np.int64)
    n[~scene.valid] = 0
    return n


def patch_size_for(scene, target_patches):
    """Edge length that gives about target_patches patches (rounding each triangle's split
    up adds patches, so the first guess is corrected once by the count it gives)."""
    target = max(int(target_patches), 1)
    size = float(np.sqrt(4 * scene.total_area / target / np.sqrt(3)))
    for _ in range(2):
        n = split_counts(scene, size)
        count = max(int(np.sum(n * n)), 1)
        size *= np.sqrt(count / target)
    return size


def _local_cells(n):
    """(i, j, upper) for the n^2 patches of one triangle, in local patch order."""
    jj, ii = np.divmod(np.arange(n * n), n)
    low = ii + jj <= n - 1
    up = ii + jj <= n - 2
    i = np.concatenate([ii[low], ii[up]])
    j = np.concatenate([jj[low], jj[up]])
    upper = np.concatenate([np.zeros(low.sum(), bool), np.ones(up.sum(), bool)])
    # order lower (row-major by j) then upper, matching local_index below
    return i, j, upper


def local_index(i, j, upper, n):
    """Local patch number within a triangle of split n (vectorised over arrays)."""
    low_idx = j * n - (j * (j - 1)) // 2 + i
    up_idx = (n * (n + 1)) // 2 + j * (n - 1) - (j * (j - 1)) // 2 + i
    return np.where(upper, up_idx, low_idx)


class Patches:
    """All patches of a scene. Arrays (P, ...):
    tri      - the input triangle each patch belongs to
    uv       - (P, 3, 2) float32 barycentric (u, v) corners within that triangle
    corners  - (P, 3, 3) world positions (held until forget_corners, then made when asked)
    area, normal (front-side normal, the triangle's)
    cell     - (P,) the cell of the triangle's n x n split each patch lies in
    and per triangle: n (split), offset (first cell), corner_patch (T, 3) the patch at each
    triangle corner; edge (T,) float32 the patches' own size on each triangle (patch_size, or
    the triangle's longest edge where that is shorter: a fine mesh's triangles are each a
    patch, far narrower than patch_size), width (T,) float32 the length within which a
    patch's mean light does not stand for a point's (patch_size, or WIDTH_EDGES x the
    triangle's longest edge where that is shorter), patch_width (P,) it per patch. float32,
    as the hit distances they are held against.

    With sub (one split m per cell of the n x n splits, cells numbered as without it), each
    cell is split again into m x m congruent patches the same way, in its own barycentric
    frame (corners 0, 1, 2 as listed in uv): patches where surfaces nearly touch are finer,
    and a hit still finds its patch by arithmetic, cell first, then patch in the cell."""

    def __init__(self, scene, patch_size, n=None, sub=None):
        self.scene = scene
        self.patch_size = float(patch_size)  # the cells' edge, before any sub-split
        n = split_counts(scene, patch_size) if n is None else np.asarray(n, np.int64)
        self.n = n
        counts = n * n
        self.offset = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        tri, uv = _cells(n, self.offset, int(counts.sum()))
        T = len(n)
        cp = np.full((T, 3), -1, np.int64)
        ok = n > 0
        zero = np.zeros(ok.sum(), np.int64)
        nn = n[ok]
        cp[ok, 0] = self.offset[ok] + local_index(zero, zero, zero.astype(bool), nn)
        cp[ok, 1] = self.offset[ok] + local_index(nn - 1, zero, zero.astype(bool), nn)
        cp[ok, 2] = self.offset[ok] + local_index(zero, nn - 1, zero.astype(bool), nn)
        self.cells = len(tri)
        self.sub = None
        if sub is not None and np.any(np.asarray(sub) > 1):
            self.sub = np.asarray(sub, np.int64)
            m = self.sub
            self.sub_offset = np.concatenate([[0], np.cumsum(m * m)[:-1]]).astype(np.int64)
            # the patch at a triangle's corners: the same corner of the cell there
            for k, (i, j) in enumerate(((0, 0), (1, 0), (0, 1))):
                c = cp[ok, k]
                mc = m[c]
                cp[ok, k] = self.sub_offset[c] + local_index(i * (mc - 1), j * (mc - 1), np.zeros(len(c), bool), mc)
            cell, uv = _sub_cells(uv, m, self.sub_offset)
            tri = tri[cell]
        self.tri = tri
        self.uv = uv.astype(np.float32)  # for texture lookups; the corners below come from the float64
        self.cell = np.arange(len(tri)) if self.sub is None else cell  # (P,) the cell each patch is in
        self.count = len(tri)
        self._corners = self._world(uv)
        split = n[tri] ** 2 if self.sub is None else (n[tri] * self.sub[cell]) ** 2
        self.area = scene.area[tri] / split
        self.corner_patch = cp
        longest = np.where(scene.valid, longest_edges(scene.vertices[scene.triangles]), np.inf)
        self.edge = np.minimum(self.patch_size, longest).astype(np.float32)
        self.width = np.minimum(self.patch_size, WIDTH_EDGES * longest).astype(np.float32)
        self.patch_width = self.width[tri]
        self._edges = {}

    def _world(self, uv):
        """(P, 3, 3) the patches' corners in the world, from their barycentric uv (float64)."""
        p = self.scene.vertices[self.scene.triangles[self.tri]]  # (P, 3 tri corners, 3)
        w = np.stack([1 - uv[..., 0] - uv[..., 1], uv[..., 0], uv[..., 1]], -1)  # (P, 3, 3)
        return np.einsum("pck,pkx->pcx", w, p)

    @property
    def corners(self):
        """(P, 3, 3) float64 world positions: held while the stages that place rays on the
        patches run, then made afresh when asked (forget_corners; 120 MiB at a million
        patches), the same numbers from the same float64 split."""
        if self._corners is not None:
            return self._corners
        _, uv = _cells(self.n, self.offset, self.cells)
        if self.sub is not None:
            _, uv = _sub_cells(uv, self.sub, self.sub_offset)
        return self._world(uv)

    def forget_corners(self):
        """Drop the held corners (and the edges made from them): no later stage asks for them."""
        self._corners = None
        self._edges.clear()

    @property
    def normal(self):
        """(P, 3) each patch's front-side normal, its triangle's: made when asked (a few
        stages ask once), not held (40 MiB at a million patches)."""
        return self.scene.normal[self.tri]

    def locate(self, tri, u, v):
        """Patch index (int32) of hits at barycentric (u, v) of triangles tri (vectorised).
        Runs once per gather hit, so it works in 32 bits: n^2 and the patch count stay far
        below 2^31."""
        if not hasattr(self, "_split32"):  # one assignment: worker threads may get here together
            sub = None if self.sub is None else (self.sub.astype(np.int32), self.sub_offset.astype(np.int32))
            self._split32 = (self.n.astype(np.int32), self.offset.astype(np.int32), sub)
        n32, offset32, sub = self._split32
        n = np.take(n32, tri)
        idx, s, t = _locate_cell(np.asarray(u, np.float32), np.asarray(v, np.float32), n, sub is not None)
        idx += np.take(offset32, tri)
        if sub is None:
            return idx
        m32, sub_offset32 = sub
        m = np.take(m32, idx)
        leaf, _, _ = _locate_cell(s, t, m, False)
        leaf += np.take(sub_offset32, idx)
        return leaf

    def forget_edges(self, dtype=np.float64):
        """Drop the edges() kept in dtype (the patch stage's float64 ones, once it is done)."""
        self._edges.pop(np.dtype(dtype).str, None)

    def edges(self, dtype=np.float64):
        """(origin, edge 1, edge 2) of every patch, (P, 3) each."""
        key = np.dtype(dtype).str
        if key not in self._edges:
            c = self.corners.astype(dtype)
            self._edges[key] = (c[:, 0].copy(), c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
        return self._edges[key]


def _sub_cells(uv, m, sub_offset):
    """(cell (P,), uv (P, 3, 2)): every cell of the triangles' splits, corners uv (cells, 3,
    2) in its triangle's (u, v), split again m x m (m, sub_offset per cell)."""
    cell, local_uv = _cells(m, sub_offset, int(np.sum(m * m)))
    c = uv[cell]  # the cells' corners, in the triangle's (u, v)
    return cell, c[:, :1] + local_uv[..., :1] * (c[:, 1:2] - c[:, :1]) + local_uv[..., 1:] * (c[:, 2:3] - c[:, :1])


def _cells(n, offset, total):
    """(owner (total,), local (total, 3, 2)): for each of `owner`'s n x n splits (n and offset
    per owner), its patch corners in units of the owner's own barycentric axes."""
    owner = np.empty(total, np.int64)
    local = np.empty((total, 3, 2), np.float64)
    for nv in np.unique(n[n > 0]):
        ts = np.flatnonzero(n == nv)
        i, j, upper = _local_cells(int(nv))
        loc = local_index(i, j, upper, nv)
        order = np.argsort(loc)
        i, j, upper = i[order], j[order], upper[order]
        c = np.stack([np.stack([i, j], 1), np.stack([i + 1, j], 1), np.stack([i, j + 1], 1)], 1)
        cu = np.stack([np.stack([i + 1, j], 1), np.stack([i + 1, j + 1], 1), np.stack([i, j + 1], 1)], 1)
        local_uv = np.where(upper[:, None, None], cu, c) / nv
        idx = (offset[ts][:, None] + np.arange(nv * nv)[None, :]).reshape(-1)
        owner[idx] = np.repeat(ts, nv * nv)
        local[idx] = np.tile(local_uv, (len(ts), 1, 1))
    return owner, local


def _locate_cell(u, v, n, local):
    """Local index (int32) within its split n of the cell holding barycentric (u, v)
    (float32), and with local the point's own barycentric (s, t) in that cell's frame."""
    a = u * n.astype(np.float32)
    b = v * n.astype(np.float32)
    nm1 = n - 1
    # truncation is floor here (a, b >= 0; a hair below 0 truncates to 0, as a clip at 0 would)
    i = a.astype(np.int32)
    j = b.astype(np.int32)
    np.minimum(j, nm1, out=j)
    room = nm1 - j
    np.minimum(i, room, out=i)  # i + j <= n - 1: the clip, and rounding at the hypotenuse
    a -= i
    b_j = b - j if local else None
    a += b
    a -= j
    upper = (a > 1) & (i < room)
    # local_index: the upper cell of (i, j) sits n (n + 1) / 2 - j past the lower one
    idx = j * n
    idx -= (j * (j - 1)) >> 1
    idx += i
    idx += upper * (((n * (n + 1)) >> 1) - j)
    if not local:
        return idx, None, None
    # a holds s + t now; the upper cell's frame has corners (i+1, j), (i+1, j+1), (i, j+1)
    s_low = a - b_j
    s = np.where(upper, a - 1, s_low)
    t = np.where(upper, 1 - s_low, b_j)
    return idx, np.clip(s, 0, 1), np.clip(t, 0, 1)
