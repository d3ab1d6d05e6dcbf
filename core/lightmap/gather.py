"""Lightmaps: the radiosity solution resampled per texel.

Each texel's direct light is sampled at the texel's own point with shadow rays, so shadows
are as sharp as the texel density allows; its indirect light is a final gather: cosine rays
from the texel that pick up the light the solved patches send back. Because every ray
starts at the texel's own point, light cannot leak through a wall thinner than a patch, and
texels on both sides of a UV seam sample the same surface the same way.
A lightmap belongs to one solution: each chunk of gather rays is evaluated against it as soon
as it is traced, so the records never pile up.
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ..common import specular
from ..common.emitters import Emitters, Sources, emit_records, near_points, power_heuristic
from ..common.errors import MemoryEstimateError
from ..common.memory import available_memory
from ..common.parallel import run_chunks
from ..common.progress import Tracker
from ..common.rays import RayCaster
from ..common.sequences import PaddedLattice, hashed_uniform
from ..common.topology import interior_backs
from ..common.warps import cosine_local, tangents
from ..radiosity import nearfield
from ..radiosity.direct import CHUNK_RAYS, DirectLight, chunks_of
from ..radiosity.reconstruct import side_albedo
from ..radiosity.solve import first_bounce, light_scales, record_light, spmv
from ..scene.textures import point_albedo
from .directional import add_weighted, direct_l1, slopes
from .texels import Texels, dilate, grow, neighbour_median, smooth, uv_area

if TYPE_CHECKING:
    from ..radiosity.bake import BakeResult, Cancel, Progress

STAGES = (("texels", 5), ("lightmap gather", 60), ("lightmap direct", 35))
# the indirect light is shared over this fraction of the harmonic mean distance to what a
# texel sees (the split-sphere bound of irradiance caching: it changes on that scale)
SHARE = 0.15
# ... but always with the next texel or two: beside a crease that distance is tiny, yet the
# light changes slowly along it (steps, as across a thin wall, are kept by smooth())
MIN_SHARE = 1.0
# share_indirect takes a texel's free share as at least this: a texel all but under a box, a
# ray or two outside, weighs that little in its neighbours' share
FREE_FLOOR = 0.05
# a texel's indirect light is capped at this multiple of its neighbours' median, or of
# FIREFLY_PATCH x its patch's indirect light if that is more: on a gap's rim the light falls
# 25-fold from one texel to the next (frame_gap's frame; its lightmap at medium 5.3 % RMS
# capped by the neighbours alone, 3.7 % so), while a texel that caught a ray into the bright
# gap above a lamp is far above both (panel_gap 4.6 % at 0.5, 5.4 % at 2)
FIREFLY = 2.0
FIREFLY_PATCH = 0.5
# texels beside an emitter take this many times the light samples
NEAR_FACTOR = 4
# width (texels) of the square each texel's rays start from. Cycles' bake spreads a texel's
# samples over such a square (there a texel 30 % in a sun's shadow is 17 % dark), and its
# Cornell lightmap agrees best with a width of 0.5 (RMS error 2.3 %, against 3.8 % at 0,
# 3.2 % at 0.6 and 7.3 % at 1, with 512 gather rays and 256 light samples a texel)
JITTER = 0.5
# penumbra texels take NEAR_FACTOR x the light samples (see direct_light)
REFINE_PENUMBRA = True
# texels shared over less than REFINE_SHARE texels take REFINE_RAYS x K more gather rays
REFINE_SHARE = 1.0
REFINE_RAYS = 3
# a texel lit by indirect light alone takes DIM_RAYS x K more, others their indirect share of
# that (refine_gather; measured with the share under the real lights and albedo, before
# neutral_share). At medium, 4: the Cornell box's lightmap 2.77 -> 2.26 % RMS, the
# window room's 1.98 -> 1.38 %, frame_gap's 7.0 -> 3.7 %, for 1.3 x the bake's time; 8 gives
# 2.16 %, 1.27 % and 3.2 % for 1.8 x; the same time spent on K for every texel (200 rays)
# 2.39 %, 1.51 % and 3.8 %
DIM_RAYS = 4
INSIDE_RAYS = 8  # rays from each texel's own point that tell whether it is inside a solid
# the gather lattice's blocks of dimensions: the ray's direction (0, 1); at a hit on an uneven
# patch side, the light sample's source (2) and point (3..5) and the continuation ray (6, 7);
# the ray's origin in the texel's footprint (8, 9)
GATHER_BLOCKS = (2, 1, 3, 2, 2)
# the direct light's: the point on a light or emitter (0, 1); three numbers DirectLight reads
# only without plane sampling (2..4, unread here); the point in the texel's footprint (5, 6)
DIRECT_BLOCKS = (2, 3, 2)


class Lightmap:
    """irradiance (H, W, 3) E/pi and radiance (H, W, 3) outgoing, float32, linear, row 0 at
    the bottom; valid (H, W) texels sampled on the surface (the rest are filled from their
    neighbours); direct, indirect (H, W, 3) the two parts of the irradiance (indirect_raw:
    after the firefly cap, before the sharing with neighbours); texels
    (core.lightmap.texels.Texels) with points, normals (n, 3) where each was sampled; stats;
    kept, what a relight needs (KeptLightmap), or None when the gather was not kept; l1 and
    l1_radiance (H, W, 3 channels, 3 axes) float32, a directional lightmap's L1 of the
    irradiance and of the radiance (directional.py), and l1_normal (H, W, 3) the normal n
    they are relative to, else None."""
    irradiance: np.ndarray
    radiance: np.ndarray
    valid: np.ndarray
    direct: np.ndarray
    indirect: np.ndarray
    indirect_raw: np.ndarray
    texels: Texels
    points: np.ndarray
    normals: np.ndarray
    stats: dict


def estimate_bytes(n_texels: int, width: int, height: int, gather_rays: int, keep: bool = False,
                   directional: bool = False) -> int:
    """Upper estimate of bake_lightmap's peak memory, from counts alone. The rays live one
    chunk at a time, so a texel costs about 0.9 KB whatever its ray count, plus the images and
    one chunk per thread; with keep, the records kept for a relight (kept_bytes). Measured
    (bench.lightmap_memory, medium): the Cornell box at 256, 512 and 1024 texels square peaks
    217, 714 and 690 MiB over the process's size at the start (the first two keeping their
    records), this estimate 1.24 to 1.31 times that."""
    kept = kept_bytes(n_texels, gather_rays, directional) if keep else 0
    return int(n_texels * (gather_rays * 2 + 800) + width * height * 100 + CHUNK_RAYS * 400 + kept)


def check_memory(n_texels: int, width: int, height: int, gather_rays: int, limit: int | None = None,
                 keep: bool = False, directional: bool = False) -> None:
    """Raise MemoryEstimateError when estimate_bytes is above limit (default: what is available)."""
    need = estimate_bytes(n_texels, width, height, gather_rays, keep, directional)
    limit = available_memory() if limit is None else limit
    if need > limit:
        raise MemoryEstimateError(
            f"this lightmap needs about {need / 2**30:.2f} GiB ({width} x {height} texels, {gather_rays} rays "
            f"each) but only {limit / 2**30:.2f} GiB is available: lower the resolution or texel density")


class _Footprint:
    """Points spread over the middle of each texel (JITTER wide), as Cycles bakes a texel:
    the light over a footprint, not at one point, so a texel half under a box is half lit. An
    offset that leaves the texel's triangle is mirrored back into it (_hard_block).

    What depends on the triangle alone (its edges, and the steps a texel's square makes in
    the world and in barycentrics) is kept once per triangle; per texel only the triangle,
    the two corners of its square and whether it lies whole in the triangle (about 30 bytes),
    so a large atlas costs little more than its texel count."""

    def __init__(self, p, uvp, k, u, v, x, eps):
        """p (K, 3, 3) world and uvp (K, 3, 2) texel-space corners of the lightmap's
        triangles; k (n,) each texel's triangle among them; u, v (n,) its barycentrics and x
        (n, 3) its point."""
        self.k, self.eps = k, eps
        e1, e2 = uvp[:, 1] - uvp[:, 0], uvp[:, 2] - uvp[:, 0]
        det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        det = np.where(np.abs(det) > 1e-12, det, 1e-12)
        # (da, db) per texel step in (x, y): the inverse of [e1 e2]
        inv = np.stack([np.stack([e2[:, 1], -e2[:, 0]], 1),
                        np.stack([-e1[:, 1], e1[:, 0]], 1)], 1) / det[:, None, None]
        # world step per texel step, and the texels whose whole square lies in their triangle
        # (most of them), which need no test
        edges = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]], 2)  # (K, 3, 2)
        jac = np.einsum("nij,njk->nik", edges, inv)
        h = 0.5 * JITTER
        safe = np.ones(len(u), bool)
        for sx in (-h, h):
            for sy in (-h, h):
                dab = (inv @ np.array([sx, sy]))[k]
                a, b = u + dab[:, 0], v + dab[:, 1]
                safe &= (a > 1e-4) & (b > 1e-4) & (a + b < 1 - 1e-4)
        self.safe = safe
        self.x32 = x.astype(np.float32)
        # block(): a point is base + r @ step for r uniform in [0, 1)^2, the jitter's
        # centring and width folded into constants (one small matmul per block)
        J = np.float32(JITTER)
        jac32, inv32 = jac.astype(np.float32), inv.astype(np.float32)
        self.base32 = self.x32 - (np.float32(0.5) * J * jac32.sum(2))[k]
        self.step32 = np.ascontiguousarray(J * jac32.transpose(0, 2, 1))  # (K, 2, 3)
        # and the same for the barycentrics (a, b) of a point, and the triangle's edges
        uv32 = np.stack([u, v], 1).astype(np.float32)
        self.ab_base32 = uv32 - (np.float32(0.5) * J * inv32.sum(2))[k]
        self.ab_step32 = np.ascontiguousarray(J * inv32.transpose(0, 2, 1))  # (K, 2, 2)
        p32 = p.astype(np.float32)
        self.p0_32, self.centre32 = p32[:, 0].copy(), p32.mean(1)
        self.edges32 = np.ascontiguousarray((p32[:, 1:] - p32[:, :1]))  # (K, 2, 3)

    def block(self, t, r, lift):
        """World points of texels t (G,) from uniform numbers r (G, per, 2) float32, plus
        lift (G, 3) each, shaped (G, per, 3), float32: the texel's data is broadcast over
        its rays, not gathered ray by ray (the costly part)."""
        if not JITTER:
            return np.repeat((self.x32[t] + lift)[:, None], r.shape[1], axis=1)
        out = np.matmul(r, np.take(self.step32, np.take(self.k, t), 0))
        out += (np.take(self.base32, t, 0) + lift)[:, None]
        hard = np.flatnonzero(~self.safe[t])
        if len(hard):
            out[hard] = self._hard_block(t[hard], r[hard]) + lift[hard][:, None]
        return out

    def _hard_block(self, t, r):
        """block() for texels t (G,) whose square crosses their triangle's edge, r (G, per, 2):
        an offset past the triangle's edge is mirrored back into it, first along a and then
        along b within 1 - a, as Cycles' bake folds its jittered barycentrics; so the part of
        the footprint beyond an edge weighs on the strip inside it (a texel just inside a
        gap's rim takes the rim's light twice, as in Cycles). Points then move a hair towards
        the triangle's middle, as the texel's own point does."""
        k = self.k[t]
        ab = np.matmul(r, self.ab_step32[k])
        ab += self.ab_base32[t][:, None]
        a = _mirror(ab[..., 0], np.float32(1))
        b = _mirror(ab[..., 1], np.float32(1) - a)
        ab = np.stack([a, b], -1)
        y = np.matmul(ab, self.edges32[k])
        y += self.p0_32[k][:, None]
        towards = self.centre32[k][:, None] - y
        length = np.sqrt(np.einsum("gpi,gpi->gp", towards, towards))
        y += towards * (np.minimum(np.float32(self.eps), np.float32(0.25) * length)
                        / np.maximum(length, np.float32(1e-30)))[..., None]
        return y


def _mirror(x, top):
    """x folded into [0, top] by mirror repeat (top > 0 elementwise, or 0: then 0)."""
    span = np.maximum(top, np.float32(1e-12))
    q = x / span
    k = np.floor(q)
    f = q - k
    return np.where(k.astype(np.int64) & 1, 1 - f, f).astype(np.float32) * top


class TexelPoints:
    """Where the n texels of a lightmap sample the surface: tri (n,) the scene triangle,
    x (n, 3) the point, n (n, 3) and n32 (float32) its face's normal, which the rays are
    lifted along, shade (n, 3) and shade32 the shading normal there, which weights the light
    received, size (n,) a texel's world size there, valid (n,) on a triangle the bake
    keeps, foot the _Footprint their rays start from."""

    def __init__(self, scene, triangles, tex, uv, width, height, eps):
        st = triangles[tex.tri]
        p_tri = scene.vertices[scene.triangles[triangles]]  # (K, 3, 3)
        p0 = p_tri[tex.tri, 0]
        x = p0 + tex.u[:, None] * (p_tri[tex.tri, 1] - p0) + tex.v[:, None] * (p_tri[tex.tri, 2] - p0)
        # a hair (one ray offset) towards the triangle's middle: a texel on an edge where two
        # walls meet would start its rays on the other wall's plane and see through the crease;
        # more than a hair moves a texel on a gap's rim into the gap
        towards = p_tri.mean(1)[tex.tri] - x
        length = np.linalg.norm(towards, axis=1, keepdims=True)
        x += towards / np.maximum(length, 1e-300) * np.minimum(eps, 0.25 * length)
        # a texel's world size: its triangle's area over its UV area in texels
        uvp = np.asarray(uv, np.float64) * [width, height]
        self.size = np.sqrt(scene.area[triangles] / np.maximum(uv_area(uvp), 1e-12))[tex.tri]
        self.tri, self.x, self.n = st, x, scene.normal[st]
        # rays are float32 in embree anyway: they are built so, per texel and broadcast
        self.n32 = self.n.astype(np.float32)
        self.shade = scene.shading_at(st, tex.u, tex.v)
        self.shade32 = self.shade.astype(np.float32)
        self.valid = scene.valid[st]
        self.foot = _Footprint(p_tri, uvp, tex.tri, tex.u, tex.v, x, eps)


def side_light(result, solution):
    """(S, 3) each solved patch side's reflected light and (S, 3) its albedo as the solve
    applied it (0 on a side that takes no light). A hit lands on a side's free part, so the
    side's mean over that part (the reported area mean times Transport.scale)."""
    emission = result.emission
    R_side = result.patch_radiance.reshape(-1, 3) - emission[np.repeat(solution.patches.tri, 2)]
    R_side *= solution.transport.scale[:, None]
    H_side = result.patch_irradiance.reshape(-1, 3) * solution.transport.scale[:, None]
    return R_side, side_albedo(R_side, H_side)


def patch_sends(result, solution):
    """(S, 3) float32: what each solved patch side sends back into a gather ray that hits it.
    That is its reflected light, less its mean direct light where the hit takes its own
    point's instead (Transport.uneven), plus the emission no light sample finds."""
    R_side, rho_side = side_light(result, solution)
    return (R_side - rho_side * solution.side_direct * solution.transport.uneven[:, None]
            + solution.side_unsampled_emission).astype(np.float32)


def near_light(near, n, result, solution):
    """What the near-field records near (nearfield.NearRecords, weights over one ray) bring
    each of n texels, against result's solution: (n, 3) and the L1 (n, 3, 3) or None."""
    R_side, rho_side = side_light(result, solution)
    return nearfield.light(near, n, R_side + solution.side_unsampled_emission, rho_side, solution.scene,
                           result.emission, light_scales(solution.scene, result.light_scale))


class GatherRays(NamedTuple):
    """A chunk's gather rays, laid out (texel, ray) so that per-texel data is broadcast, not
    gathered ray by ray: texel k of the chunk owns rays k K .. k K + K - 1.

    texel               (n,) the texel of each of the n = G K rays
    origin, direction   (n, 3) float32
    cos                 (n,) float32 cosine to the texel's normal
    hit                 (h,) the rays that hit a triangle; of those:
    local               (h,) the texel's row in the chunk (k)
    tri, dist           (h,) triangle hit, distance (float32)
    facing              (h,) direction . the triangle's front normal (> 0: the back is hit)
    side                (h,) the patch side hit, 2 p + b
    lost                (G,) per texel, the rays below its face's plane (with shading normals)
                        or taken by a mirror, which neither hit nor reach the sky, or None
    missed              the rays that reach the sky
    bent                (h,) the hits reached off a mirror or through glass
    at, way             (h, 3) each hit's point and the direction its ray met it from
    """
    texel: np.ndarray
    origin: np.ndarray
    direction: np.ndarray
    cos: np.ndarray
    hit: np.ndarray
    local: np.ndarray
    tri: np.ndarray
    dist: np.ndarray
    facing: np.ndarray
    side: np.ndarray
    lost: np.ndarray | None = None
    missed: np.ndarray | None = None
    bent: np.ndarray | None = None
    at: np.ndarray | None = None
    way: np.ndarray | None = None


class FirstBounce(NamedTuple):
    """First-bounce records of a chunk: the light of source `source` (a light, or L + an
    emitter triangle) reflected off patch `patch` into the chunk's row `row`, per unit of the
    source's power or emission, times weight; for a directional lightmap, slope (n, 3) the
    record's ray's (directional.slopes)."""
    row: np.ndarray
    source: np.ndarray
    weight: np.ndarray
    patch: np.ndarray
    slope: np.ndarray | None = None


class EmitterHits(NamedTuple):
    """Gather rays that hit a sampled emitter, for the direct light's multiple importance
    sampling: the texel, the emitter triangle, and the two pdfs (solid angle) of the
    direction, the gather's (cos / pi) and the emitter's area sample (per sample)."""
    texel: np.ndarray
    tri: np.ndarray
    gather_pdf: np.ndarray
    light_pdf: np.ndarray


class GatherChunk(NamedTuple):
    """What TexelGather.chunk returns for its G texels.

    indirect      (G, 3) E/pi gathered from the patches (the sky left out), averaged over the rays
    sky           (G,) fraction of the rays that reach the sky
    rays          the rays cast
    inside        (G,) bool: inside or under a closed solid
    inv_dist      (G,) sum over the hits of 1 / distance
    emitter_hits  EmitterHits, or None when no ray hit an emitter
    kept          KeptGather of the chunk, when the gather keeps its records for a relight
    l1, sky_l1    (G, 3, 3) and (G, 3): for a directional lightmap, the L1 gathered from the
                  patches and, per unit of sky radiance, from the sky (directional.py)
    free          (G,) fraction of the rays that first meet a face's front or the sky (TexelGather.free)
    """
    indirect: np.ndarray
    sky: np.ndarray
    rays: int
    inside: np.ndarray
    inv_dist: np.ndarray
    emitter_hits: EmitterHits | None
    kept: KeptGather | None = None
    l1: np.ndarray | None = None
    sky_l1: np.ndarray | None = None
    free: np.ndarray | None = None


class KeptGather(NamedTuple):
    """A chunk's gather as records that a relight evaluates against a new solution (all
    texel indices the lightmap's own): hits (texel, side, count), the number of the texel's
    rays that landed on patch side `side` (and for a directional lightmap slope, their
    slopes summed); bounce, the FirstBounce records of the hits that take their own point's
    direct light, with the texel as row and their weight over one ray; near, the close hits'
    paths (nearfield.NearRecords, the texel as row, weights over one ray)."""
    texel: np.ndarray
    side: np.ndarray
    count: np.ndarray
    bounce: FirstBounce
    slope: np.ndarray | None = None
    near: nearfield.NearRecords | None = None


class TexelGather:
    """The final gather of a lightmap's texels from one solution: cosine rays from each
    texel's footprint pick up what the solved patch sides send back (patch_sends); hits on
    unevenly lit patch sides take the direct light of their own point; hits by a crease
    (closer than a patch, across from the texel) take it too and follow their own paths
    (radiosity/nearfield.py) instead of their side's mean; hits on emitters are kept for the
    direct light's multiple importance sampling. Each chunk is evaluated as soon as it is
    traced, so no record outlives its chunk."""

    def __init__(self, result, solution, points, caster, emitters, threads, tracker, keep=False,
                 directional=False):
        scene = solution.scene
        self.keep, self.directional = keep, directional
        self.scene, self.patches, self.uneven = scene, solution.patches, solution.transport.uneven
        self.points, self.foot, self.caster, self.emitters = points, points.foot, caster, emitters
        self.sources = Sources(scene, emitters)
        self.patch_albedo, self.emission, self.light_scale = solution.patch_albedo, result.emission, result.light_scale
        self.threads, self.tracker = threads, tracker
        self.interior = interior_backs(scene)
        # without a closed solid no texel can be inside one: no probe rays (the Cornell .blend's
        # blocks are open underneath)
        self.has_solids = bool(self.interior.any())
        tan_t, tan_b = tangents(points.shade)
        self.frame = np.stack([tan_t, tan_b, points.shade], 1).astype(np.float32)  # (n, 3, 3): rows t, b, n
        self.eps32 = np.float32(caster.eps)
        # a row per channel: 1-d look-ups are fast
        self.sentT = np.ascontiguousarray(patch_sends(result, solution).T, np.float64)
        self.near = nearfield.NearField(scene, self.patches, caster, self.sources, self.uneven,
                                        solution.settings.near_hits)
        self.normal32 = scene.normal.astype(np.float32)
        R_side, self.rho_side = side_light(result, solution)
        self.ends = R_side + solution.side_unsampled_emission
        self.scales = light_scales(scene, result.light_scale)

    def run(self, groups, K, seq, probe):
        """Texels groups gathered in chunks (chunks_of) on the worker threads, K rays each with
        numbers from seq (a PaddedLattice of GATHER_BLOCKS); with probe, each also tells whether
        it is inside a solid. Returns the chunks and their GatherChunks."""
        chunks = chunks_of(groups, K)
        return chunks, run_chunks(chunks, lambda grp: self.chunk(grp, K, seq, probe), self.threads, self.tracker,
                                  "lightmap gather")

    def chunk(self, groups, K, seq, probe):
        """GatherChunk of the texels groups (G,), K rays each."""
        G = len(groups)
        rays = self.trace(groups, K, seq)
        ni = min(K, INSIDE_RAYS) if probe else 0
        inside = self.probe_inside(groups, rays.direction, K, ni) if ni else np.zeros(G, bool)
        # harmonic mean distance to what the texel sees: how far its light can be shared
        inv_d = np.bincount(rays.local, weights=1 / np.maximum(rays.dist, np.float32(1e-9)), minlength=G)
        sky = K - np.bincount(rays.local, minlength=G)
        if rays.lost is not None:
            sky -= rays.lost
        slope = None
        if self.directional:
            shade = np.repeat(np.take(self.points.shade32, groups, 0), K, axis=0)
            slope = slopes(rays.direction, shade)
        if self.near.width > 1:
            close = nearfield.close_hits(self.patches, self.uneven, rays.dist, rays.side,
                                         np.take(self.points.n32, rays.texel[rays.hit], 0),
                                         np.take(self.normal32, rays.tri, 0), rays.bent)
        else:
            # one close hit deep the near field ends on a patch mean right by the crease as
            # well, and its extra ray is only noise: the Cornell lightmap at draft 4.17 % RMS
            # with the hits' own means, 4.60 % with one close hit followed, 3.80 % with six
            close = np.zeros(len(rays.hit), bool)
        bounce, extra = self.uneven_hits(rays, K, seq, slope, close)
        near = self.near_paths(groups, rays, close, K, slope)
        hits = self.emitter_hits(rays)
        kept = self.kept(groups, rays, bounce, slope, close, near, K) if self.keep else None
        near_I, near_l1 = nearfield.light(near, G, self.ends, self.rho_side, self.scene, self.emission, self.scales)
        l1 = sky_l1 = None
        if self.directional:
            l1, sky_l1 = self.gathered_l1(rays, bounce, slope, G, K, close)
            l1 += near_l1
        return GatherChunk(self.indirect(rays, bounce, G, K, close) + near_I, sky / K,
                           len(rays.texel) + extra + near.rays + G * ni, inside, inv_d, hits, kept, l1, sky_l1,
                           self.free(rays, G, K))

    def free(self, rays, G, K):
        """(G,) the share of each texel's rays that first meet a face's front (or the sky, or
        a face past a mirror or through glass): a ray from a footprint point under a box on
        the floor meets the box's inner side, its back, which no ray from outside reaches."""
        inner = (rays.facing > 0) & ~rays.bent
        return 1.0 - np.bincount(rays.local[inner], minlength=G) / K

    def near_paths(self, groups, rays, close, K, slope=None):
        """nearfield.NearRecords of the chunk's close hits (rows the chunk's, weights over K)."""
        c = np.flatnonzero(close)
        r = rays.hit[c]
        # the gather ray's own key (as in trace), so that every path's choices are its own
        key = (rays.texel[r].astype(np.int64) * 65537 + K) * K + r % K
        y = rays.at[c]
        ny = np.take(self.normal32, rays.tri[c], 0)
        ny *= -np.sign(rays.facing[c])[:, None]
        u = np.stack([hashed_uniform(key, 6), hashed_uniform(key, 7)], 1)
        rec = self.near.follow(rays.local[c], y, ny, rays.side[c], None, key, u,
                               None if slope is None else slope[r])
        n_src = len(self.scene.lights) + len(self.scene.triangles)
        return nearfield.merged(np.arange(len(groups)), rec, n_src, K)

    def kept(self, groups, rays, bounce, slope, close, near, K):
        """KeptGather of a chunk: its hits counted per (texel, side), the close ones apart as
        their paths (near, weights over K: kept over one ray)."""
        S = np.int64(2 * self.patches.count)
        far = np.flatnonzero(~close)
        key, inverse, count = np.unique(rays.local[far].astype(np.int64) * S + rays.side[far], return_inverse=True,
                                        return_counts=True)
        kept_near = near._replace(end_rows=groups[near.end_rows].astype(np.int32),
                                  x_rows=groups[near.x_rows].astype(np.int32),
                                  end_w=near.end_w * np.float32(K), x_w=near.x_w * np.float32(K),
                                  end_slope=None if near.end_slope is None else near.end_slope * np.float32(K),
                                  x_slope=None if near.x_slope is None else near.x_slope * np.float32(K))
        pair_slope = None
        if slope is not None:
            s = slope[rays.hit[far]]
            pair_slope = np.stack([np.bincount(inverse, weights=s[:, a], minlength=len(key)) for a in range(3)],
                                  1).astype(np.float32)
        # 4-byte numbers: the records are as many as a lightmap's gather rays, near enough
        return KeptGather(groups[key // S].astype(np.int32), (key % S).astype(np.int32), count.astype(np.float32),
                          FirstBounce(groups[bounce.row].astype(np.int32), bounce.source.astype(np.int32),
                                      bounce.weight.astype(np.float32), bounce.patch.astype(np.int32),
                                      bounce.slope), pair_slope, kept_near)

    def gathered_l1(self, rays, bounce, slope, G, K, close):
        """(G, 3, 3) the L1 the chunk's rays gathered from the patches (what each hit side
        sends but the close ones, and the uneven hits' first bounce), and (G, 3) per unit of
        sky radiance."""
        l1 = np.zeros((G, 3, 3))
        far = np.flatnonzero(~close)
        add_weighted(l1, rays.local[far], self.sentT.T[rays.side[far]], slope[rays.hit[far]])
        if len(bounce.weight):
            amounts = record_light(bounce.source, bounce.weight, bounce.patch, self.patch_albedo, self.scene,
                                   self.emission, self.light_scale)
            add_weighted(l1, bounce.row, amounts, bounce.slope)
        sky = np.zeros((G, 3))
        if rays.missed is not None and len(rays.missed):
            rows = rays.missed // K
            for a in range(3):
                sky[:, a] = np.bincount(rows, weights=slope[rays.missed, a], minlength=G)
        return l1 / K, sky / K

    def trace(self, groups, K, seq):
        """GatherRays of texels groups, K each: cosine-sampled directions from points spread
        over each texel's footprint, traced."""
        G = len(groups)
        g = np.repeat(groups, K)
        local = np.repeat(np.arange(G), K)
        # the direction's and the footprint's numbers for every ray; the hit point's light
        # sample's (dimensions 2..7) only for the few rays that need them (uneven_hits)
        u = seq.columns(groups, K, [0, 1, 8, 9]).reshape(len(g), 4)
        cx, cy, cz = cosine_local(u[:, 0], u[:, 1])
        # the cosine-sampled direction in the texel's frame, turned into the world's
        d = np.matmul(np.stack([cx, cy, cz], 1).reshape(G, K, 3),
                      np.take(self.frame, groups, 0)).reshape(-1, 3)
        o = self.foot.block(groups, u[:, 2:4].reshape(G, K, 2),
                            self.eps32 * np.take(self.points.n32, groups, 0)).reshape(-1, 3)
        below = None
        if self.scene.shading_normal is not None:
            # rays about a shading normal that leave below the face's plane count for nothing
            below = np.matmul(d.reshape(G, K, 3), np.take(self.points.n32, groups, 0)[:, :, None]).reshape(-1) <= 0
        # off mirrors and through glass to where each ray ends (common/specular.py); a
        # refinement pass's rays get keys of their own (K differs)
        key = ((g.astype(np.int64) * 65537 + K) * K + np.tile(np.arange(K), G)) if self.scene.specular_count else None
        tri, hu, hv, dist, facing, o_end, d_end, bent, gone = specular.trace(self.caster, self.scene, o, d, key)
        lost = None
        if below is not None or gone.any():
            # neither a hit nor the sky: below the face, or taken by a mirror
            none = gone if below is None else (gone | below)
            tri[none] = -1
            lost = np.bincount(local[none], minlength=G)
        hit = np.flatnonzero(tri >= 0)
        th = tri[hit]
        side = 2 * self.patches.locate(th, hu[hit], hv[hit]) + (facing[hit] > 0)
        missed = np.flatnonzero(tri < 0)
        if lost is not None:
            missed = missed[~none[missed]]
        way = np.take(d_end, hit, 0)
        at = np.take(o_end, hit, 0)
        at += way * dist[hit][:, None]
        return GatherRays(g, o, d, cz, hit, local[hit], th, dist[hit], facing[hit], side, lost, missed, bent[hit], at,
                          way)

    def probe_inside(self, groups, d, K, ni):
        """(G,) bool: whether texels groups are inside or under a closed solid (a floor under
        a wall or a box). Most of ni rays from the texel's own point, along its first ni gather
        directions d, then hit the inner side of a closed mesh, which no ray from outside can
        reach."""
        G = len(groups)
        x, n, eps = self.points.x, self.points.n, self.caster.eps
        t_in, _, _, _, f_in = self.caster.intersect(np.repeat(x[groups] + eps * n[groups], ni, axis=0),
                                                    d.reshape(G, K, 3)[:, :ni].reshape(-1, 3), facing=True)
        back = (t_in >= 0) & (f_in > 0) & self.interior[np.maximum(t_in, 0)]
        return back.reshape(G, ni).sum(1) >= ni / 2

    def uneven_hits(self, rays, K, seq, slope, close):
        """FirstBounce records of the hits on unevenly lit patch sides and the close ones,
        and the rays cast for them. Such a hit takes the direct light of the hit point itself:
        a patch reaching under a wall must not carry the lit side's light to the other, one
        beside a lamp keeps its bright rim where it is, and by a crease the light falls off
        across the patch. Each takes one light sample and, with emitters in the scene, one
        cosine ray that may find an emitter (balanced against that sample)."""
        sel = np.flatnonzero(self.uneven[rays.side] | close)
        hs = rays.hit[sel]
        us = seq(rays.texel[hs], hs % K, slice(2, 8))
        y = rays.at[sel]
        ny = -np.sign(rays.facing[sel])[:, None] * self.scene.normal[rays.tri[sel]]
        idx, src_x, w_x, extra = self.sources.next_event(self.caster, y, ny, us)
        rows_x, pat_x, ray_x = rays.local[sel][idx], (rays.side[sel] >> 1)[idx], hs[idx]
        return FirstBounce(rows_x, src_x, w_x, pat_x, None if slope is None else slope[ray_x]), extra

    def emitter_hits(self, rays):
        """EmitterHits of the gather rays that hit a sampled emitter (None if none did):
        weighted once the direct light has said how many light samples each texel took."""
        if not len(self.emitters):
            return None
        on = np.flatnonzero(self.emitters.prob[rays.tri] > 0)
        if not len(on):
            return None
        t2 = rays.tri[on]
        ray = rays.hit[on]
        dn = rays.dist[on].astype(np.float64)
        cos_e = np.abs(np.einsum("ij,ij->i", rays.way[on], self.scene.normal[t2]))
        pl = self.emitters.area_pdf[t2] * dn ** 2 / np.maximum(cos_e, 1e-12)
        # reached off a mirror or through glass, no light sample finds the emitter: the ray
        # takes its light whole (light pdf 0)
        pl[rays.bent[on]] = 0.0
        pb = rays.cos[ray] / np.pi
        return EmitterHits(rays.texel[ray], t2, pb, pl)

    def indirect(self, rays, bounce, G, K, close):
        """(G, 3) E/pi of the chunk's texels over K rays: what the hit patch sides send but
        the close ones (one count over (texel, channel) for all three) and the uneven and
        close hits' first bounce."""
        far = np.flatnonzero(~close)
        local, side = rays.local[far], rays.side[far]
        I_chunk = np.stack([np.bincount(local, weights=np.take(sent_c, side), minlength=G)
                            for sent_c in self.sentT], 1) / K
        if len(bounce.weight):
            I_chunk += first_bounce(bounce.row, bounce.source, bounce.weight / K, bounce.patch, self.patch_albedo,
                                    self.scene, self.emission, self.light_scale, G)
        return I_chunk


class Gathered:
    """The final gather's results over all m texels: indirect (m, 3) E/pi from the patches
    (the sky left out), sky (m,) fraction of rays to the sky, free (m,) fraction that first
    meet a face's front or the sky, inside (m,) bool, inv_dist (m,)
    sum of 1 / hit distance, rays_of (m,) gather rays each texel took, rays (all rays cast),
    emitter_hits (list of EmitterHits)."""

    def __init__(self, m, K, chunks, results):
        self.indirect, self.sky, self.free = np.zeros((m, 3)), np.zeros(m), np.ones(m)
        self.inside, self.inv_dist = np.zeros(m, bool), np.zeros(m)
        for groups, r in zip(chunks, results):
            self.indirect[groups], self.sky[groups], self.free[groups] = r.indirect, r.sky, r.free
            self.inside[groups], self.inv_dist[groups] = r.inside, r.inv_dist
        self.rays = sum(r.rays for r in results)
        self.rays_of = np.full(m, float(K))
        self.emitter_hits = [r.emitter_hits for r in results if r.emitter_hits is not None]
        self.kept = [r.kept for r in results if r.kept is not None]
        self.l1 = self.sky_l1 = None
        if results and results[0].l1 is not None:
            self.l1, self.sky_l1 = np.zeros((m, 3, 3)), np.zeros((m, 3))
            for groups, r in zip(chunks, results):
                self.l1[groups], self.sky_l1[groups] = r.l1, r.sky_l1

    def reach(self, size):
        """(m,) harmonic mean distance to what each texel sees, in texels of world size `size`."""
        return self.rays_of / np.maximum(self.inv_dist, 1e-300) / size


def patch_light(result, solution, points, tex):
    """(m,) each texel's patch side's mean direct and indirect light as the solve found them
    (luminance, E/pi): a prediction of the texel's light from other rays than its own."""
    tr = solution.transport
    side = 2 * solution.patches.locate(points.tri, tex.u, tex.v).astype(np.int64)
    H = result.patch_irradiance.reshape(-1, 3)[side] * tr.scale[side, None]
    D = solution.side_direct[side]
    return D.mean(1), (H - D).mean(1)


NEUTRAL_ALBEDO = 0.75  # the albedo of every surface in neutral_share's lighting (the Cornell lightmap at
#                       medium: 2.29 % RMS with 0.5 or 0.75, 2.26 % when the share followed the real lights and albedo)
NEUTRAL_BOUNCES = 16  # its Jacobi steps: 0.75^16, a share to 1 %


def neutral_share(solution, points, tex):
    """(m,) the share of indirect light in each texel's patch side under a neutral lighting
    of the same geometry: every light object, and the emitters together, delivering the same
    power onto the surfaces, and every surface of albedo NEUTRAL_ALBEDO. It follows from the
    transport alone, not from the light values: the gather then spends its rays the same way
    whatever the lights' power and colour or the albedo, so a relight of the lightmap
    equals a new bake of it."""
    tr, patches = solution.transport, solution.patches
    S = 2 * patches.count
    area = np.repeat(patches.area, 2) * tr.active
    D = np.zeros(S)
    if tr.light_side.size:
        total = tr.light_side @ area
        D += (tr.light_side / np.where(total > 0, total, np.inf)[:, None]).sum(0)
    if len(tr.emit_w):
        e = np.bincount(tr.emit_rows, weights=tr.emit_w, minlength=S)
        total = float(e @ area)
        if total > 0:
            D += e / total
    D *= tr.scale
    rho = NEUTRAL_ALBEDO * tr.active
    step = tr.active * tr.scale
    c = (tr.F_csr @ (rho * D)[:, None])[:, 0] * step
    indirect = c.copy()
    for _ in range(NEUTRAL_BOUNCES):
        indirect = c + (tr.F_csr @ (rho * indirect)[:, None])[:, 0] * step
    side = 2 * patches.locate(points.tri, tex.u, tex.v).astype(np.int64)
    return indirect[side] / np.maximum(indirect[side] + D[side], 1e-300)


def refine_gather(gathered, gather, ok, size, K, rng, indirect_share):
    """More gather rays where the gather's noise is the error, merged into gathered: texels
    whose light is shared over about one texel only (beside a crease, where the harmonic
    distance is tiny) get no noise out of smooth() and take REFINE_RAYS x K more; the others
    take about DIM_RAYS x indirect_share (m,) x K more, indirect_share being the part of
    their light that is indirect (the noisy part; neutral_share's, which the light values
    do not change): that share of rays minimises the summed squared relative error for the
    rays spent. Texels are chosen by distances and by the transport, not by the light their
    own rays found, so the choice adds no bias. Without more
    rays the texels by creases hold most of the indirect noise (in the Cornell box 0.1 % of
    the texels hold 38 % of it)."""
    factor = np.where(SHARE * gathered.reach(size) < REFINE_SHARE, REFINE_RAYS, 0)
    share = np.floor(DIM_RAYS * np.clip(indirect_share, 0, 1) + 0.5).astype(np.int64)
    factor = np.maximum(factor, share) * ok
    for f in np.unique(factor[factor > 0]):
        fine = np.flatnonzero(factor == f)
        K2 = int(f * K)
        chunks, res = gather.run(fine, K2, PaddedLattice(len(ok), GATHER_BLOCKS, K2, rng), False)
        gathered.rays += sum(r.rays for r in res)
        I, sky, free, inv_d = gathered.indirect, gathered.sky, gathered.free, gathered.inv_dist
        for groups, r in zip(chunks, res):
            I[groups] = (K * I[groups] + K2 * r.indirect) / (K + K2)
            sky[groups] = (K * sky[groups] + K2 * r.sky) / (K + K2)
            free[groups] = (K * free[groups] + K2 * r.free) / (K + K2)
            inv_d[groups] += r.inv_dist
            if gathered.l1 is not None:
                gathered.l1[groups] = (K * gathered.l1[groups] + K2 * r.l1) / (K + K2)
                gathered.sky_l1[groups] = (K * gathered.sky_l1[groups] + K2 * r.sky_l1) / (K + K2)
        gathered.rays_of[fine] += K2
        gathered.emitter_hits += [r.emitter_hits for r in res if r.emitter_hits is not None]
        gathered.kept += [r.kept for r in res if r.kept is not None]


class _DirectPoints:
    """DirectLight's points(groups, m) for texels idx[t] (t < len(idx)), `per` samples each,
    spread over their footprints. DirectLight lays its samples out (point, sample
    0..per-1): the lattice seq is read by blocks, only the dimensions used (the emitter's 2
    and the footprint's 2), float32."""

    def __init__(self, points, idx, seq, per):
        self.foot, self.idx, self.seq, self.per = points.foot, idx, seq, per
        self.normals32, self.shade32 = points.n32[idx], points.shade32[idx]
        self.eps32 = np.float32(points.foot.eps)
        # with shading normals, the faces' own normals too (DirectLight drops emitters below them)
        self.shaded = not np.array_equal(self.normals32, self.shade32)

    def __call__(self, groups, m):
        t = groups[::self.per]
        u = self.seq.columns(t, self.per, [0, 1, 5, 6])
        face = np.take(self.normals32, t, 0)
        x = self.foot.block(self.idx[t], u[..., 2:], self.eps32 * face)
        out = x.reshape(-1, 3), np.repeat(np.take(self.shade32, t, 0), self.per, axis=0), u[..., :2].reshape(-1, 2)
        return out + (np.repeat(face, self.per, axis=0),) if self.shaded else out


def direct_light(lighting, points, tex, ok, near, M, rays_of, rng):
    """DirectSamples of the valid texels idx = flatnonzero(ok) (their rows 0..len(idx)-1),
    and (m,) the light samples each texel took. Texels near an emitter or light (near, (m,)
    bool), whose light arrives at steep, grazing angles, take NEAR_FACTOR x M samples instead
    of M. So do texels whose samples were partly blocked (penumbrae) and their neighbours in
    the chart (a penumbra texel whose first samples all got through), from fresh samples:
    shadow edges are where the direct light's noise is (in the Cornell box 11 % of the texels
    hold 60 % of its variance)."""
    idx = np.flatnonzero(ok)
    seq = PaddedLattice(len(idx), DIRECT_BLOCKS, M, rng)
    found = lighting.sample(np.arange(len(idx)), len(idx), M, _DirectPoints(points, idx, seq, M), "lightmap direct",
                            gather_rays=rays_of[idx], plane=True)
    if REFINE_PENUMBRA:
        part = np.zeros(len(ok), bool)
        part[idx] = found.partial
        near = near | grow(tex.image(part), tex.image(ok), tex.touched_chart).reshape(-1)[tex.pixel]
    m_of = np.where(near, NEAR_FACTOR * M, M).astype(np.float64)
    close = np.flatnonzero(near[idx])
    if len(close):
        Mn = NEAR_FACTOR * M
        seq = PaddedLattice(len(idx), DIRECT_BLOCKS, Mn, rng)
        found = found.replaced(lighting.sample(close, len(idx), Mn, _DirectPoints(points, idx, seq, Mn),
                                               "lightmap direct", gather_rays=rays_of[idx], plane=True), close)
    return found, m_of


def direct_irradiance(found, idx, m, scene, light_scale, emission):
    """(m, 3) direct E/pi of the texels from DirectSamples found of texels idx: the light
    objects and the emitters' area samples."""
    light, (er, et, ew) = found.light, found.records
    D = np.zeros((m, 3))
    D[idx] = light.T @ light_scales(scene, light_scale)
    D[idx] += spmv(er, et, ew, emission, len(idx))
    return D


def emitter_hit_records(hits, rays_of, m_of, m):
    """(rows, triangles, weights): E/pi per unit emission at the m texels from the emitters
    the gather's rays hit (a list of EmitterHits), each weighted by the power heuristic
    against the texel's m_of light samples, over its rays_of rays."""
    if not hits:
        return np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0, np.float32)
    gh, th, pb, pl = (np.concatenate([e[j] for e in hits]) for j in range(4))
    return emit_records(gh, th, power_heuristic(rays_of[gh] * pb, m_of[gh] * pl) / rays_of[gh], m)


def cap_fireflies(I, tex, ok, floor):
    """Cap I (m, 3) in place; returns (m,) the texels capped. Indirect light is smooth at the
    scale of a texel (it integrates a whole hemisphere): a texel far brighter than all its
    neighbours caught a rare ray into a tiny, very bright spot (the ceiling in the hair's gap
    above the Cornell lamp), which a few rays cannot estimate; it takes FIREFLY x its
    neighbours' median (or FIREFLY x floor (m,), where that is more) instead."""
    lum = I.mean(1)
    med = neighbour_median(tex.image(lum), tex.image(ok), tex.touched_chart).reshape(-1)[tex.pixel]
    med = np.maximum(med, floor)  # NaN (no neighbours) stays NaN: no cap
    hot = ok & np.isfinite(med) & (lum > FIREFLY * med)
    I[hot] *= (FIREFLY * med[hot] / lum[hot])[:, None]
    return hot


def share_indirect(I, reach, tex, ok, extra=None, free=None):
    """(H, W, 3) image of I (m, 3) shared with the neighbours: the gathered indirect light is
    noisy texel to texel but smooth over the distance to what the texel sees (reach (m,), in
    texels), so it is shared over SHARE x that distance (at least MIN_SHARE), within the chart.
    With extra (m, c), its (H, W, c) image shared with the same weights too.
    free (m,): the share of each texel's rays that first meet a face's front or the sky
    (Gathered.free), the free part of its footprint. What is shared is the light per free
    part, each texel weighing by its own, and each texel takes its own share of it back: a
    texel half under a box on the floor is half dark, as Cycles bakes it, not lit by its
    neighbours' whole light. The Cornell lightmap at medium: 2.15 %
    RMS sharing the whole light, 2.07 % so; the 244 texels beside the open blocks' footprints
    12.4 % and 10.1 %; with 8 x the texels' rays 1.58 % and 1.47 % in all."""
    sigma = tex.image(np.maximum(SHARE * reach, MIN_SHARE))
    values = I if extra is None else np.concatenate([I, extra], 1)
    confidence = None
    if free is not None and np.any(free < 1):
        # at least FREE_FLOOR, so that where every ray meets a back (a room whose normals
        # face out) the shared light is the plain one
        f = np.maximum(free, FREE_FLOOR)
        values = values / f[:, None]
        confidence = tex.image(f)
    shared = smooth(tex.image(values), tex.image(ok), tex.touched_chart, sigma,
                    guide=None if extra is None else tex.image(values[:, :3].mean(1)), confidence=confidence)
    if confidence is not None:
        shared *= confidence[..., None]
    return shared if extra is None else (shared[..., :3], shared[..., 3:])


def assemble(tex, points, idx, D, I, I_img, scene, emission, padding, dark=(), l1=None):
    """The Lightmap of texels idx (the valid ones) from their direct light D (m, 3), their
    indirect light I (m, 3) and its shared image I_img (H, W, 3), and the texels dark, which
    receive no light; with l1 (m, 3, 3), a directional lightmap's L1 at every texel; stats
    left to the caller."""
    height, width = tex.H, tex.W
    st = points.tri
    H = D + I_img.reshape(-1, 3)[tex.pixel]
    H = H[idx]
    albedo = point_albedo(scene, st[idx], np.stack([tex.u[idx], tex.v[idx]], 1))
    if albedo is None:
        albedo = scene.albedo[st[idx]]
    outgoing = emission[st[idx]] + albedo * H
    out = Lightmap()
    dark = np.asarray(dark, np.int64)
    valid = np.zeros((height, width), bool)
    valid.reshape(-1)[tex.pixel[idx]] = True
    valid.reshape(-1)[tex.pixel[dark]] = True
    in_chart = tex.touched_chart >= 0

    def filled(values, dark_values=0.0):
        img = np.zeros((height * width, values.shape[1]))
        img[tex.pixel[idx]] = values
        img[tex.pixel[dark]] = dark_values
        # texels inside or under solids first, from their own chart, however deep; then
        # the padding around the charts, a few rings out
        img, ok_ = dilate(img.reshape(height, width, -1), valid, max(width, height), region=in_chart)
        return dilate(img, ok_, int(padding) + 2)[0].astype(np.float32)

    out.irradiance = filled(H)
    out.radiance = filled(outgoing, emission[st[dark]])
    # L1 (H, W, 3 channels, 3 axes), world space: E/pi(n') = L0 (n . n') + L1 . n'; the
    # outgoing light's is the albedo times it (the emission does not turn with the normal)
    out.l1 = out.l1_radiance = out.l1_normal = None
    if l1 is not None:
        out.l1 = filled(l1[idx].reshape(-1, 9)).reshape(height, width, 3, 3)
        n = filled(points.shade[idx])
        out.l1_normal = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
        out.l1_radiance = filled((albedo[:, :, None] * l1[idx]).reshape(-1, 9)).reshape(height, width, 3, 3)
    out.valid = valid
    out.direct = tex.image(D.astype(np.float32))  # parts of irradiance, before any filling
    out.indirect = I_img.astype(np.float32)
    out.indirect_raw = tex.image(I.astype(np.float32))
    out.texels = tex
    out.points, out.normals = points.x, points.n  # each sampled texel's point on the surface
    return out


def _black_lightmap(tex, width, height, M, K, t0):
    """The lightmap when no texel is covered (degenerate UVs): black, said in stats."""
    out = Lightmap()
    out.irradiance = np.zeros((height, width, 3), np.float32)
    out.radiance, out.direct, out.indirect = (out.irradiance.copy() for _ in range(3))
    out.valid, out.texels = np.zeros((height, width), bool), tex
    out.points = out.normals = np.zeros((0, 3))
    out.kept = out.l1 = out.l1_radiance = out.l1_normal = None
    out.stats = dict(texels=0, valid_texels=0, inside_geometry=0, rays=0, light_samples=M, gather_rays=K,
                     seconds=time.perf_counter() - t0)
    return out


# a lightmap keeps its gather's records for a relight when they take at most this many bytes
# (12 bytes per texel and patch side its rays hit, 24 for a directional lightmap: the Cornell
# box at 256 x 256 at medium keeps 115 MiB, 225 MiB directional, bench.lightmap_memory: with
# the refinement's extra rays, about 37 and 72 bytes per gather ray of the preset)
KEEP_BYTES = 1 << 30
KEPT_BYTES_PER_RAY = 45
KEPT_BYTES_PER_RAY_DIRECTIONAL = 85


class KeptLightmap(NamedTuple):
    """What a relight of a lightmap needs (core.lightmap.relight): its texels and where they
    sample, which of them take light (ok, the valid ones idx) and which are pressed dark,
    the gather's records (a tuple of the chunks' KeptGathers), the rays and sky fraction of each
    texel, how far its indirect light is shared (reach, texels), its direct light samples
    (DirectSamples) and the emitters its gather rays hit (records), the padding; the
    fingerprint and patch count of the solution it was gathered from; and the lightmap's
    triangles, uv and chart, from which tex and points are made again (stored.py)."""
    tex: Texels
    points: TexelPoints
    ok: np.ndarray
    idx: np.ndarray
    pressed: np.ndarray
    gather: KeptGather
    rays_of: np.ndarray
    sky: np.ndarray
    reach: np.ndarray
    direct: object
    emitter_hits: tuple
    padding: int
    fingerprint: dict
    patches: int
    triangles: np.ndarray
    uv: np.ndarray
    chart: np.ndarray
    sky_l1: np.ndarray | None = None  # a directional lightmap's sky L1 per unit sky radiance
    free: np.ndarray | None = None  # Gathered.free (None: every texel's footprint free)


def kept_bytes(n_texels, gather_rays, directional=False):
    """About what a lightmap's records kept for a relight take."""
    return n_texels * gather_rays * (KEPT_BYTES_PER_RAY_DIRECTIONAL if directional else KEPT_BYTES_PER_RAY)


def keeps_records(width, height, gather_rays, directional=False):
    """Whether a lightmap of this size keeps its gather for a relight by default."""
    return kept_bytes(0.8 * width * height, gather_rays, directional) <= KEEP_BYTES


def joined_gather(pieces):
    """Chunks' KeptGathers as one (for a file: in memory a lightmap keeps its chunks' as they
    came, since joining them would hold every record twice for a while)."""
    def cat(parts):
        return None if parts[0] is None else np.concatenate(parts)
    bounce = FirstBounce(*(cat([getattr(k.bounce, f) for k in pieces]) for f in FirstBounce._fields))
    near = nearfield.NearRecords(rays=0, **{f: cat([getattr(k.near, f) for k in pieces])
                                            for f in nearfield.NearRecords._fields if f != "rays"})
    return KeptGather(*(cat([getattr(k, f) for k in pieces]) for f in ("texel", "side", "count")), bounce,
                      cat([k.slope for k in pieces]), near)


def finish(tex, points, ok, idx, pressed, D, I, reach, pI, scene, emission, padding, l1=None, free=None):
    """The Lightmap from the texels' direct light D and gathered indirect light I (m, 3),
    the sky included: fireflies capped, the indirect light shared over reach (m,) texels,
    albedo applied; stats left to the caller. pI (m,) the patches' indirect light, the
    cap's floor. l1: (direct, indirect) L1 (m, 3, 3) each of a directional lightmap, the
    indirect one capped and shared as I is. free (m,): share_indirect's. Returns the
    Lightmap and the texels capped."""
    before = I.mean(1)
    hot = cap_fireflies(I, tex, ok, FIREFLY_PATCH * pI)
    if l1 is None:
        I_img = share_indirect(I, reach, tex, ok, free=free)
        return assemble(tex, points, idx, D, I, I_img, scene, emission, padding, np.flatnonzero(pressed)), hot
    l1_direct, l1_indirect = l1
    l1_indirect = l1_indirect.copy()
    l1_indirect[hot] *= (I[hot].mean(1) / np.maximum(before[hot], 1e-300))[:, None, None]
    I_img, l1_img = share_indirect(I, reach, tex, ok, l1_indirect.reshape(-1, 9), free)
    total = l1_direct + l1_img.reshape(-1, 9)[tex.pixel].reshape(-1, 3, 3)
    return assemble(tex, points, idx, D, I, I_img, scene, emission, padding, np.flatnonzero(pressed), total), hot


def bake_lightmap(result: BakeResult, triangles: ArrayLike, uv: ArrayLike, chart: ArrayLike, width: int, height: int,
                  padding: int = 2, light_samples: int | None = None, gather_rays: int | None = None, seed: int = 0,
                  progress: Progress | None = None, cancel: Cancel | None = None,
                  memory_limit: int | None = None, keep: bool | None = None, directional: bool = False) -> Lightmap:
    """Lightmap of the scene triangles `triangles` (k,) whose lightmap UVs are uv (k, 3, 2) in
    [0, 1] (chart (k,) per triangle, from core.lightmap.atlas), from a core.bake result.
    With keep (default: when the records fit in KEEP_BYTES), the lightmap keeps its gather
    (Lightmap.kept, a KeptLightmap) so that core.relight_lightmap can relight it. With
    directional, Lightmap.l1 holds the L1 of a directional lightmap (directional.py)."""
    t0 = time.perf_counter()
    solution = result.gather_inputs()
    scene, settings = solution.scene, solution.settings
    tracker = Tracker(progress, cancel, STAGES)
    tracker.update("texels", 0.0, force=True)
    triangles = np.asarray(triangles, np.int64)
    M = int(light_samples or settings.texel_light_samples)
    K = int(gather_rays or settings.texel_rays)
    if keep is None:
        keep = keeps_records(width, height, K, directional)
    check_memory(int(0.8 * width * height), width, height, K, memory_limit, keep, directional)
    tex = Texels(uv, chart, width, height)
    tracker.check("texels")
    if len(tex) == 0:
        return _black_lightmap(tex, width, height, M, K, t0)
    caster = RayCaster(scene)
    points = TexelPoints(scene, triangles, tex, uv, width, height, caster.eps)
    rng = np.random.default_rng(seed + 0x11A7)
    tracker.update("texels", 1.0, force=True)
    m = len(tex)
    emitters = Emitters(scene)
    gather = TexelGather(result, solution, points, caster, emitters, settings.threads, tracker, keep, directional)
    gathered = Gathered(m, K, *gather.run(np.arange(m), K, PaddedLattice(m, GATHER_BLOCKS, K, rng), gather.has_solids))
    # texels pressed against another surface (a box's bottom on the floor) take no light;
    # those inside a solid (a floor under a wall) are filled from their chart instead
    pressed = solution.transport.contact.pressed(points.tri, points.x) & points.valid & ~gathered.inside
    ok = points.valid & ~gathered.inside & ~pressed
    _, pI = patch_light(result, solution, points, tex)
    refine_gather(gathered, gather, ok, points.size, K, rng, neutral_share(solution, points, tex))

    # texels with an emitter or light close by see it at a steep, grazing angle: their
    # direct light takes many more samples (as corners do)
    near = near_points(scene, points.x, solution.patches.edge[points.tri].astype(np.float64), points.n, emitters)
    lighting = DirectLight(scene, caster, emitters, settings.threads, tracker)
    found, m_of = direct_light(lighting, points, tex, ok, near, M, gathered.rays_of, rng)
    idx = np.flatnonzero(ok)
    hits = emitter_hit_records(gathered.emitter_hits, gathered.rays_of, m_of, m)
    D = direct_irradiance(found, idx, m, scene, result.light_scale, result.emission)
    D += spmv(*hits, result.emission, m)
    I = gathered.indirect
    I += gathered.sky[:, None] * scene.sky[None, :]
    reach = gathered.reach(points.size)
    l1 = None
    if directional:
        l1 = (direct_l1(found, idx, m, scene, points, result.light_scale, result.emission, hits),
              gathered.l1 + gathered.sky_l1[:, None, :] * scene.sky[None, :, None])
    out, hot = finish(tex, points, ok, idx, pressed, D, I, reach, pI, scene, result.emission, padding, l1,
                      gathered.free)
    out.kept = None
    if keep:
        out.kept = KeptLightmap(tex, points, ok, idx, pressed, tuple(gathered.kept), gathered.rays_of, gathered.sky,
                                reach, found, hits, int(padding), result.fingerprint, solution.patches.count,
                                triangles, np.asarray(uv, np.float64), np.asarray(chart, np.int64),
                                gathered.sky_l1, gathered.free)
    out.stats = dict(texels=len(tex), valid_texels=len(idx), inside_geometry=int(gathered.inside.sum()),
                     rays=int(gathered.rays + found.rays), fireflies=int(hot.sum()),
                     light_samples=M, gather_rays=K, seconds=time.perf_counter() - t0, kept=bool(keep))
    tracker.update("lightmap direct", 1.0, force=True)
    return out
