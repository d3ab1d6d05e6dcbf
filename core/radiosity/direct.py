"""Direct light at sets of points (patch sides, corners, texels, pixels): light objects and
emitters sampled with shadow rays, per unit of each source's power or emission."""
from typing import NamedTuple

import numpy as np

from ..common.arrays import repeat_rows, row_dot, tile_range
from ..common.emitters import emit_records, power_heuristic
from ..common.parallel import run_chunks
from ..common.warps import cosine_directions

CHUNK_RAYS = 1 << 18
MIN_CHUNKS = 8  # so that two threads finish together: a last lone chunk would run on one


def chunks_of(groups, rays_each):
    """Consecutive runs of groups holding about CHUNK_RAYS rays each, and at least
    MIN_CHUNKS runs when there are that many groups."""
    per = max(1, min(CHUNK_RAYS // max(rays_each, 1), -(-len(groups) // MIN_CHUNKS)))
    return [groups[i:i + per] for i in range(0, len(groups), per)]


class DirectSamples(NamedTuple):
    """What DirectLight.sample returns for n groups of points.

    light    (L, n) E/pi per unit power of each light object, averaged over the samples
    records  (rows, triangles, weights): E/pi per unit emission of each emitter triangle,
             as sparse (group, triangle) entries
    rays     the shadow and hit rays cast
    partial  (n,) bool: some samples blocked and others not (a penumbra, or a lamp hiding
             part of itself)
    shadowed (n,) bool: partial, counting only what blocks a lamp's front or a light
             object: something casts a shadow edge over the group
    """
    light: np.ndarray
    records: tuple
    rays: int
    partial: np.ndarray
    shadowed: np.ndarray

    def replaced(self, other, groups):
        """These samples with groups' light and emitter records taken from other (the same
        points sampled again, more densely); rays add up, partial stays this one's."""
        light = self.light.copy()
        light[:, groups] = other.light[:, groups]
        rows, tris, w = self.records
        keep = ~np.isin(rows, groups)
        records = tuple(np.concatenate([a[keep], b]) for a, b in zip((rows, tris, w), other.records))
        return DirectSamples(light, records, self.rays + other.rays, self.partial, self.shadowed)


class DirectLight:
    """Direct light at sets of points (patch sides, corners, texels, pixels): light objects
    sampled with shadow rays, and emitter triangles by area (next-event estimation) balanced
    against the cosine rays that can also find them (multiple importance sampling).

    A caller groups its points (a patch side, a corner, a texel) and asks for `samples`
    samples per group; points(g, m) gives, for flat arrays of group indices g and sample
    numbers m, the lifted points (k, 3), their normals (k, 3) and uniform numbers (k, >= 3),
    and optionally a fourth array, the faces' own normals (k, 3) where the normals given are
    shading normals. Light counts by the shading normal's cosine; with the faces' normals,
    emitters below a face's plane count for nothing, while light objects still count: so
    Cycles shades, which drops a BSDF-sampled direction below the face (the part of an
    emitter's light its multiple importance sampling leaves to those) but takes a light
    object's sample at the shading cosine alone."""

    def __init__(self, scene, caster, emitters, threads, tracker):
        self.scene, self.caster, self.emitters = scene, caster, emitters
        self.threads, self.tracker = threads, tracker

    def sample(self, groups, n_groups, samples, points, stage, gather_rays=None, own_rays=False, plane=False,
               grow=None):
        """DirectSamples of groups (indices < n_groups) from `samples` samples each.

        Emitter samples are weighted against the gather's cosine rays (gather_rays (n_groups,)
        per group) or, with own_rays, against `samples` cosine rays shot here from the same
        points: corners have no gather, and an emitter a hair away (the Cornell lamp under
        its ceiling) is found by those rays, not by area samples. With plane, emitters are
        sampled from two numbers (Emitters.sample_plane) instead of three. grow: run_chunks'
        (one thread fewer until it is set)."""
        L = len(self.scene.lights)
        n_src = L + (1 if len(self.emitters) else 0)
        out = np.zeros((L, n_groups))
        if n_src == 0 or len(groups) == 0:
            z = np.zeros(0, np.int64)
            return DirectSamples(out, (z, z, np.zeros(0)), 0, np.zeros(n_groups, bool), np.zeros(n_groups, bool))

        def work(chunk):
            return self._chunk(chunk, n_groups, samples, points, gather_rays, own_rays, plane)

        chunks = chunks_of(groups, samples * n_src)
        res = run_chunks(chunks, work, self.threads, self.tracker, stage, weight_of=len, grow=grow)
        rays = 0
        recs = []
        partial = np.zeros(n_groups, bool)
        shadowed = np.zeros(n_groups, bool)
        for chunk, (per_light, rec, r, un, sh) in zip(chunks, res):
            partial[chunk] = un
            shadowed[chunk] = sh
            for l in range(L):
                out[l, chunk] = per_light[l]
            if rec is not None:
                recs.append(rec)
            rays += r
        if recs:
            records = tuple(np.concatenate([r[k] for r in recs]) for k in range(3))
        else:
            z = np.zeros(0, np.int64)
            records = (z, z, np.zeros(0))
        return DirectSamples(out, records, rays, partial, shadowed)

    def _chunk(self, groups, n_groups, M, points, gather_rays, own_rays, plane):
        """One chunk's (per-light sums, emitter records, rays, partial and shadowed groups); samples are
        laid out (group, sample 0..M-1), so per-group sums are row sums."""
        G = len(groups)
        g = repeat_rows(groups, M)
        m = tile_range(M, G)
        x, n, u, *face = points(g, m)
        face = face[0] if face else None
        origin = x + n * n.dtype.type(self.caster.eps)
        blocked = np.zeros(len(g), bool)
        lit = np.zeros(len(g), bool)
        per_light, rays = self._light_objects(origin, n, u, G, M, blocked, lit)
        cast = blocked.copy()
        rec = None
        if len(self.emitters):
            if plane:
                k, yT, neT, apdf = self.emitters.sample_plane(self.scene, u[:, :2])
                w, lv, vis, behind = _emitter_weights(self.caster, origin, n, k, yT, neT, apdf, M, gather_rays,
                                                      groups, own_rays, face)
                tri = self.emitters.tris[k]
            else:
                k = None
                tri, w, lv, vis, behind = self._emitter_area_samples(origin, n, u, g, M, gather_rays, own_rays)
            rays += len(lv)
            w[lv[~vis]] = 0
            blocked[lv[~vis]] = True
            # the back of a closed lamp hides behind its front: no shadow is cast there
            cast[lv[~vis & ~(behind & self.emitters.sealed(self.scene)[tri[lv]])]] = True
            lit[lv[vis]] = True
            if own_rays:
                g_hit, tri_hit, w_hit, hit_rays = self._emitter_hits(origin, n, u, g, M, face)
                rays += hit_rays
                rec = emit_records(np.concatenate([g, g_hit]), np.concatenate([tri, tri_hit]),
                                   np.concatenate([w, w_hit]), n_groups)
            elif k is not None and G * len(self.emitters) <= 4 * len(g):
                rec = self._counted_records(groups, k, w, M)
            else:
                rec = emit_records(g, tri, w, n_groups)
        some_lit = lit.reshape(G, M).any(1)
        return per_light, rec, rays, blocked.reshape(G, M).any(1) & some_lit, cast.reshape(G, M).any(1) & some_lit

    def _light_objects(self, origin, n, u, G, M, blocked, lit):
        """Each light object's mean E/pi per unit power over a group's samples, and the
        shadow rays cast; marks the samples blocked or lit. Directions are taken from the
        shadow ray's own (lifted) origin: at a grazing angle a ray parallel to the true one
        but lifted would hit the emitter's plane short of its target and count as blocked."""
        eps = self.caster.eps
        per_light = []
        rays = 0
        for light in self.scene.lights:
            val, tgt, dirs, dist = light.sample(origin, n, u[:, :2])
            live = val > 0
            if live.any():
                reach = dist[live] - eps if tgt is not None else np.full(live.sum(), np.inf)
                vis = self.caster.visible(origin[live], dirs[live], np.maximum(reach, 0))
                rays += int(live.sum())
                val = val.copy()
                val[np.flatnonzero(live)[~vis]] = 0
                blocked[np.flatnonzero(live)[~vis]] = True
                lit[np.flatnonzero(live)[vis]] = True
            per_light.append(val.reshape(G, M).sum(1) / M)
        return per_light, rays

    def _emitter_area_samples(self, origin, n, u, g, M, gather_rays, own_rays):
        """Emitter samples from three numbers (a triangle, then a point on it), in float64:
        (triangle, weight per unit emission, the samples traced, which got through)."""
        scene, emitters = self.scene, self.emitters
        tri, y = emitters.sample(scene, u[:, :3])
        d = y - origin
        dist = np.linalg.norm(d, axis=1)
        dirs = d / np.maximum(dist, 1e-30)[:, None]
        cos_x = np.einsum("ij,ij->i", n, dirs)
        facing = np.einsum("ij,ij->i", scene.normal[tri], dirs)
        cos_e = np.abs(facing)
        pl = emitters.area_pdf[tri] * dist * dist / np.maximum(cos_e, 1e-12)
        pb = np.maximum(cos_x, 0) / np.pi
        nb = gather_rays[g] if gather_rays is not None else (float(M) if own_rays else 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            # light sample value pb / pl per unit emission, over M samples, times its weight
            w = np.where((pb > 0) & (cos_e > 1e-12),
                         power_heuristic(M * pl, nb * pb) * pb / np.maximum(M * pl, 1e-300), 0.0)
        lv = np.flatnonzero(w > 0)
        vis = self.caster.visible(origin[lv], dirs[lv], np.maximum(dist[lv] * (1 - 1e-4) - self.caster.eps, 0)) \
            if len(lv) else np.zeros(0, bool)
        return tri, w, lv, vis, facing[lv] > 0

    def _emitter_hits(self, origin, n, u, g, M, face=None):
        """The own cosine rays (numbers 3 and 4) that hit an emitter, weighted against the M
        area samples: (group, triangle, weight per unit emission) per hit, and the rays cast."""
        scene, emitters = self.scene, self.emitters
        d, cz = cosine_directions(n, u[:, 3], u[:, 4])
        htri, _, _, hdist = self.caster.intersect(origin, d)
        hit = htri >= 0
        if face is not None:
            hit &= row_dot(d, face) > 0
        ok = np.flatnonzero(hit)
        ok = ok[emitters.prob[htri[ok]] > 0]
        th = htri[ok]
        dd = hdist[ok].astype(np.float64)
        ce = np.abs(np.einsum("ij,ij->i", d[ok], scene.normal[th]))
        plh = emitters.area_pdf[th] * dd * dd / np.maximum(ce, 1e-12)
        pbh = cz[ok] / np.pi
        return g[ok], th, power_heuristic(M * pbh, M * plh) / M, len(htri)

    def _counted_records(self, groups, k, w, M):
        """emit_records for few emitters: sums per (group, emitter) by counting, not by
        sorting; the records come out in emit_records' order, (group, triangle) ascending."""
        E = len(self.emitters)
        G = len(groups)
        acc = np.bincount(repeat_rows(np.arange(G) * E, M) + k, weights=w, minlength=G * E)
        nz = np.flatnonzero(acc > 0)
        return (groups[nz // E].astype(np.int32), self.emitters.tris[nz % E].astype(np.int32),
                acc[nz].astype(np.float32))


def _emitter_weights(caster, origin, n, k, yT, neT, apdf, M, gather_rays, groups, own_rays, face=None):
    """DirectLight's emitter samples from two numbers, in float32, per-ray quantities in (3, n) rows: (weight
    per unit emission, the samples traced, which of them got through, which of those lie on
    an emitter seen from its back)."""
    f = np.float32
    eps = caster.eps
    d = yT - origin.T
    dist2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    nT = n.T
    cos_x = nT[0] * d[0] + nT[1] * d[1] + nT[2] * d[2]  # both times dist
    facing = neT[0] * d[0] + neT[1] * d[1] + neT[2] * d[2]
    cos_e = np.abs(facing)
    dist = np.sqrt(dist2)
    nb = repeat_rows(gather_rays[groups].astype(f), M) if gather_rays is not None else f(M if own_rays else 0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        inv = 1 / dist
        cos_x *= inv
        cos_e *= inv
        pb = np.maximum(cos_x, 0) / f(np.pi)
        # light sample value pb / pl per unit emission over M samples (pl = pdf x dist^2 /
        # cos_e), times its power heuristic weight against nb cosine rays: with
        # q = pb / (M pl) that is q / (1 + (nb q)^2), which cannot overflow where (M pl)^2 can
        q = pb * np.maximum(cos_e, f(1e-12)) / (f(M) * apdf * dist2)
        w = q / (1 + np.square(nb * q))
        keep = (pb > 0) & (cos_e > f(1e-12)) & np.isfinite(w)
        if face is not None:
            fT = face.T
            keep &= fT[0] * d[0] + fT[1] * d[1] + fT[2] * d[2] > 0
        w = np.where(keep, w, f(0))
    lv = np.flatnonzero(w > 0)
    if not len(lv):
        return w, lv, np.zeros(0, bool), np.zeros(0, bool)
    # the ray's direction unnormalised (d itself), so its reach is in units of dist
    dl = np.empty((len(lv), 3), np.float32)
    for c in range(3):
        dl[:, c] = np.take(d[c], lv)
    il = np.take(inv, lv)
    vis = caster.visible(np.take(origin, lv, 0), dl, np.maximum(f(1 - 1e-4) - f(eps) * il, 0))
    return w, lv, vis, np.take(facing, lv) > 0
