"""Light transport that depends on geometry only: form factors and light visibility.

Nothing here looks at albedo, emission values or light power (the emitters are sampled by
area and the lights with equal chances, common/emitters.py), so a relight can re-solve
from these arrays without casting a ray, and equals a new bake with the same seed.

Notation: a patch side s = 2 p + b (b = 0 front, 1 back) has normal (1 - 2 b) n_p.
Incident light is kept as H = E / pi (what a Cycles DIFFUSE bake with no colour gives).
"""
import functools
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..cluster.remote_csr import pieces_matrix
from ..common import specular
from ..common.arrays import distinct_per_row, repeat_rows, row_dot
from ..common.emitters import Emitters, Sources, emit_records, near_patches, power_heuristic
from ..common.lenses import AIMED_PER_N, Lenses, balanced
from ..common.memory import release_free
from ..common.parallel import run_chunks
from ..common.sequences import OffsetLattice, ShiftedLattice, hashed_uniform, lattice_points
from ..common.topology import interior_backs
from ..common.warps import fold_into_triangle
from .corners import build_corners
from .direct import DirectLight, chunks_of
from .nearfield import FACING
from .patches import cell_areas, per_area
from .pressed import capped_scale, pressed_patches, side_scale
from .solve import CSR


class Transport:
    """Arrays, all for a fixed scene geometry and a fixed seed:
    F_csr                 form factors side -> side, in pieces sorted by row (solve.PiecesCSR)
    sky                   (S,) fraction of each side's hemisphere that sees the sky
    light_side            (L, S) H per unit light power (white) at each side, shadowed
    emit_rows, emit_tri, emit_w   H at side rows per unit emission of triangle emit_tri
    corner_*              the same for corner points (light_corner, cemit_*), plus
    interp_rows, interp_cols, interp_w   corner <- side weights for the indirect part
    scale                 (S,) factor on each side's incident light: 1 / the part of it that
                          no other surface presses (pressed.side_scale), capped once the
                          gather is merged by what its rays reach (pressed.capped_scale)
    uneven                (S,) sides whose hit points get their own direct-light samples
    shadow_edge           (S,) the uneven sides something casts a shadow edge over
    close_share           (S,) the share of each side's gather rays that hit a surface across
                          from it within a patch's width
    side_rays             (S,) the gather rays each side casts once its probes hit something
                          (side_rays)
    X_rows, X_patch, X_src, X_w   first bounce: light reflected off patch X_patch into side
                          X_rows, per unit of source X_src (a light, or L + emitting triangle)
    caustic_rows, caustic_tri, caustic_w   H at side rows per unit emission of triangle
                          caustic_tri, reached off mirrors or through glass: indirect light
    """


def _sides_geometry(patches):
    """Each side's normal, tangent and bitangent, (S, 3) float32 each: worked out per patch
    in float64, then repeated in float32 (the rays are cast in float32)."""
    c = patches.corners
    t = c[:, 1] - c[:, 0]
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    normal = patches.normal  # made when asked (Patches.normal): once here
    b = np.cross(normal, t)
    n = np.repeat(normal.astype(np.float32), 2, axis=0)
    n[1::2] *= -1
    return n, np.repeat(t.astype(np.float32), 2, axis=0), np.repeat(b.astype(np.float32), 2, axis=0)


def build(scene, patches, caster, contact, free, settings, rng, tracker, patch_area=None):
    """The sides' transport: direct light, form factors and first-bounce records. Returns
    it with two functions the caller runs on two threads at once: merge(flag), which turns
    the gather's chunks into the solve's arrays (merge_gather), and corners(grow), which adds
    the corners' arrays (build_corners) and returns their ray count. The solve needs only
    merge's. contact tells pressed points (contact.Contact), free (P,) each patch's free
    fraction (pressed.free_fraction), patch_area the area of the preset's patches (side_rays;
    None: every side casts settings.rays_per_patch). The parts: which sides take part, the sample shifts,
    the direct light at the sides (side_direct), the gather (form_factors), then merge and
    corners."""
    tr = Transport()
    S = 2 * patches.count
    N = int(settings.rays_per_patch)
    interior = interior_backs(scene)
    active = np.ones(S, bool)
    active[1::2] = ~interior[patches.tri]
    # a front side pressed against another surface all over (a box's bottom on the floor)
    # receives nothing and is seen by nothing: it takes no part; one pressed in part takes
    # the light of its free part (pressed.py)
    tr.contact = contact
    active[0::2] &= ~pressed_patches(contact, patches)
    tr.active = active
    tr.scale = side_scale(free, active).astype(np.float32)  # (sides,) arrays in float32: 13 MiB at 1M triangles
    emitters = Emitters(scene)
    tr.emitter_tris = emitters.tris

    # a side's gather rays: an R_10 lattice shifted per side. Dimensions 0-1 (where on the
    # patch a ray starts) and 2-3 (its direction) come from tables (OffsetLattice), each
    # block with an offset of its own; 4-9 (the hit point's light samples) from a shift
    # drawn from the whole cube. Blocks sharing one offset would tie what each block draws
    # to the others' the same way on every side, so that their errors add up instead of
    # averaging out over the sides (the hit points' light samples tied to the rays'
    # directions put the corners well off Cycles). The shifts are drawn from rng in this
    # order, the corners' after them.
    gather_seq = ShiftedLattice(S, 10, rng)
    gather_seq.prepare(N)
    gather_rows = (OffsetLattice(S, rng), OffsetLattice(S, rng))
    light_rows = (OffsetLattice(S, rng), OffsetLattice(S, rng))  # the point, the light's numbers
    sources = Sources(scene, emitters)

    side_n32, side_t32, side_b32 = _sides_geometry(patches)
    sides_all = np.flatnonzero(active)
    lenses = Lenses(scene if len(emitters) else None)
    # a side with a mirror or glass piece in front casts all its rays: its aimed rays are
    # among them, and its probes may well all miss a small piece
    ahead = np.zeros(S, bool)
    if len(lenses):
        ahead[sides_all] = lenses.in_front(patches.corners.mean(1)[sides_all >> 1], side_n32[sides_all])
    rays = np.full(S, N, np.int32)
    if patch_area is not None:
        # refined patches cast as many as their cell: what they are split finer for (light
        # trapped in a gap) needs their rays as it did the cell's
        rays = np.repeat(side_rays(cell_areas(scene, patches.n)[patches.tri], N, patch_area), 2)
        rays[ahead] = N
    tr.side_rays = rays
    direct_records, direct_rays = side_direct(tr, scene, patches, caster, settings, tracker, emitters, sides_all,
                                              side_n32, light_rows, rays)
    # per destination (patch side, or S for rays that hit nothing), per triangle and a last
    # entry for misses (triangle -1)
    ctx = _GatherContext(patches, scene, caster, caster.eps, side_n32, side_t32, side_b32, gather_seq,
                         np.append(tr.uneven, [False, False]), sources, emitters, N, int(settings.light_samples), S,
                         len(scene.triangles), scene.normal.astype(np.float32),
                         gather_rows, _gather_tables(OffsetLattice.length(N)), np.append(emitters.prob > 0, False),
                         lenses, probe_count(N))
    results, tr.sky, tr.close_share, gather_rays = form_factors(ctx, sides_all, rays, ahead, settings.threads,
                                                                tracker)
    tr.ray_count = direct_rays + gather_rays
    merge = functools.partial(merge_gather, tr, results, direct_records, settings.threads)

    def corners(grow=None, geometry_done=None):
        """Adds the corners' arrays to tr; returns the rays they cast. With grow (an Event),
        they trace on one thread fewer until it is set; geometry_done (an Event) is set once
        their geometry is made (build_corners)."""
        return build_corners(tr, scene, patches, caster, settings, rng, tracker, emitters, sources, lenses, grow,
                             geometry_done)
    # the gather's context (its sample shifts, the sides' frames) goes once its rays are cast:
    # the corners' closure keeps only what they use
    del ctx
    return tr, merge, corners


def side_direct(tr, scene, patches, caster, settings, tracker, emitters, sides, side_n32, light_rows, rays):
    """Direct light at settings.light_samples points spread over each of `sides`, weighed
    against their gathers' rays (S,) (side_rays: a fine mesh's take the same samples,
    fewer of them biased its light dark): tr.light_side, tr.shadow_edge (the sides
    something casts a shadow edge over) and tr.uneven (the sides whose samples disagree,
    shadowed or by a lamp hiding part of itself, and the sides by an emitter: their gather
    hits get light samples of their own). Returns the emitter records (rows, triangles,
    weights) and the rays cast."""
    S = 2 * patches.count
    M = int(settings.light_samples)
    o32, e1_32, e2_32 = patches.edges(np.float32)
    tab_p, tab_u = _point_tables(OffsetLattice.length(M))

    def side_points(groups, m):
        # DirectLight lays its samples out (side, sample 0..M-1): per side, its M points are
        # one small matrix product of [r1, r2, 1] with (edge 1, edge 2, origin)
        t = groups[::M]
        p = t >> 1
        frame = np.stack([e1_32[p], e2_32[p], o32[p]], 1)
        x = np.matmul(light_rows[0].runs(tab_p, t, 0, M), frame).reshape(-1, 3)
        return x, repeat_rows(side_n32[t], M), light_rows[1].runs(tab_u, t, 0, M, axis=1).reshape(3, -1).T

    # plane: emitters sampled in float32 from two numbers (Emitters.sample_plane)
    lighting = DirectLight(scene, caster, emitters, settings.threads, tracker)
    found = lighting.sample(sides, S, M, side_points, "direct light", gather_rays=rays.astype(np.float64),
                            plane=True)
    tr.light_side = found.light
    tr.shadow_edge = found.shadowed
    tr.uneven = found.partial | np.repeat(near_patches(scene, patches, emitters), 2)
    return found.records, found.rays


def probe_count(N):
    """The first gather rays of each side, cast by all (form_factors)."""
    return min(N, max(16, N // 16))


# a patch under half the preset's patch area casts rays in proportion to its area, down to
# this share of the preset's: a mesh finer than the preset's patches (each triangle a patch)
# then costs the preset's rays per unit area, not per triangle. The scaling level of 245k
# triangles at draft (its 439k patches far under the preset's 1500 over the level), /tmp
# script: form factors 22.7 -> 5.9 s
FEWEST_RAYS = 1 / 8


def side_rays(area, N, patch_area):
    """(P,) int32 gather rays of each patch's sides, from the patches' areas (P,): N at half
    the preset's patch area (patch_area) and above, fewer below (patches.per_area: the ray
    classes share their chunks), at least FEWEST_RAYS x N and the probe rays."""
    return np.maximum(per_area(area, N, patch_area, FEWEST_RAYS), probe_count(N)).astype(np.int32)


def form_factors(ctx, sides, rays, ahead, threads, tracker):
    """Cosine-weighted gather rays from every one of `sides`, rays (S,) of them a side, in
    two passes: `probe` rays from each, then the rest only from the sides whose probes hit
    something or that have a mirror or glass piece ahead (S,) (the others see (almost) only
    the sky: their probes are their estimate). A
    chunk holds sides of one ray count. Returns the chunks' _GatherChunks (probe pass
    first), each side's sky fraction and close share (S,) each (_GatherChunk.close over the
    side's rays), and the rays cast."""
    S, probe = ctx.S, ctx.probe
    gather = functools.partial(_gather, ctx)
    classes = [(int(n), sides[rays[sides] == n]) for n in np.unique(rays[sides])]

    def weight(task):
        return len(task[0]) * (task[2] - task[1])

    tasks = [(c, 0, probe, n) for n, group in classes for c in chunks_of(group, probe)]
    cast = float(np.sum(rays[sides])) or 1.0
    res_probe = run_chunks(tasks, gather, threads, tracker, "form factors", weight_of=weight,
                           span=(0.0, probe * len(sides) / cast), keep="piece")
    hits_probe = np.zeros(S, np.int64)
    sky_count = np.zeros(S)
    for (chunk, _, _, _), r in zip(tasks, res_probe):
        # a probe that turned at a mirror or glass counts as a hit even if it escaped: what
        # lies beyond is seen through a small opening, which the probes alone would miss
        hits_probe[chunk] += probe - r.sky + (0 if r.turned is None else r.turned)
        sky_count[chunk] += r.sky
    rest = sides[((hits_probe[sides] > 0) | ahead[sides]) & (rays[sides] > probe)]
    rays_used = np.zeros(S)
    rays_used[sides] = probe
    rays_used[rest] = rays[rest]
    tasks2 = [(c, probe, n, n) for n, _ in classes if n > probe
              for c in chunks_of(rest[rays[rest] == n], n - probe)]
    res_rest = run_chunks(tasks2, gather, threads, tracker, "form factors", weight_of=weight,
                          span=(probe * len(sides) / cast, 1.0), keep="piece") if tasks2 else []
    for (chunk, _, _, _), r in zip(tasks2, res_rest):
        sky_count[chunk] += r.sky
    results = res_probe + res_rest
    close = np.zeros(S)
    for (chunk, _, _, _), r in zip(tasks + tasks2, results):
        close[chunk] += r.close
        r.close = None
    cast_rays = len(sides) * probe + int(np.sum(rays[rest] - probe)) + sum(r.rays for r in results)
    sky = np.where(rays_used > 0, sky_count / np.maximum(rays_used, 1), 0.0).astype(np.float32)
    return results, sky, (close / np.maximum(rays_used, 1)).astype(np.float32), cast_rays


def merge_gather(tr, results, direct_records, threads, flag):
    """The gather chunks' records (results, emptied) into the solve's arrays, the emitter
    records of the sides' direct light (direct_records) before the gather's, and tr.scale
    capped by what each side's rays reach. Only the solve needs them, so this runs on its
    thread while the corners are traced; flag (Tracker or StopFlag) is polled between fields."""
    S = len(tr.active)
    eparts = [(r.e_rows, r.e_tri, r.e_w) for r in results if r.e_rows is not None]
    cparts = [(r.c_rows, r.c_tri, r.c_w) for r in results if r.c_rows is not None]
    for r in results:
        r.e_rows = r.e_tri = r.e_w = r.c_rows = r.c_tri = r.c_w = None
    # F stays in the chunks' pieces (each sorted by row, made by the workers): no copy of
    # all of it is made
    pieces = [r.piece for r in results]
    for r in results:
        r.piece = None
    tr.F_csr = pieces_matrix(pieces, S, threads)  # on a cluster, the pieces stay with the workers
    tr.nnz = tr.F_csr.nnz
    # a side's scale is capped by what its rays reach (pressed.capped_scale)
    reach = (tr.F_csr @ tr.active[:, None].astype(np.float64))[:, 0] + tr.sky
    tr.scale = capped_scale(tr.scale, reach).astype(np.float32)
    del reach
    # first-bounce records: (side, hit patch, source, weight); source < L is a light,
    # else L + triangle
    tr.X_rows = _take(results, "x_rows", np.zeros(0, np.int32))
    tr.X_patch = _take(results, "x_patch", np.zeros(0, np.int32))
    tr.X_src = _take(results, "x_src", np.zeros(0, np.int32))
    tr.X_w = _take(results, "x_w", np.zeros(0, np.float32))
    results.clear()
    flag.check("form factors")
    er, et, ew = direct_records
    tr.emit_rows = np.concatenate([er] + [e[0] for e in eparts])
    tr.emit_tri = np.concatenate([et] + [e[1] for e in eparts])
    tr.emit_w = np.concatenate([ew] + [e[2] for e in eparts])
    tr.caustic_rows, tr.caustic_tri, tr.caustic_w = _caustics(cparts)


def _caustics(parts):
    """(rows, triangles, weights) joined from a gather's caustic records (empty without)."""
    if not parts:
        return np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0, np.float32)
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(3))


def _take(results, field, empty):
    """Concatenate `field` of every chunk's result, dropping the chunks' copies."""
    parts = [getattr(r, field) for r in results]
    for r in results:
        setattr(r, field, None)
    merged = np.concatenate(parts) if parts else empty
    del parts
    release_free(merged.nbytes)
    return merged


class _GatherContext(NamedTuple):
    """What every gather chunk reads: side_n, side_t, side_b (S, 3) float32 each side's
    frame; gather_seq the R_10 shifts (dimensions 4-9); uneven (S + 1,) and emitting (T + 1,)
    with a last False entry for misses; normal32 (T, 3) the triangles' normals; gather_rows
    the OffsetLattices and gather_tables the _gather_tables of dimensions 0-1 and 2-3."""
    patches: object
    scene: object
    caster: object
    eps: float
    side_n: np.ndarray
    side_t: np.ndarray
    side_b: np.ndarray
    gather_seq: ShiftedLattice
    uneven: np.ndarray
    sources: Sources
    emitters: Emitters
    N: int
    M: int
    S: int
    T: int
    normal32: np.ndarray
    gather_rows: tuple
    gather_tables: tuple
    emitting: np.ndarray
    lenses: Lenses
    probe: int


@dataclass(slots=True)
class _GatherChunk:
    """One gather chunk's records (fields are set to None as the merge takes them):
    piece       form factors of its sides, a CSR sorted by row (hits / N)
    sky         (sides,) rays of each side that escaped
    e_rows, e_tri, e_w   emitter hits (MIS records), or None without any
    x_rows, x_src, x_w, x_patch   first-bounce records (side, source, weight, hit patch)
    rays        rays cast besides the gather rays (light samples, continuation rays)
    c_rows, c_tri, c_w   emitter hits off mirrors or through glass (caustics), or None
    turned      (sides,) rays of each side that turned at a mirror or glass, or None
    close       (sides,) rays of each side that hit a surface across from it within a
                patch's width (a crease's other face, a block on the floor)"""
    piece: object
    sky: np.ndarray
    e_rows: np.ndarray | None
    e_tri: np.ndarray | None
    e_w: np.ndarray | None
    x_rows: np.ndarray
    x_src: np.ndarray
    x_w: np.ndarray
    rays: int
    x_patch: np.ndarray
    c_rows: np.ndarray | None = None
    c_tri: np.ndarray | None = None
    c_w: np.ndarray | None = None
    turned: np.ndarray | None = None
    close: np.ndarray | None = None


@functools.lru_cache(maxsize=4)
def _gather_tables(length):
    """Per lattice point (R_10, dimensions 0-3): where on a patch a gather ray starts,
    [r1, r2, 1] folded into the triangle, and its cosine-weighted direction in the side's
    frame, [x, y, cos]: (length, 3) float32 each, shared by every bake (seed-independent)."""
    u = lattice_points(10, length, 4)
    r1, r2 = u[:, 0].copy(), u[:, 1].copy()
    fold_into_triangle(r1, r2)
    start = np.stack([r1, r2, np.ones(length)], 1).astype(np.float32)
    # float32 from here: NumPy's float32 sin and cos are vectorised, its float64 ones not
    a, phi = u[:, 2].astype(np.float32), (2 * np.pi * u[:, 3]).astype(np.float32)
    r = np.sqrt(a)
    way = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - a)], 1)
    start.flags.writeable = way.flags.writeable = False
    return start, way


@functools.lru_cache(maxsize=4)
def _point_tables(length):
    """Per lattice point (R_5): a light sample's point on a patch, [r1, r2, 1] folded into
    the triangle, (length, 3), and its three numbers for the light, (3, length); float32."""
    u = lattice_points(5, length)
    r1, r2 = u[:, 0].copy(), u[:, 1].copy()
    fold_into_triangle(r1, r2)
    point = np.stack([r1, r2, np.ones(length)], 1).astype(np.float32)
    light = np.ascontiguousarray(u[:, 2:].T, np.float32)
    point.flags.writeable = light.flags.writeable = False
    return point, light


def _gather_rays(ctx, sides, m0, m1):
    """Cosine-weighted rays m0..m1-1 of each side: origins and directions (n, 3) and the
    local directions (n, 3) (the last column the cosine), laid out (side, ray). Each side's
    samples are a run of rows of the shared tables; one small matrix product per side
    turns them into world coordinates."""
    patches, side_n, side_t, side_b, eps = ctx.patches, ctx.side_n, ctx.side_t, ctx.side_b, ctx.eps
    (start_rows, way_rows), (start, way) = ctx.gather_rows, ctx.gather_tables
    ns = len(sides)
    o, e1, e2 = patches.edges(np.float32)
    p = sides >> 1
    frame = np.empty((ns, 6, 3), np.float32)
    frame[:, 0], frame[:, 1] = e1[p], e2[p]
    frame[:, 2] = o[p] + np.float32(eps) * side_n[sides]
    frame[:, 3], frame[:, 4], frame[:, 5] = side_t[sides], side_b[sides], side_n[sides]
    local = way_rows.runs(way, sides, m0, m1)
    origin = np.matmul(start_rows.runs(start, sides, m0, m1), frame[:, :3])
    d = np.matmul(local, frame[:, 3:])
    return origin.reshape(-1, 3), d.reshape(-1, 3), local.reshape(-1, 3)


def aimed_count(ctx, n):
    """Rays a side of n gather rays aims at each mirror or glass piece (lenses.py): one from
    every AIMED_PER_N-th of its gather rays after the probes (a side whose probes find
    nothing casts no more rays, and none with a piece in front of it is among those)."""
    return len(range(ctx.probe, n, AIMED_PER_N))


def _aimed(ctx, sides, m0, m1, start, rays):
    """The rays the chunk's sides (of `rays` gather rays each) aim at the mirror and glass pieces,
    from the start points (side, ray) of every AIMED_PER_N-th gather ray m0..m1-1: (local side, emitter triangle,
    weight) of those that reach an emitter after a turn, and the rays cast."""
    scene, lenses, k = ctx.scene, ctx.lenses, m1 - m0
    J = len(lenses)
    cols = np.arange(0, k, AIMED_PER_N)
    local = np.repeat(np.arange(len(sides)), len(cols))
    ray = local * k + np.tile(cols, len(sides))
    m = m0 + ray % k
    x = start[ray].astype(np.float64)
    # the side's lattice numbers of the ray, turned by a fixed amount per piece
    u = ctx.gather_seq(sides[local], m, slice(4, 6)).astype(np.float64)
    u = (u[:, None, :] + hashed_uniform(np.arange(2 * J), 7).reshape(1, J, 2)) % 1.0
    d = lenses.aimed(x, u).reshape(-1, 3)
    n = ctx.side_n[sides[local]].astype(np.float64)
    cos = row_dot(d, np.repeat(n, J, 0))
    live = np.flatnonzero(cos > 0)
    empty = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
    if not len(live):
        return (*empty, 0)
    r = live // J
    key = (np.int64(1) << 48) + (sides[local[r]].astype(np.int64) * ctx.N + m[r]) * J + live % J
    tri, _, _, _, _, _, _, bent, _ = specular.trace(ctx.caster, scene, x[r].astype(np.float32),
                                                    d[live].astype(np.float32), key)
    ok = np.flatnonzero(bent & (tri >= 0))
    ok = ok[ctx.emitting[tri[ok]]]
    if not len(ok):
        return (*empty, len(live))
    w = balanced(cos[live[ok]], lenses.density(x[r[ok]], d[live[ok]]), rays, aimed_count(ctx, rays))
    return local[r[ok]], tri[ok], w, len(live)


def _gather(ctx, task):
    """Gather rays of `task` = (sides, first ray, end ray, the sides' own ray count N):
    form-factor entries, sky counts, emitter hits (MIS records) and first-bounce records for
    one chunk, a _GatherChunk."""
    patches, scene, caster, gather_seq, uneven = ctx.patches, ctx.scene, ctx.caster, ctx.gather_seq, ctx.uneven
    sources, emitters, normal32, emitting = ctx.sources, ctx.emitters, ctx.normal32, ctx.emitting
    M, S, T = ctx.M, ctx.S, ctx.T
    sides, m0, m1, N = task
    k = m1 - m0
    origin, d, local_d = _gather_rays(ctx, sides, m0, m1)
    start, way = origin, d  # specular.trace leaves them as they are
    ns = len(sides)
    # off mirrors and through glass to where each ray ends (common/specular.py)
    key = None
    if scene.specular_count:
        key = np.repeat(sides.astype(np.int64), k) * ctx.N + np.tile(np.arange(m0, m1), ns)
    tri, hu, hv, dist, facing, origin, d, bent, lost = specular.trace(caster, scene, origin, d, key)
    # every ray, hit or not, gets a destination: the patch side it hit, S for the sky, S + 1
    # for a ray a mirror took (one pass each over all rays instead of gathers down to the
    # hits; locate gives a miss, triangle -1, some patch, replaced here)
    dst = patches.locate(tri, hu, hv)
    dst *= 2
    dst += facing > 0
    dst[tri < 0] = S
    dst[lost] = S + 1
    # entries: the distinct (side, destination) pairs; rays are laid out (side, ray)
    lk, col, cnt = distinct_per_row(dst.reshape(ns, k))
    to_sky = col == S
    sky = np.bincount(lk[to_sky], weights=cnt[to_sky], minlength=ns).astype(np.int64)
    on_patch = col < S
    # a side with any hit had all N rays (its probe rays and the rest): F = hits / N
    piece = CSR([sides[lk[on_patch]].astype(np.int32), col[on_patch].astype(np.int32), cnt[on_patch]], S,
                unit=1 / N)
    # next-event estimation at every hit point: the first bounce then sees each point's
    # own direct light, not its patch's mean (a patch half over a lamp would leak light)
    # (only on patches whose own samples disagree; an evenly lit patch's mean is exact enough)
    sel = np.flatnonzero(uneven[dst])  # uneven has S + 2 entries, the last two (sky, lost) False
    local = sel // k
    u_sel = gather_seq(sides[local], m0 + sel % k, slice(4, 10))
    y_hit = np.take(origin, sel, 0)
    y_hit += np.take(d, sel, 0) * np.take(dist, sel)[:, None]
    ny = np.take(normal32, tri[sel], 0)
    ny *= -np.sign(facing[sel])[:, None]
    idx, srcs, vals, extra = sources.next_event(caster, y_hit, ny, u_sel[:, 0:6])
    # first-bounce records keyed (local side, hit patch, source), summed per key
    n_src = np.int64(len(scene.lights) + T)
    recs = (local * np.int64(patches.count) + (dst[sel] >> 1))[idx]
    xk, xinv = np.unique(recs * n_src + srcs, return_inverse=True)
    x_w = (np.bincount(xinv, weights=vals) / N).astype(np.float32)
    x_src = (xk % n_src).astype(np.int32)
    xk //= n_src
    x_rows = sides[xk // patches.count].astype(np.int32)
    x_patch = (xk % patches.count).astype(np.int32)
    # emitter hits, weighted by the balance heuristic against the light samples; those
    # reached off a mirror or through glass, which no light sample finds, whole (caustics)
    e_rows = e_tri = e_w = None
    c_rows = c_tri = c_w = None
    if len(emitters):
        ray = np.flatnonzero(emitting[tri])  # emitting[-1], a miss, is False
        if bent.any():
            lens = ray[bent[ray]]
            ray = ray[~bent[ray]]
            c_rows, c_tri, c_w = lens // k, tri[lens], np.full(len(lens), 1 / N)
            if len(ctx.lenses):
                c_w = balanced(local_d[lens, 2], ctx.lenses.density(start[lens], way[lens]), N, aimed_count(ctx, N))
        if len(ray):
            t2 = tri[ray]
            dd = dist[ray].astype(np.float64)
            cos_e = np.abs(row_dot(d[ray], normal32[t2])).astype(np.float64)
            pl = emitters.area_pdf[t2] * dd * dd / np.maximum(cos_e, 1e-12)
            pb = local_d[ray, 2].astype(np.float64) / np.pi
            w = power_heuristic(N * pb, M * pl) / N
            e_rows, e_tri, e_w = emit_records(sides[ray // k], t2, w, S)
        if len(ctx.lenses) and m0 == ctx.probe:
            a_rows, a_tri, a_w, a_rays = _aimed(ctx, sides, m0, m1, start, N)
            extra += a_rays
            if c_rows is None:
                c_rows, c_tri, c_w = a_rows, a_tri, a_w
            else:
                c_rows, c_tri, c_w = (np.concatenate(x) for x in ((c_rows, a_rows), (c_tri, a_tri), (c_w, a_w)))
        if c_rows is not None:
            c_rows, c_tri, c_w = emit_records(sides[c_rows], c_tri, c_w, S)
    turned = np.bincount(np.flatnonzero(bent) // k, minlength=ns) if bent.any() else None
    near = np.flatnonzero((tri >= 0) & (dist < np.take(patches.width, tri)) & ~bent)
    side_normal = ctx.side_n[sides[near // k]]
    near = near[np.abs(row_dot(np.take(normal32, tri[near], 0), side_normal)) < FACING]
    close = np.bincount(near // k, minlength=ns)
    return _GatherChunk(piece, sky, e_rows, e_tri, e_w, x_rows, x_src, x_w, extra, x_patch, c_rows, c_tri, c_w,
                        turned, close)
