"""Corners: every triangle corner's light, as Cycles bakes colour attributes. Direct light
is point-sampled where the corner sits (so shadow edges stay sharp); indirect light is
interpolated from the patches around the vertex on the same smooth surface, or gathered at
the corner itself on creases and open borders, where surfaces meet."""
from typing import NamedTuple

import numpy as np

from ..common import specular
from ..common.arrays import distinct_keys, repeat_rows, row_dot, row_ids, tile_range
from ..common.emitters import NEAR_RADII, beside_emitters, emit_records, near_points
from ..common.lenses import AIMED_PER_K, balanced
from ..common.memory import release_free
from ..common.parallel import run_chunks
from ..common.sequences import ShiftedLattice
from ..common.topology import border_vertices
from ..common.warps import cosine_directions
from ..scene.textures import point_albedo
from . import nearfield
from .direct import DirectLight, chunks_of
from .refine import under_a_gap
from .solve import count_type

# corners near an emitter take this many times the corner samples, up to the most: what a
# ceiling corner 5 mm from the Cornell lamp (0.8 mm below the ceiling) sees of it is a
# grazing sliver, whose direct light came out 0.091-0.128 over four seeds with 16 x its 128
# samples at medium, 0.115-0.117 with 128 x
NEAR_CORNER_FACTOR, NEAR_CORNER_MAX = 64, 32768
# ... near only within this many times the corner's height off the emitter's plane: the
# sliver it sees beside the rim at a distance r falls off as (height / r)^2 and spreads its
# light evenly over the emitter's samples once r is well past the height (a fine level's
# ceilings round lamps hung 1 cm below them were near out to 4 patch edges, 1.1 m)
NEAR_CORNER_HEIGHTS = 16.0
# corners beside a side with more than this share of close hits across from it (a crease's
# other face or a block's foot within a patch's width) gather too: the light falls off
# across that side, and its mean is off (the Cornell box's corners at medium: 1.88 / 1.87 /
# 2.04 / 2.05 % RMS over seeds 0-3 without, 1.63 / 1.59 / 1.85 / 1.91 % with)
CLOSE_SHARE = 0.05
# with fewer rays a corner than this (draft's 128), a corner's own gather there is noisier
# than the mean it would replace (the window room's corners at draft: 7.0 % -> 13.1 %; at
# medium a quarter of the 1536 rays gives 3.7 %)
CLOSE_MIN_RAYS = 512
# a crease corner with a mirror or glass piece in front casts settings.lens_corner_rays times
# the rays (8 / 3, 8 at high): its cosine rays that meet the piece see the lamp's image or the
# light through the glass, bright and rare (the mirror-and-glass Cornell box's corners at
# medium over seeds 0-3: 2.03-2.47 % RMS with the rays of the other corners, 1.76-2.03 % with
# 2 x, 1.50-1.80 % with 8 / 3 x in 9 s against 5.2 s; twice the aimed rays alone 2.02-2.31 %,
# twice the patches' rays 1.84-2.42 %)
# a crease corner's gather hit farther than this many patch widths off, on an evenly lit
# side, takes the side's mean direct light instead of a light sample and a continuation ray
# of its own: the Cornell box's corners at medium over seeds 0-3 went from 1.63 / 1.59 /
# 1.86 / 1.92 % RMS to 1.57 / 1.52 / 1.79 / 1.86 %, the mean of the four bakes 1.05 -> 1.04 %
# (no bias added); the lamp and window rooms' as they were, with 8 % fewer rays
FAR_WIDTHS = 1.0
# gather at corners on open borders too (where separate objects meet), not only at creases
OPEN_BORDER_GATHER = True
# the gather's chunks free their temporaries on the worker threads, between records that
# stay: every this many chunks the freed pages go back to the system (release_free), else
# the 1M-triangle level holds 0.6 GiB of them by the gather's end
TRIM_EVERY = 8


def build_corners(tr, scene, patches, caster, settings, rng, tracker, emitters, sources, lenses, grow=None,
                  geometry_done=None):
    """Fill tr's corner arrays; returns the number of rays cast. grow: run_chunks' (one
    thread fewer until it is set); geometry_done: an Event set once the corners' geometry
    is made. The corners' geometry first (corner_geometry), then the
    direct light at every corner (corner_direct) and the final gather at the crease and
    border corners (crease_gather); the two draw their sample shifts from rng in that order."""
    # the stage shows (and can be cancelled) from its start: the geometry and the emitter
    # tests before the first ray take seconds at a million triangles
    tracker.update("corners", 0.0, force=True)
    tracker.check("corners")
    rays = corner_geometry(tr, scene, patches, settings, caster)
    tr.contact.release()  # its last question of the bake
    if geometry_done is not None:
        geometry_done.set()
    rays += corner_direct(tr, scene, patches, caster, settings, rng, tracker, emitters, grow)
    return rays + crease_gather(tr, scene, patches, caster, settings, rng, tracker, emitters, sources, lenses, grow)


def _lifted32(tr, eps):
    """The corner points a hair off their face's plane, and their shading normals, which
    weight the light they receive: (n, 3) float32 each."""
    cpoint32 = tr.cpoint.astype(np.float32)
    return cpoint32 + np.float32(eps) * tr.cnormal.astype(np.float32), tr.cshade.astype(np.float32)


def corner_direct(tr, scene, patches, caster, settings, rng, tracker, emitters, grow=None):
    """Direct light at every corner point, settings.corner_samples samples each (and
    NEAR_CORNER_FACTOR times as many at corners right by an emitter): tr.light_corner and
    the emitter records tr.cemit_rows, cemit_tri, cemit_w. Returns the rays cast."""
    n_corners = len(tr.cpoint)
    Mc = int(settings.corner_samples)
    lifted32, cshade32 = _lifted32(tr, caster.eps)
    face32 = tr.cnormal.astype(np.float32) if scene.shading_normal is not None else None

    def points_of(seq):
        def points(groups, m):
            if face32 is None:
                return lifted32[groups], cshade32[groups], seq(groups, m)
            return lifted32[groups], cshade32[groups], seq(groups, m), face32[groups]
        return points

    # plane: emitters sampled in float32 from two numbers (Emitters.sample_plane)
    lighting = DirectLight(scene, caster, emitters, settings.threads, tracker)
    # corners with an emitter right in front of them (the ceiling over the Cornell lamp)
    # need many more samples: what they see of it is a thin, grazing sliver. Near is within
    # a few times the patches' own size there (Patches.edge), tr.csize
    near = near_points(scene, tr.cpoint, tr.csize, tr.cnormal, emitters, NEAR_CORNER_HEIGHTS) \
        if len(emitters) else np.zeros(n_corners, bool)
    # pressed corners take no light (tr.cpressed): no samples. Corners with no emitter within
    # a few patch sizes sample the emitters by area alone; the others take cosine rays of
    # their own as well, sharing the work by multiple importance sampling. By area alone, an
    # emitter beside a corner (the next wall of a glowing room, across a crease) is sampled
    # too rarely where it is closest, and the corners come out dark more often than not (a
    # furnace's corners at draft: 1.77 where all its light is 2.00); far off, the cosine rays
    # rarely meet an emitter, and each costs a closest hit (the 95k-triangle scaling level's
    # corners' direct light 1.5 -> 0.76 s; the Cornell box's corners at medium as they were
    # over seeds 0-3)
    beside = beside_emitters(scene, tr.cpoint, NEAR_RADII * tr.csize, emitters)
    found = None
    points = points_of(ShiftedLattice(n_corners, 5, rng))
    for own, which in ((False, ~beside), (True, beside)):
        free = np.flatnonzero(~tr.cpressed & ~near & which)
        if len(free) or found is None:
            part = lighting.sample(free, n_corners, Mc, points, "corners", own_rays=own, plane=True, grow=grow)
            found = part if found is None else found.replaced(part, free)
    near = np.flatnonzero(near & ~tr.cpressed)
    if len(near):
        close_points = points_of(ShiftedLattice(n_corners, 5, rng))
        found = found.replaced(lighting.sample(near, n_corners, min(NEAR_CORNER_FACTOR * Mc, NEAR_CORNER_MAX),
                                               close_points, "corners",
                                               own_rays=True, plane=True, grow=grow), near)
    tr.light_corner = found.light
    tr.cemit_rows, tr.cemit_tri, tr.cemit_w = found.records
    return found.rays


def crease_gather(tr, scene, patches, caster, settings, rng, tracker, emitters, sources, lenses, grow=None):
    """Final gather at the corners on creases and open borders (tr.cedge): interpolating
    patches there is off by the patch's size on the steep fall-off where two faces meet, so
    each such corner casts settings.crease_rays cosine rays of its own. Fills tr's cg_*,
    cX_*, cn_* and csky arrays (CreaseRecords, joined by _store_crease); returns the rays cast."""
    K = int(settings.crease_rays)
    # corners beside a partly shadowed patch gather too: its mean indirect light spreads the
    # dark side of a shadow edge over the lit one (a floor corner by the Cornell box's tall
    # block: corner RMS 5.2 % on the floor, 2.9 % gathered). Beside a fine mesh's small
    # patches too: the 51k-triangle scaling level's corners at draft (bench.level.level(61000)),
    # against a medium bake of it, 17.3 % RMS with them, 21.2 % without
    beside = np.bincount(tr.interp_rows, weights=tr.shadow_edge[tr.interp_cols], minlength=len(tr.cpoint)) > 0
    close = getattr(tr, "close_share", None)
    if close is not None and K >= CLOSE_MIN_RAYS:
        beside |= np.bincount(tr.interp_rows, weights=close[tr.interp_cols] > CLOSE_SHARE,
                              minlength=len(tr.cpoint)) > 0
    tr.cedge |= beside & ~tr.cpressed
    seq = ShiftedLattice(len(tr.cpoint), 10, rng)
    # corners with a mirror or glass piece in front cast lens_corner_rays x the rays (each
    # gather's records are weighted over its own ray count, so the two sets join as one)
    lensed = lenses.in_front(tr.cpoint, tr.cshade) if len(lenses) and len(emitters) else np.zeros(len(tr.cpoint), bool)
    K_lens = int(round(settings.lens_corner_rays * K))
    sets = [(np.flatnonzero(tr.cedge & ~lensed), K), (np.flatnonzero(tr.cedge & lensed), K_lens)]
    total = max(sum(len(e) * k for e, k in sets), 1)
    # each crease corner's ray count, to weigh one ray's light (reconstruct.lone_rays_capped)
    tr.crease_k = np.zeros(len(tr.cpoint), np.int32)
    for edge, k in sets:
        tr.crease_k[edge] = k
    chunks, res, rays, done = [], [], 0, 0.0
    for edge, k in sets:
        if not len(edge):
            continue
        gather = _CreaseGather(tr, scene, patches, caster, seq, emitters, sources, lenses, k, settings.near_hits)
        part = chunks_of(edge, k)
        share = len(edge) * k / total
        res += run_chunks(part, gather, settings.threads, tracker, "corners",
                          span=(0.5 + 0.5 * done, 0.5 + 0.5 * (done + share)), grow=grow, trim_every=TRIM_EVERY)
        chunks += part
        rays += len(edge) * k
        done += share
    rays += sum(r.rays for r in res)
    _store_crease(tr, chunks, res, settings.near_hits)
    return rays


class CreaseRecords(NamedTuple):
    """One chunk of crease corners' gather; weights are per gather ray (over K).

    runs                   (chunk,) how many form-factor records each corner of the chunk
                           has: the records come in a run per corner, in the chunk's order
    cols, hits             form-factor records corner -> patch side: the side, and how many
                           of the corner's K rays land on it (count_type(K), as the shares
                           below: counts, not float32 shares, since at a million triangles
                           the records are tens of millions, nearly one a ray)
    sky                    (chunk,) the share of each corner's rays that escape
    x_rows, x_src, x_w, x_patch   first-bounce records: light of source x_src (a light, or
                           L + emitting triangle) reflected off patch x_patch into corner x_rows
    x_rays                 how many of the corner's rays each first-bounce record sums
    rays                   rays cast besides the K gather rays per corner
    albedo                 (records, 3) float32 mean albedo where the far hits of each
                           form-factor record landed, or None without textures
    x_albedo               (x records, 3) the albedo at each first-bounce record's hit, or None
    near                   nearfield.NearRecords of the close hits' paths, weights over K
    ind_hits               per form-factor record, how many of its hits take their side's
                           mean indirect light
    dir_hits               per form-factor record, how many of its hits take their side's
                           mean direct light (far off, on an evenly lit side)
    caustic                (rows, emitter triangles, weights over K) of the rays that reach an
                           emitter off a mirror or through glass
    """
    runs: np.ndarray
    cols: np.ndarray
    hits: np.ndarray
    sky: np.ndarray
    x_rows: np.ndarray
    x_src: np.ndarray
    x_w: np.ndarray
    x_patch: np.ndarray
    x_rays: np.ndarray
    rays: int
    albedo: np.ndarray | None
    x_albedo: np.ndarray | None
    near: nearfield.NearRecords
    ind_hits: np.ndarray
    dir_hits: np.ndarray
    caustic: tuple


class _CreaseGather:
    """The gather at crease corners, run_chunks' work on one chunk of corners (a call gives
    its CreaseRecords): K cosine rays per corner from an R_10 lattice shifted per corner.
    Dimensions 0-1 give the direction, 2-5 the light sample at the hit (Sources.sample_one),
    6-7 the continuation ray towards emitters, 8-9 the next ray from a close hit (the near
    field's, nearfield.py)."""

    def __init__(self, tr, scene, patches, caster, seq, emitters, sources, lenses, K, near_hits):
        self.scene, self.patches, self.caster, self.seq = scene, patches, caster, seq
        self.emitters, self.sources, self.K = emitters, sources, K
        self.eps = caster.eps
        self.S = 2 * patches.count
        self.lifted32, self.cshade32 = _lifted32(tr, caster.eps)
        # with shading normals, rays below the face's own plane count for nothing (as in Cycles)
        self.face32 = tr.cnormal.astype(np.float32) if scene.shading_normal is not None else None
        self.normal32 = scene.normal.astype(np.float32)
        self.uneven = tr.uneven
        self.near = nearfield.NearField(scene, patches, caster, sources, tr.uneven, near_hits)
        # rays aimed at mirrors and glass, for the emitters seen in them (lenses.py)
        self.lenses = lenses
        self.aimed = max(1, K // AIMED_PER_K)

    def __call__(self, groups):
        # per-ray work in float32, and on (n, 3) arrays only where embree wants them
        K, S = self.K, self.S
        g = repeat_rows(groups, K)
        u = self.seq(g, tile_range(K, len(groups)))
        n = repeat_rows(self.cshade32[groups], K)
        d, cz = cosine_directions(n, u[:, 0], u[:, 1])
        o = repeat_rows(self.lifted32[groups], K)
        d0 = d
        below = row_dot(d, repeat_rows(self.face32[groups], K)) <= 0 if self.face32 is not None else None
        # off mirrors and through glass to where each ray ends (common/specular.py)
        key = (g.astype(np.int64) * K + tile_range(K, len(groups))) * 2 if self.scene.specular_count else None
        tri, hu, hv, dist, facing, o, d, bent, lost = specular.trace(self.caster, self.scene, o, d, key)
        # below the face, or taken by a mirror: neither a hit nor the sky
        tri[lost] = -2
        if below is not None:
            tri[below] = -2
        caustic, aimed_rays = self.caustics(groups, g, tri, bent, d0, cz)
        hit = np.flatnonzero(tri >= 0)
        th = tri[hit]
        facing = facing[hit]
        dst = 2 * self.patches.locate(th, hu[hit], hv[hit]) + (facing > 0)
        g_hit = g[hit]
        uk, cnt, kinv = distinct_keys(g_hit.astype(np.int64) * S + dst, True)
        # a crease corner sees the floor beside it from a hair away: the texture where each
        # ray lands, not its patch's mean (a patch straddling two checker squares), is what
        # it reflects, for the first bounce and the later ones alike
        alb = point_albedo(self.scene, th, np.stack([hu[hit], hv[hit]], 1))
        # hits closer than a patch's width take their indirect light from their own paths
        # (nearfield.py) instead of their side's mean: the mean averages in what the corner
        # does not see there (a floor patch half under a box), and at a crease the other
        # face's light falls off towards the corner itself (the Cornell box's wall and ceiling:
        # corner RMS 5.08 % with the means on every side but the unevenly lit ones, 3.27 %
        # with one more ray). Facing surfaces (a gap's two sides) keep the mean (frame_gap
        # 9.9 % with one more ray, 4.9 % with the means), unless the side is unevenly lit
        close = nearfield.close_hits(self.patches, self.uneven, dist[hit], dst, np.take(n, hit, 0),
                                     np.take(self.normal32, th, 0), bent[hit])
        n_far = np.bincount(kinv, weights=~close, minlength=len(uk)).astype(np.int64)
        # a hit far off on an evenly lit side takes that side's mean direct light: the point
        # sample there would only add noise (and a shadow ray and a continuation ray)
        by_mean = ~close & ~bent[hit] & ~np.take(self.uneven, dst) & (
            np.take(dist, hit) > FAR_WIDTHS * np.take(self.patches.patch_width, dst >> 1))
        dir_n = np.bincount(kinv, weights=by_mean, minlength=len(uk)).astype(np.int64)
        if alb is not None:
            alb_k = np.stack([np.bincount(kinv, weights=alb[:, c] * ~close, minlength=len(uk)) for c in range(3)], 1)
            alb_k = (alb_k / np.maximum(n_far, 1)[:, None]).astype(np.float32)
        else:
            alb_k = None
        sky = np.bincount(np.searchsorted(groups, g[tri == -1]), minlength=len(groups))
        # the hits but the far ones (above) take the direct light of the hit point itself: a
        # corner at a border sees the far end of the patches beside it, where their light is
        # not their mean (a floor patch half under a block, or a wall patch whose lamp falls
        # off across it)
        y = np.take(o, hit, 0)
        y += np.take(d, hit, 0) * np.take(dist, hit)[:, None]
        ny = np.take(self.normal32, th, 0)
        ny *= -np.sign(facing)[:, None]
        point = np.flatnonzero(~by_mean)
        rows_x, src_x, w_x, pat_x, alb_x, extra = self.first_bounce(
            y[point], ny[point], u, hit[point], g_hit[point], dst[point], alb[point] if alb is not None else None)
        c = np.flatnonzero(close)
        key = g_hit[c].astype(np.int64) * K + hit[c] % K
        near = self.near.follow(g_hit[c], y[c], ny[c], dst[c], alb[c] if alb is not None else None, key,
                                u[hit[c], 8:10])
        n_src = len(self.scene.lights) + len(self.scene.triangles)
        near = nearfield.merged(groups, near, n_src, K)
        near = near._replace(end_rows=_small(near.end_rows), x_rows=_small(near.x_rows), end_side=near.end_side.astype(
            np.int32), x_src=_small(near.x_src))
        if alb is None:
            # untextured, records that differ only in their ray are one: a corner's rays that
            # land on one patch lit by one source weigh as many as they are (nearfield.merged
            # does the same for the close hits' paths)
            rows_x, src_x, pat_x, w_x, n_x = _merged(groups, rows_x, src_x, n_src, pat_x, self.patches.count, w_x)
        else:
            n_x = np.ones(len(w_x), np.int32)
        counts = count_type(K)
        runs = np.bincount(np.searchsorted(groups, uk // S), minlength=len(groups)).astype(np.int32)
        return CreaseRecords(runs, _small(uk % S), cnt.astype(counts), sky / K, _small(rows_x),
                             _small(src_x), (w_x / K).astype(np.float32), _small(pat_x), n_x,
                             extra + near.rays + aimed_rays, alb_k, alb_x, near, n_far.astype(counts),
                             dir_n.astype(counts), caustic)

    def caustics(self, groups, g, tri, bent, d, cz):
        """Records (corners, emitter triangles, weights) of the rays that reach a sampled
        emitter off a mirror or through glass, which the corner's light samples cannot find:
        its cosine rays (g, tri, bent as traced, d their first directions, cz their cosines)
        and the rays it aims at the mirror and glass pieces (lenses.py), and the rays those
        cast."""
        ray = np.flatnonzero(bent)
        if len(ray) and len(self.emitters):
            ray = ray[tri[ray] >= 0]
            ray = ray[self.emitters.prob[tri[ray]] > 0]
        else:
            ray = ray[:0]
        if not len(self.lenses):
            return emit_records(g[ray], tri[ray], np.full(len(ray), 1 / self.K), len(self.lifted32)), 0
        K, N = self.K, self.aimed
        x = self.lifted32[g[ray]].astype(np.float64)
        w = balanced(cz[ray], self.lenses.density(x, d[ray]), K, N)
        rows, tris = [g[ray]], [tri[ray]]
        # N rays into each piece's cone, numbers K.. of the corner's lattice
        J = len(self.lenses)
        G = len(groups)
        ga = repeat_rows(groups, J * N)
        u = self.seq(ga, K + tile_range(J * N, G), slice(0, 2)).astype(np.float64)
        x = self.lifted32[groups].astype(np.float64)
        # ray r of a corner: the (r // J)-th into piece r % J
        da = self.lenses.aimed(repeat_rows(x, N), u.reshape(G * N, J, 2)).reshape(-1, 3)
        corner = np.arange(len(da)) // (J * N)  # each aimed ray's corner among groups
        n = repeat_rows(self.cshade32[groups], J * N).astype(np.float64)
        cos = row_dot(da, n)
        up = cos > 0
        if self.face32 is not None:
            up &= row_dot(da, repeat_rows(self.face32[groups], J * N)) > 0
        live = np.flatnonzero(up)
        if len(live):
            key = ((ga[live].astype(np.int64) * (J * N) + live % (J * N)) * 2 + 1).astype(np.int64)
            o = self.lifted32[groups[corner[live]]]
            t_a, _, _, _, _, _, _, bent_a, _ = specular.trace(self.caster, self.scene, o, da[live].astype(np.float32),
                                                              key)
            ok = np.flatnonzero(bent_a & (t_a >= 0))
            ok = ok[self.emitters.prob[t_a[ok]] > 0]
            hit = live[ok]
            rows.append(ga[hit])
            tris.append(t_a[ok])
            w = np.concatenate([w, balanced(cos[hit], self.lenses.density(x[corner[hit]], da[hit]), K, N)])
        records = emit_records(np.concatenate(rows), np.concatenate(tris), w, len(self.lifted32))
        return records, len(live)

    def first_bounce(self, y, ny, u, hit, g_hit, dst, alb):
        """First-bounce records of the hits at y (normals ny): one light sample each, and
        with emitters one continuation ray that may reach one. Returns rows, sources,
        weights (over one ray), hit patches, albedo (or None) and the rays cast."""
        # one record per ray and source: a ray's light sample and continuation ray that reach
        # the same source are one ray to the cap on lone rays (reconstruct.py)
        idx, src_x, w_x, extra = self.sources.next_event(self.caster, y, ny, u[hit, 2:8], merged=True)
        rows_x, pat_x = g_hit[idx], (dst >> 1)[idx]
        alb_x = alb[idx] if alb is not None else None
        return rows_x, src_x, w_x, pat_x, alb_x, extra


def _small(a):
    """Indices as int32 where they fit: the records are as many as the gather's hits."""
    return a.astype(np.int32) if len(a) and a.max(initial=0) < 2**31 - 1 and a.min(initial=0) >= 0 else a


def _merged(groups, rows, a, a_count, b, b_count, w):
    """Records (rows, a, b) of one chunk of corners (groups, sorted) with equal keys summed:
    (rows, a, b, summed w, how many records each sums). rows are corner indices among
    groups; a < a_count, b < b_count."""
    if not len(rows) or float(len(groups)) * a_count * b_count >= 2.0 ** 62:
        return rows, a, b, w, np.ones(len(rows), np.int32)
    local = np.searchsorted(groups, rows).astype(np.int64)
    key = (local * a_count + a) * b_count + b
    uk, inv = np.unique(key, return_inverse=True)
    inv = inv.reshape(-1)
    summed = np.bincount(inv, weights=w, minlength=len(uk)).astype(np.float32)
    count = np.bincount(inv, minlength=len(uk)).astype(np.int32)
    b_u = uk % b_count
    rest = uk // b_count
    return groups[rest // a_count], rest % a_count, b_u, summed, count


def _store_crease(tr, chunks, res, W):
    """The chunks' CreaseRecords joined into tr's arrays (empty ones without crease corners),
    each chunk's copy let go as its field is joined."""
    textured = bool(res) and res[0].albedo is not None
    parts = [r._asdict() for r in res]
    res.clear()
    for p in parts:
        for name, value in p.pop("near")._asdict().items():
            if name not in ("rays", "end_slope", "x_slope"):
                p["cn_" + name] = value
        p["cc_rows"], p["cc_tri"], p["cc_w"] = p.pop("caustic")

    def joined(field, dtype=np.float64):
        if not parts:
            return np.zeros(0, dtype)
        out = np.concatenate([p.pop(field) for p in parts])
        # the pieces were made on the worker threads, whose heaps keep them once freed: the
        # joined copy comes from fresh pages, and at a million triangles the process would
        # hold both, half a GiB at the end of the gather
        release_free(out.nbytes)
        return out

    # cg_*: per corner a run of records (cg_run_corner, cg_run_len), each a side its rays hit
    # (cg_cols) and how many of them (cg_hits, over the corner's crease_k rays)
    tr.cg_run_corner = np.concatenate(chunks).astype(np.int32) if chunks else np.zeros(0, np.int32)
    tr.cg_run_len = joined("runs", np.int32)
    tr.cg_cols = joined("cols", np.int64)
    tr.cg_hits = joined("hits", np.uint8)
    tr.cX_rows = joined("x_rows", np.int64)
    tr.cX_src = joined("x_src", np.int64)
    tr.cX_w = joined("x_w")
    tr.cX_patch = joined("x_patch", np.int64)
    tr.cX_rays = joined("x_rays", np.int32)
    # albedo where the gather rays landed, per cg and cX record (None: the patches' albedo)
    tr.cg_albedo = joined("albedo") if textured else None
    tr.cX_albedo = joined("x_albedo") if textured else None
    # cg_ind_hits: per record, how many of its hits take their side's mean indirect light;
    # cn_*: the close hits that take it from their paths instead (nearfield.NearRecords)
    tr.cg_ind_hits = joined("ind_hits", np.uint8)
    # cg_dir_hits: how many take their side's mean direct light; the others' direct light is
    # the cX records'
    tr.cg_dir_hits = joined("dir_hits", np.uint8)
    for name, dtype, shape in (("end_rows", np.int64, (0,)), ("end_path", np.int32, (0, W)),
                               ("end_side", np.int32, (0,)), ("end_w", np.float32, (0,)),
                               ("x_rows", np.int64, (0,)), ("x_path", np.int32, (0, W)),
                               ("x_src", np.int64, (0,)), ("x_w", np.float32, (0,))):
        setattr(tr, "cn_" + name, joined("cn_" + name) if parts else np.zeros(shape, dtype))
    for name in ("end_albedo", "x_albedo"):
        setattr(tr, "cn_" + name, joined("cn_" + name) if textured else None)
        for p in parts:
            p.pop("cn_" + name, None)
    # cc_*: emitters the corners' rays reach off mirrors and through glass (caustics)
    tr.cc_rows = joined("cc_rows", np.int64)
    tr.cc_tri = joined("cc_tri", np.int64)
    tr.cc_w = joined("cc_w")
    tr.csky = np.zeros(len(tr.cpoint))
    for groups, p in zip(chunks, parts):
        tr.csky[groups] = p["sky"]


def corner_geometry(tr, scene, patches, settings, caster):
    """Unique corner points (vertex, plane) and the sides whose indirect light they average;
    returns the rays cast (one per triangle corner, to tell which lie in a gap).

    A corner averages the corner patches of all triangles around its vertex whose normal is
    within hard_edge_degrees of its own (either side, to allow flipped winding): lighting
    stays continuous across smooth surfaces and material borders, and breaks at hard edges."""
    inset = 4 * caster.eps
    tris = scene.triangles
    valid = np.flatnonzero(scene.valid)
    T = len(tris)
    ct = np.repeat(valid, 3)
    ck = np.tile(np.arange(3), len(valid))
    cv = tris[ct, ck]
    cn = scene.normal[ct]
    cs = cn if scene.shading_normal is None else scene.shading_normal[ct, ck]
    # a hair inside the corner's triangle, as Cycles bakes it: a corner where walls meet would
    # otherwise sit on the other wall's plane and shadow itself. Four ray offsets: the Cornell
    # box's corners agree best at eight (RMS 5.04 % at medium, 5.10 % at four, 5.44 % at one),
    # but so far in a corner on a gap's rim (a wall on a frame's outline, 2 mm behind it)
    # falls in the frame's shadow (frame_gap 8.4 % at eight, 4.9 % at four, 4.3 % at one)
    p = scene.vertices[cv]
    towards = scene.vertices[tris[ct]].mean(1) - p
    length = np.linalg.norm(towards, axis=1, keepdims=True)
    # a corner whose shading normal leans off its face moves in only a lift: Cycles shades
    # it at its vertex, where light from past the face's edge still reaches it
    shift = np.where(np.einsum("ij,ij->i", cs, cn) < np.cos(np.radians(1.0)), caster.eps, inset)
    point = p + towards / np.maximum(length, 1e-300) * np.minimum(shift, 0.25 * length[:, 0])[:, None]
    # one (corners, 3) array is 70 MB at a million triangles, and the solve runs beside this
    del p, towards, length, shift
    # pressed against another surface (under a box standing on the floor), that point takes no
    # light; at a vertex on the box's rim the floor's corners outside it still do
    pressed = tr.contact.pressed(ct, point)
    # at a vertex on the rim of a gap narrower than a patch (a ceiling above a lamp's edge),
    # the corners whose face runs into the gap see it and the others the room: apart
    gap = under_a_gap(scene, caster, point, cn, patches.width[ct].astype(np.float64))
    # corners at one vertex on one plane with one shading normal, pressed or not, in a gap or
    # not, share one sample point
    # (in int32: at a million triangles each int64 column of the key is 24 MB)
    q = np.round(cn * 1e4).astype(np.int32)
    key = np.stack([cv.astype(np.int32), q[:, 0], q[:, 1], q[:, 2], pressed, gap], 1)
    if scene.shading_normal is not None:
        key = np.concatenate([key, np.round(cs * 1e4).astype(np.int32)], 1)
    # ... and, where a wall stands on the vertex (an open box on a floor's grid line), on one
    # side of it: the floor's corners inside the box and outside it see different rooms
    group = row_ids(key)
    del q, key
    walled, side, wall_rays = _walls_between(group, point + caster.eps * cn, caster)
    _, first, inv = np.unique(group * (len(group) + WALL_ROUNDS + 2) + side, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    tr.corner_of = np.full((T, 3), -1, np.int64)
    tr.corner_of[ct, ck] = inv
    tr.cpoint = point[first]
    tr.cpressed = pressed[first]
    tr.cnormal = cn[first]
    tr.cshade = cs[first]
    tr.cvertex = cv[first]
    tr.csize = patches.edge[ct[first]].astype(np.float64)
    # pairs (unique corner, triangle corner) at the same vertex
    order = np.argsort(cv, kind="stable")
    sv = cv[order]
    starts = np.searchsorted(sv, tr.cvertex, side="left")
    ends = np.searchsorted(sv, tr.cvertex, side="right")
    size = ends - starts
    # int32 (below 2^31 corners): the pairs are a few per triangle corner
    rows = np.repeat(np.arange(len(tr.cvertex), dtype=np.int32), size)
    # each pair's place in order: its vertex's first place there, plus its rank in its run
    at = np.arange(size.sum(), dtype=np.int32) + np.repeat((starts - np.cumsum(size) + size).astype(np.int32), size)
    other = order.astype(np.int32)[at]
    del at
    cosang = np.einsum("ij,ij->i", tr.cnormal[rows], cn[other])
    lim = np.cos(np.radians(settings.hard_edge_degrees))
    keep = np.abs(cosang) >= lim
    # and the indirect light of the patches on the same side of a gap's rim
    same_side = (gap[other] == gap[first][rows]) & (side[other] == side[first][rows])
    # corners on a crease see the other face up close; their indirect light is gathered there
    tr.cedge = np.bincount(rows[~keep], minlength=len(tr.cvertex)) > 0
    # ... and so do corners on an open border, where another object often meets this one
    border = border_vertices(tris[valid], len(scene.vertices))
    tr.cedge |= border[tr.cvertex] & OPEN_BORDER_GATHER
    # ... and corners whose shading normal leans off their face as far as a crease: the
    # patches around them, lit by the faces' own normals, are not what that normal receives
    tr.cedge |= np.einsum("ij,ij->i", tr.cshade, tr.cnormal) < lim
    # ... and corners in a gap narrower than a patch or on its rim: the light there changes
    # across a patch's width, which interpolation cannot follow (at a rim, the patches around
    # the vertex lie half outside the gap, or half in it)
    tr.cedge |= (np.bincount(cv, weights=gap, minlength=len(scene.vertices)) > 0)[tr.cvertex]
    # ... and corners at a vertex a wall stands on: the wall meets them as a crease does
    tr.cedge |= (np.bincount(cv, weights=walled, minlength=len(scene.vertices)) > 0)[tr.cvertex]
    # ... and corners of triangles split finer for a gap or a footprint: the patches around
    # them hold slivers of the gap's light, which a mean spreads a patch's width out
    if patches.sub is not None:
        fine = np.zeros(T, bool)
        fine[patches.tri[patches.sub[patches.cell] > 1]] = True
        near = np.zeros(len(scene.vertices), bool)
        near[tris[fine].reshape(-1)] = True
        tr.cedge |= near[tr.cvertex]
    tr.cedge &= ~tr.cpressed
    sel = keep & same_side
    rows, other, cosang = rows[sel], other[sel], cosang[sel]
    patch = patches.corner_patch[ct[other], ck[other]]
    side = 2 * patch + (cosang < 0)
    w = patches.area[patch] * (tr.active[side])
    tot = np.bincount(rows, weights=w, minlength=len(tr.cvertex))
    tr.interp_rows = rows
    tr.interp_cols = side.astype(np.int32) if 2 * patches.count < 2**31 else side
    tr.interp_w = w / np.maximum(tot[rows], 1e-300)
    # the temporaries above were many times what stays (the solve works beside this)
    release_free()
    return len(ct) + wall_rays  # the gap and wall tests' rays


# rounds of splitting one vertex's corners by walls; a vertex walled into more parts than
# this gives each leftover corner a sample point of its own
WALL_ROUNDS = 3


def _walls_between(group, lifted, caster):
    """Which triangle corners of one group (n,) (one vertex, plane, ...) are cut off from each
    other by a surface standing on the vertex: one short ray from each corner's lifted point
    (n, 3) to its group's first corner's. Returns (n,) bool whether the corner's vertex is
    walled, (n,) int64 side ids (below n + WALL_ROUNDS + 2) that split the groups, and the
    rays cast."""
    n = len(group)
    side = np.zeros(n, np.int64)
    settled = np.zeros(n, bool)
    walled = np.zeros(n, bool)
    rays = 0
    for r in range(1, WALL_ROUNDS + 1):
        _, first, inv = np.unique(group * (n + WALL_ROUNDS + 2) + side, return_index=True, return_inverse=True)
        rep = first[inv.reshape(-1)]
        settled[rep] = True
        test = np.flatnonzero(~settled)
        if not len(test):
            break
        seg = lifted[test] - lifted[rep[test]]
        dist = np.linalg.norm(seg, axis=1)
        ok = dist > 0
        seen = np.ones(len(test), bool)
        seen[ok] = caster.visible(lifted[rep[test[ok]]], seg[ok] / dist[ok, None], dist[ok])
        rays += int(ok.sum())
        settled[test[seen]] = True
        cut = test[~seen]
        walled[cut] = walled[rep[cut]] = True
        side[cut] = r
    loose = np.flatnonzero(~settled)
    side[loose] = WALL_ROUNDS + 1 + loose
    return walled, side, rays
