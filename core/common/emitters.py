"""Sampling the light sources: emissive triangles and light objects for next-event
estimation, the multiple-importance weights that balance them against cosine-sampled rays,
and which patches and points have a source so close that its light varies across them."""
import numpy as np

from .arrays import distinct_keys, row_dot
from .topology import interior_backs
from .warps import cosine_directions

# a light or emitter closer than this many patch radii makes the patch's direct light uneven
NEAR_RADII = 4.0
# emitter triangles tested for nearness, brightest first
NEAR_EMITTERS = 512


class Emitters:
    """Emissive triangles, chosen by area, uniform within a triangle. Not by how bright each
    is: the samples then follow the geometry alone, so a bake of the same geometry with other
    emission values casts the very same rays, and a relight equals it (docs/RELIGHT.md)."""

    def __init__(self, scene):
        power = scene.area * (scene.emission.max(axis=1) > 0) * scene.valid
        self.tris = np.flatnonzero(power > 0)
        self.prob = np.zeros(len(scene.triangles))
        if len(self.tris):
            q = power[self.tris] / power[self.tris].sum()
            self.prob[self.tris] = q
            self.cdf = np.cumsum(q)
            self.cdf[-1] = 1.0
        self.area_pdf = np.where(scene.area > 0, self.prob / np.maximum(scene.area, 1e-300), 0.0)

    def __len__(self):
        return len(self.tris)

    def sealed(self, scene):
        """(T,) bool per triangle: an emitter whose back faces the inside of a closed solid (a
        lamp panel's top seen from the floor below it). A light sample there seen from the
        back is always blocked, by the lamp itself: no shadow falls there."""
        if not hasattr(self, "_sealed"):
            self._sealed = (self.prob > 0) & interior_backs(scene)
        return self._sealed

    def sample(self, scene, u):
        if not hasattr(self, "_edges"):
            p = scene.vertices[scene.triangles[self.tris]]
            self._edges = (p[:, 0], p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        k = np.minimum(np.searchsorted(self.cdf, u[:, 0], side="right"), len(self.tris) - 1)
        r1, r2 = u[:, 1], u[:, 2]
        fold = r1 + r2 > 1
        r1, r2 = np.where(fold, 1 - r1, r1)[:, None], np.where(fold, 1 - r2, r2)[:, None]
        o, e1, e2 = self._edges
        return self.tris[k], o[k] + r1 * e1[k] + r2 * e2[k]

    def sample_plane(self, scene, u):
        """Like sample, from two numbers a point, in float32, for u (n, 2): the first picks
        the triangle and, rescaled within the triangle's share, places the point with the
        second through Heitz's low-distortion square-to-triangle map, so a lattice over the
        square stays a lattice over the emitters (sample's fold lays two halves of it on top
        of each other). Returns (index into tris, point, the triangle's normal, its area
        pdf), the point and normal laid out (3, n): per-ray work on (n, 3) arrays runs inner
        loops of length 3; on (3, n) rows it runs at full speed."""
        if not hasattr(self, "_plane32"):
            p = scene.vertices[scene.triangles[self.tris]]
            t = self.tris
            lo = np.concatenate([[0.0], self.cdf[:-1]])
            # per triangle, two rows of 8 (32 bytes: one of np.take's fast sizes): origin, edge
            # 1, where its share of [0, 1) starts and 1 / its width; edge 2, normal, area pdf
            first = np.concatenate([p[:, 0], p[:, 1] - p[:, 0], lo[:, None],
                                    1 / np.maximum(self.cdf - lo, 1e-300)[:, None]], 1)
            second = np.concatenate([p[:, 2] - p[:, 0], scene.normal[t], self.area_pdf[t, None],
                                     np.zeros((len(t), 1))], 1)
            # one assignment, since worker threads may get here together
            self._plane32 = (first.astype(np.float32), second.astype(np.float32), self.cdf.astype(np.float32))
        first, second, cdf32 = self._plane32
        u = np.asarray(u, np.float32)
        u0, b = u[:, 0], u[:, 1]
        k = np.minimum(np.searchsorted(cdf32, u0, side="right"), len(self.tris) - 1)
        A = np.take(first, k, axis=0)
        B = np.take(second, k, axis=0)
        a = u0 - A[:, 6]
        a *= A[:, 7]
        np.clip(a, 0, 1, out=a)
        # Heitz: (a/2, b - a/2) where a < b, else (a - b/2, b/2), as a/2 and b/2 plus the
        # positive part of the half difference (no masks)
        half = np.float32(0.5)
        d = a - b
        d *= half
        r1 = a * half
        r1 += np.maximum(d, 0)
        r2 = b * half
        d *= -1
        r2 += np.maximum(d, 0)
        y = np.empty((3, len(k)), np.float32)
        for c in range(3):
            np.multiply(r1, A[:, 3 + c], out=y[c])
            y[c] += A[:, c]
            y[c] += r2 * B[:, c]
        return k, y, B[:, 3:6].T, B[:, 6]


class Sources:
    """Every light object plus the emissive triangles as one source, for one-sample
    next-event estimation: a source is picked with equal probability, whatever its power, so
    that the rays follow the geometry alone (a relight then equals a new bake, Emitters)."""

    def __init__(self, scene, emitters):
        self.scene, self.emitters = scene, emitters
        L = len(scene.lights)
        est = np.ones(L + (1 if len(emitters) else 0))
        if len(est):
            self.prob = est / est.sum()
            self.cdf = np.cumsum(self.prob)
            self.cdf[-1] = 1.0
        self.L = L

    def sample_one(self, caster, x, n, u):
        """(source index, weighted value, shadow rays cast) for one sample per point; value
        is H per unit of the source's power (lights) or emission (source L + triangle),
        already divided by the selection probability and shadowed. Runs once per gather
        hit, so the per-point work is done a component at a time, in float32, on (3, m)
        rows."""
        m = len(x)
        src = np.zeros(m, np.int64)
        val = np.zeros(m)
        if not hasattr(self, "prob") or m == 0:
            return src, val, 0
        f = np.float32
        n_src = len(self.prob)
        pick = np.minimum(np.searchsorted(self.cdf, u[:, 0], side="right"), n_src - 1) if n_src > 1 else None
        uu = u[:, 1:]
        eps = caster.eps
        # directions from the shadow ray's own origin (see DirectLight._light_objects)
        oT = np.empty((3, m), f)
        for c in range(3):
            oT[c] = x[:, c] + eps * n[:, c]
        reach = np.zeros(m, f)
        dT = np.zeros((3, m), f)
        for k in range(n_src):
            sel = slice(None) if pick is None else np.flatnonzero(pick == k)
            if pick is not None and len(sel) == 0:
                continue
            if k < self.L:
                g, tgt, dr, dist = self.scene.lights[k].sample(oT[:, sel].T.astype(np.float64), n[sel], uu[sel, :2])
                src[sel] = k
                val[sel] = g / self.prob[k]
                reach[sel] = dist - eps if tgt is not None else np.inf
                dT[:, sel] = dr.T
                continue
            ke, yT, neT, apdf = self.emitters.sample_plane(self.scene, uu[sel, :2])
            dv = yT - oT[:, sel]
            nT = n[sel].T
            dist2 = dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2]
            dist = np.sqrt(dist2)
            inv = 1 / np.maximum(dist, f(1e-30))
            cos_x = np.maximum((nT[0] * dv[0] + nT[1] * dv[1] + nT[2] * dv[2]) * inv, 0)
            cos_e = np.abs(neT[0] * dv[0] + neT[1] * dv[1] + neT[2] * dv[2]) * inv
            # balanced against one cosine-sampled continuation ray from the same point
            pl = f(self.prob[k]) * apdf * dist2 / np.maximum(cos_e, f(1e-12))
            pb = cos_x / f(np.pi)
            with np.errstate(divide="ignore", invalid="ignore"):
                g = np.where((cos_x > 0) & (cos_e > 1e-12), pb / (pb + pl), f(0))
            src[sel] = self.L + self.emitters.tris[ke]
            val[sel] = g
            reach[sel] = dist * f(1 - 1e-4) - f(eps)
            dv *= inv
            dT[:, sel] = dv
        live = np.flatnonzero(val > 0)
        if len(live):
            vis = caster.visible(np.take(oT, live, 1).T, np.take(dT, live, 1).T, np.maximum(reach[live], 0))
            val[live[~vis]] = 0
        return src, val, len(live)

    def next_event(self, caster, x, n, u, merged=False):
        """Next-event estimation at points x (normals n), from u (m, 6): one light sample
        (sample_one, u[:, 0:4]) and, with emitters, one continuation ray balanced against it
        (continuation, u[:, 4:6]). Returns (index of the point, source, weight) of each
        record that carries light, the light samples' first and the continuation rays' after
        them, and the rays cast. merged: a continuation ray that reaches the source its
        point's light sample took adds to that record instead (one record per point and
        source)."""
        src, val, rays = self.sample_one(caster, x, n, u[:, 0:4])
        idx = np.flatnonzero(val > 0)
        if not len(self.emitters) or not len(x):
            return idx, src[idx], val[idx], rays
        k_ok, w_ok, t_ok = self.continuation(caster, x, n, u[:, 4:6])
        t_ok = self.L + t_ok
        val = val[idx]
        if merged and len(k_ok):
            took = np.full(len(x), -1, np.int64)
            took[idx] = src[idx]
            same = took[k_ok] == t_ok
            if same.any():
                at = np.full(len(x), -1, np.int64)
                at[idx] = np.arange(len(idx))
                val = val + np.bincount(at[k_ok[same]], weights=w_ok[same], minlength=len(idx))
                k_ok, w_ok, t_ok = k_ok[~same], w_ok[~same], t_ok[~same]
        return (np.concatenate([idx, k_ok]), np.concatenate([src[idx], t_ok]),
                np.concatenate([val, w_ok]), rays + len(x))

    def continuation(self, caster, x, n, u):
        """One cosine-sampled ray per point: for the rays that reach an emitter, (index of
        the point, weight, triangle reached), the weight the balance heuristic against
        sample_one's emitter sample."""
        if not len(self.emitters):
            return np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64)
        d, cz = cosine_directions(n, u[:, 0], u[:, 1])
        tri, _, _, dist = caster.intersect(x + caster.eps * n, d)
        ok = np.flatnonzero(tri >= 0)
        ok = ok[self.emitters.prob[tri[ok]] > 0]
        tri_h = tri[ok]
        dd = dist[ok].astype(np.float64)
        cos_e = np.abs(row_dot(d[ok], self.scene.normal[tri_h]))
        pl = self.prob[self.L] * self.emitters.area_pdf[tri_h] * dd * dd / np.maximum(cos_e, 1e-12)
        pb = cz[ok] / np.pi
        return ok, pb / (pb + pl), tri_h


def point_triangle_distance(x, a, b, c):
    """Distance (n,) from points x (n, 3) to one triangle (a, b, c), by clamping to its plane and edges."""
    def seg(p, q):
        d = q - p
        t = np.clip(((x - p) @ d) / max(d @ d, 1e-300), 0, 1)
        return np.linalg.norm(x - (p + t[:, None] * d), axis=1)
    n = np.cross(b - a, c - a)
    nn = np.linalg.norm(n)
    if nn == 0:
        return np.minimum(seg(a, b), seg(b, c))
    n = n / nn
    h = (x - a) @ n
    proj = x - h[:, None] * n
    inside = np.ones(len(x), bool)
    for p, q in ((a, b), (b, c), (c, a)):
        inside &= (np.cross(q - p, proj - p) @ n) >= 0
    edge = np.minimum(np.minimum(seg(a, b), seg(b, c)), seg(c, a))
    return np.where(inside, np.abs(h), edge)


def near_patches(scene, patches, emitters):
    """Patches with a light or emitter so close that their direct light varies strongly
    across them: their hit points get samples of their own in the gather."""
    centre = patches.corners.mean(1)
    radius = np.linalg.norm(patches.corners - centre[:, None], axis=2).max(1)
    return near_points(scene, centre, radius, patches.normal, emitters)


def near_points(scene, centre, radius, normal, emitters, heights=None):
    """Points (with a size `radius` and a normal) that have a light or a facing emitter
    within NEAR_RADII x radius; with heights, an emitter only within that many times the
    point's height off the emitter's plane (beside its rim, no further out than a few times
    that height)."""
    near = np.zeros(len(centre), bool)
    for light in scene.lights:
        pos = getattr(light, "position", None)
        if pos is None:
            pos = getattr(light, "center", None)
        if pos is None:
            continue
        extra = 0.0
        if hasattr(light, "u_axis"):
            extra = 0.5 * (np.linalg.norm(light.u_axis) + np.linalg.norm(light.v_axis))
        near |= np.linalg.norm(centre - pos, axis=1) - extra < NEAR_RADII * radius
    if len(emitters) and len(centre):
        power = emitters.prob[emitters.tris]
        top = emitters.tris[np.argsort(-power)[:NEAR_EMITTERS]]
        for t, k in _points_around(scene, centre, top, NEAR_RADII * radius):
            a, b, c = scene.vertices[scene.triangles[t]]
            # what leaks is a bright part of a patch hidden behind an emitter facing it; an
            # emitter in the patch's own plane cannot light it, one across a corner hides nothing
            height = np.abs((centre[k] - a) @ scene.normal[t])
            keep = (np.abs(normal[k] @ scene.normal[t]) > 0.5) & (height > 1e-3 * radius[k])
            k, height = k[keep], height[keep]
            if not len(k):
                continue
            d = point_triangle_distance(centre[k], a, b, c)
            within = d < NEAR_RADII * radius[k]
            if heights is not None:
                within &= d < heights * height
            near[k] |= within
    return near


def beside_emitters(scene, centre, reach, emitters):
    """(n,) bool: points centre (n, 3) with an emitter triangle, in any orientation, within
    reach (n,) of them; every point when the emitters are more than NEAR_EMITTERS triangles
    (they are then not looked at one by one)."""
    if not len(emitters) or not len(centre):
        return np.zeros(len(centre), bool)
    if len(emitters.tris) > NEAR_EMITTERS:
        return np.ones(len(centre), bool)
    out = np.zeros(len(centre), bool)
    for t, k in _points_around(scene, centre, emitters.tris, reach):
        out[k] |= point_triangle_distance(centre[k], *scene.vertices[scene.triangles[t]]) < reach[k]
    return out


def _points_around(scene, centre, tris, reach):
    """(triangle, indices of the points centre (n, 3) within their own reach (n,) of its
    bounding box) for each of the triangles tris that has any: only those points can lie
    within their reach of it. Points are binned by their reach, within a factor of two, each
    bin in a grid as coarse as its largest reach needs: one grid for all would be as coarse
    as the largest patches make it, and at a million triangles every lamp would look at
    every point within several metres."""
    p = scene.vertices[scene.triangles[tris]]
    lows, highs = p.min(1), p.max(1)
    extent = float(np.max(highs - lows)) if len(tris) else 1.0
    octave = np.floor(np.log2(np.maximum(reach, 1e-30))).astype(np.int64)
    bins = []
    for o in np.unique(octave):
        idx = np.flatnonzero(octave == o)
        grow = float(np.max(reach[idx]))
        bins.append((idx, _Cells(centre[idx], extent + 2 * grow), grow))
    for t, lo, hi in zip(tris, lows, highs):
        found = []
        for idx, cells, grow in bins:
            box = idx[cells.within(lo - grow, hi + grow)]
            x = centre[box]
            # the distance from each point to the box, per axis, against the point's reach
            off = np.maximum(np.maximum(lo - x, x - hi), 0.0)
            found.append(box[np.all(off <= reach[box, None], axis=1)])
        k = np.sort(np.concatenate(found)) if found else np.zeros(0, np.int64)
        if len(k):
            yield t, k


class _Cells:
    """Points binned in a grid of cubes at least as wide as any box asked about, so that a box
    overlaps at most 2 x 2 x 2 cells: a level's hundreds of lamps each look at the points
    around them, not at all of a million."""

    def __init__(self, points, size):
        self.size = max(size, 1e-12)
        self.lo = points.min(0) if len(points) else np.zeros(3)
        ijk = np.floor((points - self.lo) / self.size).astype(np.int64)
        self.dims = ijk.max(0) + 1 if len(points) else np.ones(3, np.int64)
        key = (ijk[:, 0] * self.dims[1] + ijk[:, 1]) * self.dims[2] + ijk[:, 2]
        self.order = np.argsort(key, kind="stable")
        self.keys = key[self.order]

    def within(self, lo, hi):
        """Indices (ascending) of the points in the cells that the box lo..hi overlaps."""
        a = np.maximum(np.floor((lo - self.lo) / self.size).astype(np.int64), 0)
        b = np.minimum(np.floor((hi - self.lo) / self.size).astype(np.int64), self.dims - 1)
        if np.any(b < a):
            return np.zeros(0, np.int64)
        parts = []
        for i in range(a[0], b[0] + 1):
            for j in range(a[1], b[1] + 1):
                first = (i * self.dims[1] + j) * self.dims[2]
                lo_k, hi_k = first + a[2], first + b[2]
                parts.append(self.order[np.searchsorted(self.keys, lo_k, "left"):
                                        np.searchsorted(self.keys, hi_k, "right")])
        return np.sort(np.concatenate(parts))


def power_heuristic(a, b):
    """MIS weight of the technique with (count x pdf) a against one with b (Veach's power
    heuristic, beta = 2): it leans harder than the balance heuristic on the better one."""
    a2, b2 = a * a, b * b
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(a2 + b2 > 0, a2 / (a2 + b2), 0.0)


def emit_records(groups, tri, w, n_groups):
    keep = w > 0
    key = groups[keep] * np.int64(1 << 32) + tri[keep]
    if key.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    uk, _, inv = distinct_keys(key, True)
    ws = np.bincount(inv, weights=w[keep])
    return (uk >> 32).astype(np.int32), (uk & ((1 << 32) - 1)).astype(np.int32), ws.astype(np.float32)
