"""Light transport that depends on geometry only: form factors and light visibility.

Nothing here looks at albedo, emission values or light power (the emitters' sampling pdf
uses emission, but any emission on those triangles stays unbiased), so a relight can
re-solve from these arrays without casting a ray.

Notation: a patch side s = 2 p + b (b = 0 front, 1 back) has normal (1 - 2 b) n_p.
Incident light is kept as H = E / pi (what a Cycles DIFFUSE bake with no colour gives).
"""
import functools

import numpy as np

from .rays import run_chunks
from .sequences import ShiftedLattice
from .topology import interior_backs

CHUNK_RAYS = 1 << 17
# a light or emitter closer than this many patch radii makes the patch's direct light uneven
NEAR_RADII = 4.0
# corners near an emitter take this many times the corner samples
NEAR_CORNER_FACTOR = 16
# gather at corners on open borders too (where separate objects meet)
OPEN_BORDER_GATHER = True
# emitter triangles tested for nearness, brightest first
NEAR_EMITTERS = 512


class Transport:
    """Arrays, all for a fixed scene geometry and a fixed seed:
    F_csr                 form factors side -> side, sorted by row (solve.CSR)
    sky                   (S,) fraction of each side's hemisphere that sees the sky
    light_side            (L, S) H per unit light power (white) at each side, shadowed
    emit_rows, emit_tri, emit_w   H at side rows per unit emission of triangle emit_tri
    corner_*              the same for corner points (light_corner, cemit_*), plus
    interp_rows, interp_cols, interp_w   corner <- side weights for the indirect part
    uneven                (S,) sides whose hit points get their own direct-light samples
    X_rows, X_patch, X_src, X_w   first bounce: light reflected off patch X_patch into side
                          X_rows, per unit of source X_src (a light, or L + emitting triangle)
    """


def _sides_geometry(patches):
    n = np.repeat(patches.normal, 2, axis=0)
    n[1::2] *= -1
    c = patches.corners
    t = c[:, 1] - c[:, 0]
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    b = np.cross(patches.normal, t)
    return n, np.repeat(t, 2, axis=0), np.repeat(b, 2, axis=0)


def _chunks_of(sides, rays_each):
    per = max(1, CHUNK_RAYS // max(rays_each, 1))
    return [sides[i:i + per] for i in range(0, len(sides), per)]


class _Emitters:
    """Emissive triangles, chosen by area x brightest channel, uniform within a triangle."""

    def __init__(self, scene):
        power = scene.area * scene.emission.max(axis=1) * scene.valid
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


class _Sources:
    """Every light object plus the emissive triangles as one source, for one-sample
    next-event estimation: a source is picked in proportion to a rough estimate of its power."""

    def __init__(self, scene, emitters):
        self.scene, self.emitters = scene, emitters
        L = len(scene.lights)
        est = []
        for light in scene.lights:
            if hasattr(light, "strength"):
                est.append(light.strength * scene.total_area / 4)
            else:
                est.append(light.power)
        if len(emitters):
            e = scene.emission.max(1) * scene.area
            est.append(2 * np.pi * e.sum())
        est = np.asarray(est, float)
        if len(est):
            colour = [max(l.color.max(), 1e-6) for l in scene.lights] + ([1.0] if len(emitters) else [])
            est = est * np.asarray(colour)
            floor = 0.05 * est.mean() if est.mean() > 0 else 1.0
            est = np.maximum(est, floor)
            self.prob = est / est.sum()
            self.cdf = np.cumsum(self.prob)
            self.cdf[-1] = 1.0
        self.L = L

    def sample_one(self, caster, x, n, u):
        """(source index, weighted value) for one sample per point; value is H per unit of
        the source's power (lights) or emission (source L + triangle), already divided by
        the selection probability and shadowed."""
        m = len(x)
        src = np.zeros(m, np.int64)
        val = np.zeros(m)
        if not hasattr(self, "prob") or m == 0:
            return src, val
        pick = np.minimum(np.searchsorted(self.cdf, u[:, 0], side="right"), len(self.prob) - 1)
        uu = u[:, 1:]
        eps = caster.eps
        origin = x + eps * n
        x = origin  # directions from the shadow ray's own origin (see direct())
        reach = np.zeros(m)
        dirs = np.zeros((m, 3))
        for k in range(len(self.prob)):
            sel = np.flatnonzero(pick == k)
            if len(sel) == 0:
                continue
            if k < self.L:
                g, tgt, dr, dist = self.scene.lights[k].sample(x[sel], n[sel], uu[sel, :2])
                src[sel] = k
                val[sel] = g / self.prob[k]
                reach[sel] = dist - eps if tgt is not None else np.inf
            else:
                tri, y = self.emitters.sample(self.scene, uu[sel])
                dv = y - x[sel]
                dist = np.linalg.norm(dv, axis=1)
                dr = dv / np.maximum(dist, 1e-30)[:, None]
                cos_x = np.maximum(np.einsum("ij,ij->i", n[sel], dr), 0)
                cos_e = np.abs(np.einsum("ij,ij->i", self.scene.normal[tri], dr))
                # balanced against one cosine-sampled continuation ray from the same point
                pl = self.prob[k] * self.emitters.area_pdf[tri] * dist * dist / np.maximum(cos_e, 1e-12)
                pb = cos_x / np.pi
                with np.errstate(divide="ignore", invalid="ignore"):
                    g = np.where((cos_x > 0) & (cos_e > 1e-12), pb / (pb + pl), 0.0)
                src[sel] = self.L + tri
                val[sel] = g
                reach[sel] = dist * (1 - 1e-4) - eps
            dirs[sel] = dr
        live = np.flatnonzero(val > 0)
        if len(live):
            vis = caster.visible(origin[live], dirs[live], np.maximum(reach[live], 0))
            val[live[~vis]] = 0
        return src, val

    def continuation(self, caster, x, n, u):
        """One cosine-sampled ray per point: (triangle, weight) where it reaches a sampled
        emitter, weighted by the balance heuristic against sample_one's emitter sample."""
        if not len(self.emitters):
            return np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64)
        t, b = _tangents(n)
        r = np.sqrt(u[:, 0])
        phi = 2 * np.pi * u[:, 1]
        cz = np.sqrt(1 - u[:, 0])
        d = (r * np.cos(phi))[:, None] * t + (r * np.sin(phi))[:, None] * b + cz[:, None] * n
        tri, _, _, dist = caster.intersect(x + caster.eps * n, d)
        ok = np.flatnonzero(tri >= 0)
        ok = ok[self.emitters.prob[tri[ok]] > 0]
        tri_h = tri[ok]
        dd = dist[ok].astype(np.float64)
        cos_e = np.abs(np.einsum("ij,ij->i", d[ok], self.scene.normal[tri_h]))
        pl = self.prob[self.L] * self.emitters.area_pdf[tri_h] * dd * dd / np.maximum(cos_e, 1e-12)
        pb = cz[ok] / np.pi
        return ok, pb / (pb + pl), tri_h


def _tangents(n):
    a = np.where(np.abs(n[:, :1]) > 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    t = np.cross(n, a)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    return t, np.cross(n, t)


def _point_triangle_distance(x, a, b, c):
    """Distance from points x (N,3) to one triangle (a, b, c), by clamping to its plane and edges."""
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


def _near_sources(scene, patches, emitters):
    """Patches with a light or emitter so close that their direct light varies strongly
    across them: their hit points get samples of their own in the gather."""
    centre = patches.corners.mean(1)
    radius = np.linalg.norm(patches.corners - centre[:, None], axis=2).max(1)
    return _near(scene, centre, radius, patches.normal, emitters)


def _near(scene, centre, radius, normal, emitters):
    """Points (with a size `radius` and a normal) that have a light or a facing emitter
    within NEAR_RADII x radius."""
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
    if len(emitters):
        power = emitters.prob[emitters.tris]
        top = emitters.tris[np.argsort(-power)[:NEAR_EMITTERS]]
        V, T = scene.vertices, scene.triangles
        for t in top:
            a, b, c = V[T[t]]
            d = _point_triangle_distance(centre, a, b, c)
            # what leaks is a bright part of a patch hidden behind an emitter facing it; an
            # emitter in the patch's own plane cannot light it, one across a corner hides nothing
            facing = np.abs(normal @ scene.normal[t]) > 0.5
            off_plane = np.abs((centre - a) @ scene.normal[t]) > 1e-3 * radius
            near |= (d < NEAR_RADII * radius) & facing & off_plane
    return near


def _power_heuristic(a, b):
    """MIS weight of the technique with (count x pdf) a against one with b (Veach's power
    heuristic, beta = 2): it leans harder than the balance heuristic on the better one."""
    a2, b2 = a * a, b * b
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(a2 + b2 > 0, a2 / (a2 + b2), 0.0)


def _emit_records(groups, tri, w, n_groups):
    keep = w > 0
    key = groups[keep] * np.int64(1 << 32) + tri[keep]
    if key.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    uk, inv = np.unique(key, return_inverse=True)
    ws = np.bincount(inv, weights=w[keep])
    return (uk >> 32).astype(np.int32), (uk & ((1 << 32) - 1)).astype(np.int32), ws.astype(np.float32)


def build(scene, patches, caster, settings, rng, tracker):
    tr = Transport()
    P = patches.count
    S = 2 * P
    N = int(settings.rays_per_patch)
    M = int(settings.light_samples)
    side_n, side_t, side_b = _sides_geometry(patches)
    eps = caster.eps
    interior = interior_backs(scene)
    active = np.ones(S, bool)
    active[1::2] = ~interior[patches.tri]
    tr.active = active
    emitters = _Emitters(scene)
    tr.emitter_tris = emitters.tris
    ray_count = [0]

    gather_seq = ShiftedLattice(S, 10, rng)
    sources = _Sources(scene, emitters)
    T = len(scene.triangles)
    light_seq = ShiftedLattice(S, 5, rng)

    # ---- direct light at points spread over each side ----
    def side_points(groups, m):
        u = light_seq(groups, m)
        x = patches.points(groups >> 1, u[:, 0], u[:, 1])
        return x, side_n[groups], u[:, 2:]

    sides_all = np.flatnonzero(active)
    light_side, (er, et, ew), nrays, uneven = direct(scene, caster, emitters, sides_all, S, M, side_points,
                                                     np.full(S, float(N)), False, settings, tracker, "direct light")
    ray_count[0] += nrays
    tr.light_side = light_side
    uneven = tr.uneven = uneven | np.repeat(_near_sources(scene, patches, emitters), 2)


    # ---- form factors: cosine-weighted gather rays from every active side ----
    probe = min(N, max(16, N // 16))

    ctx = (patches, scene, caster, eps, side_n.astype(np.float32), side_t.astype(np.float32),
           side_b.astype(np.float32), gather_seq, uneven, sources, emitters, N, M, S, T,
           scene.normal.astype(np.float32))
    gather = functools.partial(_gather, ctx)

    tasks = [(c, 0, probe) for c in _chunks_of(sides_all, probe)]
    res_probe = run_chunks(tasks, gather, settings.threads, tracker, "form factors",
                           weight_of=lambda t: len(t[0]) * (t[2] - t[1]), span=(0.0, probe / N))
    hits_probe = np.zeros(S, np.int64)
    sky_count = np.zeros(S)
    for (sides, _, _), r in zip(tasks, res_probe):
        hits_probe[sides] += probe - r[3]
        sky_count[sides] += r[3]
    ray_count[0] += len(sides_all) * probe
    # sides whose probes all escaped see (almost) only the sky: their probes are their estimate
    rest = sides_all[hits_probe[sides_all] > 0] if N > probe else np.zeros(0, np.int64)
    rays_used = np.zeros(S)
    rays_used[sides_all] = probe
    rays_used[rest] = N
    tasks2 = [(c, probe, N) for c in _chunks_of(rest, N - probe)]
    res_rest = run_chunks(tasks2, gather, settings.threads, tracker, "form factors",
                          weight_of=lambda t: len(t[0]) * (t[2] - t[1]), span=(probe / N, 1.0)) if tasks2 else []
    for (sides, m0, m1), r in zip(tasks2, res_rest):
        sky_count[sides] += r[3]
    ray_count[0] += len(rest) * (N - probe)
    results = res_probe + res_rest
    rows = np.concatenate([r[0] for r in results]) if results else np.zeros(0, np.int64)
    cols = np.concatenate([r[1] for r in results]) if results else np.zeros(0, np.int64)
    cnt = np.concatenate([r[2] for r in results]) if results else np.zeros(0)
    tr.F_rows = rows.astype(np.int32)
    tr.F_cols = cols.astype(np.int32)
    tr.F_w = (cnt / np.maximum(rays_used[rows], 1)).astype(np.float32)
    del rows, cols, cnt
    # first-bounce records: (F entry, source, weight); source < L is a light, else L + triangle
    offsets = np.concatenate([[0], np.cumsum([len(r[0]) for r in results])[:-1]]).astype(np.int64)
    tr.X_entry = np.concatenate([r[7] + o for r, o in zip(results, offsets)]) if results else np.zeros(0, np.int64)
    tr.X_src = np.concatenate([r[8] for r in results]) if results else np.zeros(0, np.int64)
    tr.X_w = np.concatenate([r[9] for r in results]) if results else np.zeros(0)
    tr.sky = np.where(rays_used > 0, sky_count / np.maximum(rays_used, 1), 0.0)
    eparts = [r[4:7] for r in results if r[4] is not None]
    ray_count[0] += sum(r[10] for r in results)
    del results, res_probe, res_rest  # the chunks' arrays now live in the merged ones
    tr.rays_used = rays_used
    tracker.check("form factors")
    allr = [er] + [e[0] for e in eparts]
    allt = [et] + [e[1] for e in eparts]
    allw = [ew] + [e[2] for e in eparts]
    tr.emit_rows = np.concatenate(allr)
    tr.emit_tri = np.concatenate(allt)
    tr.emit_w = np.concatenate(allw)


    # ---- corners: direct light point-sampled where the corner sits, indirect interpolated ----
    corner_geometry(tr, scene, patches, settings, 8 * eps)
    Mc = int(settings.corner_samples)
    cseq = ShiftedLattice(len(tr.cpoint), 5, rng)

    def corner_points(groups, m):
        return tr.cpoint[groups] + eps * tr.cnormal[groups], tr.cnormal[groups], cseq(groups, m)

    light_c, (cr, ct, cw), nrays, _ = direct(scene, caster, emitters, np.arange(len(tr.cpoint)),
                                          len(tr.cpoint), Mc, corner_points, None, True, settings,
                                          tracker, "corners")
    ray_count[0] += nrays
    # corners with an emitter right in front of them (the ceiling over the Cornell lamp)
    # need many more samples: what they see of it is a thin, grazing sliver
    near = np.flatnonzero(_near(scene, tr.cpoint, np.full(len(tr.cpoint), patches.patch_size),
                                tr.cnormal, emitters)) if len(emitters) else np.zeros(0, np.int64)
    if len(near):
        Mn = NEAR_CORNER_FACTOR * Mc
        nseq = ShiftedLattice(len(tr.cpoint), 5, rng)

        def near_points(groups, m):
            return tr.cpoint[groups] + eps * tr.cnormal[groups], tr.cnormal[groups], nseq(groups, m)

        light_n, (nr, nt, nw), nrays, _ = direct(scene, caster, emitters, near, len(tr.cpoint), Mn,
                                                 near_points, None, True, settings, tracker, "corners")
        ray_count[0] += nrays
        light_c[:, near] = light_n[:, near]
        keep = ~np.isin(cr, near)
        cr, ct, cw = np.concatenate([cr[keep], nr]), np.concatenate([ct[keep], nt]), np.concatenate([cw[keep], nw])
    tr.light_corner = light_c
    tr.cemit_rows, tr.cemit_tri, tr.cemit_w = cr, ct, cw
    # final gather at crease corners: interpolating patches there is off by the patch's size
    # on the steep fall-off where two faces meet
    edge = np.flatnonzero(tr.cedge)
    K = N

    eseq = ShiftedLattice(len(tr.cpoint), 8, rng)
    L_T = len(scene.lights) + len(scene.triangles)

    def edge_gather(groups):
        g = np.repeat(groups, K)
        m = np.tile(np.arange(K), len(groups))
        u = eseq(g, m)
        n = tr.cnormal[g]
        t, b = _tangents(n)
        r = np.sqrt(u[:, 0])
        phi = 2 * np.pi * u[:, 1]
        cz = np.sqrt(1 - u[:, 0])
        d = (r * np.cos(phi))[:, None] * t + (r * np.sin(phi))[:, None] * b + cz[:, None] * n
        o = tr.cpoint[g] + eps * n
        tri, hu, hv, dist = caster.intersect(o, d)
        hit = np.flatnonzero(tri >= 0)
        th = tri[hit]
        facing = np.einsum("ij,ij->i", d[hit], scene.normal[th])
        dst = 2 * patches.locate(th, hu[hit], hv[hit]) + (facing > 0)
        key = g[hit].astype(np.int64) * S + dst
        uk, cnt = np.unique(key, return_counts=True)
        sky = np.bincount(np.searchsorted(groups, g[~(tri >= 0)]), minlength=len(groups))
        # every hit takes the direct light of the hit point itself: a corner at a border sees
        # the far end of the patches beside it, where their light is not their mean (a floor
        # patch half under a block, or a wall patch whose lamp falls off across it)
        sel = np.arange(len(hit))
        y = o[hit[sel]] + d[hit[sel]] * dist[hit[sel], None]
        ny = -np.sign(facing[sel])[:, None] * scene.normal[th[sel]]
        src, val = sources.sample_one(caster, y, ny, u[hit[sel], 2:6])
        live = val > 0
        rows_x, src_x, w_x, pat_x = g[hit[sel]][live], src[live], val[live], (dst[sel] >> 1)[live]
        extra = len(sel)
        if len(emitters) and len(sel):
            k_ok, w_ok, t_ok = sources.continuation(caster, y, ny, u[hit[sel], 6:8])
            extra += len(sel)
            rows_x = np.concatenate([rows_x, g[hit[sel]][k_ok]])
            src_x = np.concatenate([src_x, len(scene.lights) + t_ok])
            w_x = np.concatenate([w_x, w_ok])
            pat_x = np.concatenate([pat_x, (dst[sel] >> 1)[k_ok]])
        return uk // S, uk % S, cnt / K, sky / K, rows_x, src_x, w_x / K, pat_x, extra

    res = run_chunks(_chunks_of(edge, K), edge_gather, settings.threads, tracker, "corners",
                     span=(0.5, 1.0)) if len(edge) else []
    ray_count[0] += len(edge) * K + sum(r[8] for r in res)
    tr.cg_rows = np.concatenate([r[0] for r in res]) if res else np.zeros(0, np.int64)
    tr.cg_cols = np.concatenate([r[1] for r in res]) if res else np.zeros(0, np.int64)
    tr.cg_w = np.concatenate([r[2] for r in res]) if res else np.zeros(0)
    tr.cX_rows = np.concatenate([r[4] for r in res]) if res else np.zeros(0, np.int64)
    tr.cX_src = np.concatenate([r[5] for r in res]) if res else np.zeros(0, np.int64)
    tr.cX_w = np.concatenate([r[6] for r in res]) if res else np.zeros(0)
    tr.cX_patch = np.concatenate([r[7] for r in res]) if res else np.zeros(0, np.int64)
    tr.csky = np.zeros(len(tr.cpoint))
    for groups, r in zip(_chunks_of(edge, K), res):
        tr.csky[groups] = r[3]
    tr.ray_count = ray_count[0]
    # resolve first-bounce records to (receiving side, hit triangle), then keep F only as CSR
    tr.X_rows = tr.F_rows[tr.X_entry].astype(np.int32)
    tr.X_patch = tr.F_cols[tr.X_entry] >> 1
    del tr.X_entry
    from .solve import CSR
    tr.nnz = len(tr.F_w)
    triples = [tr.F_rows, tr.F_cols, tr.F_w]
    del tr.F_rows, tr.F_cols, tr.F_w
    tr.F_csr = CSR(triples, S, settings.threads)
    return tr


def _gather(ctx, task):
    """Gather rays of `task` = (sides, first ray, end ray): form-factor entries, sky counts,
    emitter hits (MIS records) and first-bounce records for one chunk."""
    (patches, scene, caster, eps, side_n, side_t, side_b, gather_seq, uneven, sources,
     emitters, N, M, S, T, normal32) = ctx
    sides, m0, m1 = task
    k = m1 - m0
    s = np.repeat(sides, k)
    m = np.tile(np.arange(m0, m1), len(sides))
    # rays laid out (side, ray): per-side data is broadcast, not gathered ray by ray
    u = gather_seq.block(sides, m0, m1, slice(0, 4))  # (sides, k, 4) float32
    o, e1, e2 = patches.edges(np.float32)
    p = sides >> 1
    r1, r2 = u[..., 0], u[..., 1]
    fold = r1 + r2 > 1
    r1 = np.where(fold, 1 - r1, r1)[..., None]
    r2 = np.where(fold, 1 - r2, r2)[..., None]
    n_s = side_n[sides][:, None]
    origin = o[p][:, None] + r1 * e1[p][:, None]
    origin += r2 * e2[p][:, None]
    origin += np.float32(eps) * n_s
    r = np.sqrt(u[..., 2])
    phi = np.float32(2 * np.pi) * u[..., 3]
    cos_o = np.sqrt(1 - u[..., 2])
    d = (r * np.cos(phi))[..., None] * side_t[sides][:, None]
    d += (r * np.sin(phi))[..., None] * side_b[sides][:, None]
    d += cos_o[..., None] * n_s
    origin, d, cos_o = origin.reshape(-1, 3), d.reshape(-1, 3), cos_o.reshape(-1)
    tri, hu, hv, dist = caster.intersect(origin, d)
    hit = tri >= 0
    sky = np.bincount(np.searchsorted(sides, s[~hit]), minlength=len(sides))
    th = tri[hit]
    dst_p = patches.locate(th, hu[hit], hv[hit])
    facing = np.einsum("ij,ij->i", d[hit], normal32[th])
    dst = 2 * dst_p + (facing > 0)
    src = s[hit]
    key = np.searchsorted(sides, src).astype(np.int64) * np.int64(S) + dst
    uk, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    rows = sides[uk // S].astype(np.int32)
    cols = (uk % S).astype(np.int32)
    cnt = cnt.astype(np.float32)
    # next-event estimation at every hit point: the first bounce then sees each point's
    # own direct light, not its patch's mean (a patch half over a lamp would leak light)
    # (only on patches whose own samples disagree; an evenly lit patch's mean is exact enough)
    sel = np.flatnonzero(uneven[dst])
    extra = 0
    hit_idx = np.flatnonzero(hit)[sel]
    u_sel = np.empty((len(sel), 10), np.float32)
    u_sel[:, 4:] = gather_seq(s[hit_idx], m[hit_idx], slice(4, 10))
    y_hit = (origin[hit_idx] + d[hit_idx] * dist[hit_idx, None]).astype(np.float64)
    ny = -np.sign(facing[sel])[:, None] * scene.normal[th[sel]]
    nee_src, val = sources.sample_one(caster, y_hit, ny, u_sel[:, 4:8])
    extra += int(np.count_nonzero(val))
    live = val > 0
    ent, srcs, vals = inv[sel][live], nee_src[live], val[live]
    if len(emitters) and len(sel):
        k_ok, w_ok, t_ok = sources.continuation(caster, y_hit, ny, u_sel[:, 8:10])
        extra += len(sel)
        ent = np.concatenate([ent, inv[sel][k_ok]])
        srcs = np.concatenate([srcs, len(scene.lights) + t_ok])
        vals = np.concatenate([vals, w_ok])
    x_key = ent.astype(np.int64) * np.int64(len(scene.lights) + T) + srcs
    xk, xinv = np.unique(x_key, return_inverse=True)
    x_w = (np.bincount(xinv, weights=vals) / N).astype(np.float32)
    x_entry = (xk // (len(scene.lights) + T)).astype(np.int32)
    x_src = (xk % (len(scene.lights) + T)).astype(np.int32)
    # emitter hits, weighted by the balance heuristic against the light samples
    e_rows = e_tri = e_w = None
    if len(emitters):
        on = emitters.prob[th] > 0
        if on.any():
            t2 = th[on]
            dd = dist[hit][on].astype(np.float64)
            cos_e = np.abs(facing[on]).astype(np.float64)
            pl = emitters.area_pdf[t2] * dd * dd / np.maximum(cos_e, 1e-12)
            pb = cos_o[hit][on].astype(np.float64) / np.pi
            w = _power_heuristic(N * pb, M * pl) / N
            e_rows, e_tri, e_w = _emit_records(src[on], t2, w, S)
    return rows, cols, cnt, sky, e_rows, e_tri, e_w, x_entry, x_src, x_w, extra


def direct(scene, caster, emitters, groups_all, n_groups, M, points, rays_used, own_rays,
           settings, tracker, stage):
    """H per unit power of each light object, and emitter records, averaged over M samples
    per group. Emitter samples are weighted against the gather rays (rays_used per group)
    or, with own_rays, against M cosine rays shot here from the same points (for corners,
    which have no gather: an emitter a hair away, like the Cornell lamp under its ceiling,
    is found by those rays, not by area samples)."""
    lights = scene.lights
    L = len(lights)
    eps = caster.eps
    n_src = L + (1 if len(emitters) else 0)
    out = np.zeros((L, n_groups))
    if n_src == 0 or len(groups_all) == 0:
        z = np.zeros(0, np.int64)
        return out, (z, z, np.zeros(0)), 0, np.zeros(n_groups, bool)

    def work(groups):
        g = np.repeat(groups, M)
        m = np.tile(np.arange(M), len(groups))
        x, n, u = points(g, m)
        origin = x + eps * n
        per_light = []
        rays = 0
        blocked = np.zeros(len(g), bool)
        lit = np.zeros(len(g), bool)
        # directions are taken from the shadow ray's own (lifted) origin: at a grazing angle
        # a ray parallel to the true one but lifted would hit the emitter's plane short of
        # its target and count as blocked
        for light in lights:
            val, tgt, dirs, dist = light.sample(origin, n, u[:, :2])
            live = val > 0
            if live.any():
                reach = dist[live] - eps if tgt is not None else np.full(live.sum(), np.inf)
                vis = caster.visible(origin[live], dirs[live], np.maximum(reach, 0))
                rays += int(live.sum())
                val = val.copy()
                val[np.flatnonzero(live)[~vis]] = 0
                blocked[np.flatnonzero(live)[~vis]] = True
                lit[np.flatnonzero(live)[vis]] = True
            per_light.append(np.bincount(np.searchsorted(groups, g), weights=val, minlength=len(groups)) / M)
        rec = None
        if len(emitters):
            tri, y = emitters.sample(scene, u[:, :3])
            d = y - origin
            dist = np.linalg.norm(d, axis=1)
            dirs = d / np.maximum(dist, 1e-30)[:, None]
            cos_x = np.einsum("ij,ij->i", n, dirs)
            cos_e = np.abs(np.einsum("ij,ij->i", scene.normal[tri], dirs))
            pl = emitters.area_pdf[tri] * dist * dist / np.maximum(cos_e, 1e-12)
            pb = np.maximum(cos_x, 0) / np.pi
            nb = rays_used[g] if rays_used is not None else (float(M) if own_rays else 0.0)
            with np.errstate(divide="ignore", invalid="ignore"):
                # light sample value pb / pl per unit emission, over M samples, times its weight
                w = np.where((pb > 0) & (cos_e > 1e-12),
                             _power_heuristic(M * pl, nb * pb) * pb / np.maximum(M * pl, 1e-300), 0.0)
            live = w > 0
            if live.any():
                vis = caster.visible(origin[live], dirs[live], np.maximum(dist[live] * (1 - 1e-4) - eps, 0))
                rays += int(live.sum())
                w[np.flatnonzero(live)[~vis]] = 0
                blocked[np.flatnonzero(live)[~vis]] = True
                lit[np.flatnonzero(live)[vis]] = True
            if own_rays:
                t, b = _tangents(n)
                r = np.sqrt(u[:, 3])
                phi = 2 * np.pi * u[:, 4]
                cz = np.sqrt(1 - u[:, 3])
                d = (r * np.cos(phi))[:, None] * t + (r * np.sin(phi))[:, None] * b + cz[:, None] * n
                htri, _, _, hdist = caster.intersect(origin, d)
                rays += len(htri)
                ok = np.flatnonzero(htri >= 0)
                ok = ok[emitters.prob[htri[ok]] > 0]
                th = htri[ok]
                dd = hdist[ok].astype(np.float64)
                ce = np.abs(np.einsum("ij,ij->i", d[ok], scene.normal[th]))
                plh = emitters.area_pdf[th] * dd * dd / np.maximum(ce, 1e-12)
                pbh = cz[ok] / np.pi
                wb = _power_heuristic(M * pbh, M * plh) / M
                g2 = np.concatenate([g, g[ok]])
                tri2 = np.concatenate([tri, th])
                w = np.concatenate([w, wb])
                rec = _emit_records(g2, tri2, w, n_groups)
            else:
                rec = _emit_records(g, tri, w, n_groups)
        # a group is partly shadowed when some of its samples are blocked and others not
        k = np.searchsorted(groups, g)
        part = (np.bincount(k, weights=blocked, minlength=len(groups)) > 0) & \
               (np.bincount(k, weights=lit, minlength=len(groups)) > 0)
        uneven = part
        return per_light, rec, rays, uneven

    chunks = _chunks_of(groups_all, M * n_src)
    res = run_chunks(chunks, work, settings.threads, tracker, stage, weight_of=len)
    rays = 0
    recs = []
    uneven = np.zeros(n_groups, bool)
    for groups, (per_light, rec, r, un) in zip(chunks, res):
        uneven[groups] = un
        for l in range(L):
            out[l, groups] = per_light[l]
        if rec is not None:
            recs.append(rec)
        rays += r
    if recs:
        er = np.concatenate([r[0] for r in recs])
        et = np.concatenate([r[1] for r in recs])
        ew = np.concatenate([r[2] for r in recs])
    else:
        er = et = np.zeros(0, np.int64)
        ew = np.zeros(0)
    return out, (er, et, ew), rays, uneven


def corner_geometry(tr, scene, patches, settings, inset):
    """Unique corner points (vertex, plane) and the sides whose indirect light they average.

    A corner averages the corner patches of all triangles around its vertex whose normal is
    within hard_edge_degrees of its own (either side, to allow flipped winding): lighting
    stays continuous across smooth surfaces and material borders, and breaks at hard edges."""
    tris = scene.triangles
    valid = np.flatnonzero(scene.valid)
    T = len(tris)
    ct = np.repeat(valid, 3)
    ck = np.tile(np.arange(3), len(valid))
    cv = tris[ct, ck]
    cn = scene.normal[ct]
    # corners at one vertex on one plane share one sample point
    q = np.round(cn * 1e4).astype(np.int64)
    key = np.stack([cv, q[:, 0], q[:, 1], q[:, 2]], 1)
    ukey, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    tr.corner_of = np.full((T, 3), -1, np.int64)
    tr.corner_of[ct, ck] = inv
    # a hair inside the corner's triangle, as Cycles bakes it: a corner where walls meet would
    # otherwise sit on the other wall's plane and shadow itself
    p = scene.vertices[cv[first]]
    towards = scene.vertices[tris[ct[first]]].mean(1) - p
    length = np.linalg.norm(towards, axis=1, keepdims=True)
    tr.cpoint = p + towards / np.maximum(length, 1e-300) * np.minimum(inset, 0.25 * length)
    tr.cnormal = cn[first]
    tr.cvertex = cv[first]
    # pairs (unique corner, triangle corner) at the same vertex
    order = np.argsort(cv, kind="stable")
    sv = cv[order]
    starts = np.searchsorted(sv, tr.cvertex, side="left")
    ends = np.searchsorted(sv, tr.cvertex, side="right")
    size = ends - starts
    rows = np.repeat(np.arange(len(tr.cvertex)), size)
    offs = np.arange(size.sum()) - np.repeat(np.cumsum(size) - size, size)
    other = order[np.repeat(starts, size) + offs]
    cosang = np.einsum("ij,ij->i", tr.cnormal[rows], cn[other])
    lim = np.cos(np.radians(settings.hard_edge_degrees))
    keep = np.abs(cosang) >= lim
    # corners on a crease see the other face up close; their indirect light is gathered there
    tr.cedge = np.bincount(rows[~keep], minlength=len(tr.cvertex)) > 0
    # ... and so do corners on an open border, where another object often meets this one
    vt = tris[valid]
    e = np.sort(np.stack([vt, np.roll(vt, -1, axis=1)], -1).reshape(-1, 2), axis=1)
    ue, cnt = np.unique(e, axis=0, return_counts=True)
    border = np.zeros(len(scene.vertices), bool)
    border[ue[cnt == 1].reshape(-1)] = True
    tr.cedge |= border[tr.cvertex] & OPEN_BORDER_GATHER
    rows, other, cosang = rows[keep], other[keep], cosang[keep]
    patch = patches.corner_patch[ct[other], ck[other]]
    side = 2 * patch + (cosang < 0)
    w = patches.area[patch] * (tr.active[side])
    tot = np.bincount(rows, weights=w, minlength=len(tr.cvertex))
    tr.interp_rows = rows
    tr.interp_cols = side
    tr.interp_w = w / np.maximum(tot[rows], 1e-300)
