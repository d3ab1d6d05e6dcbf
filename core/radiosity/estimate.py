"""What a bake will cost, before it runs: patches, rays, peak memory and time.

The time comes from this machine's ray rate, measured on the scene itself: a short batch of
incoherent rays (cosine directions from random points on its triangles, as the gathers
cast them) through the scene's own BVH, on the bake's threads. The whole bake runs at about
half that raw rate (the per-ray NumPy work around embree), so the estimate divides by
BAKE_EFFICIENCY, and adds SETUP_SECONDS. The patches are counted after the gaps'
refinement, made as the bake makes it; the rays are the sides' gather rays and light
samples (sides that see only the sky casting the probes alone, sky_share), the corners'
light samples and the gather of the corners on hard edges and open borders (crease_corners;
CREASE_RAYS_PER_RAY rays for each of their gather rays: the light sample at its hit and the
near field's). The corners beside shadow edges and beside sides with close hits gather too;
which they are is known only once the patches have cast their rays, so they are counted as
BESIDE times the crease corners. The count is off by up to about 2 x either way
(bench.estimate_bench).
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..common.arrays import row_ids
from ..common.contact import Contact
from ..common.lenses import AIMED_PER_K, AIMED_PER_N, Lenses
from ..common.parallel import run_chunks
from ..common.progress import Tracker
from ..common.rays import RayCaster
from ..common.topology import border_vertices, interior_backs
from ..common.warps import cosine_directions, fold_into_triangle
from ..probes.gather import RAYS_PER_TEXEL_RAY, SAMPLES_PER_TEXEL_SAMPLE
from ..scene.scene import Scene
from .bake import estimate_bytes, preset_patch_area
from .corners import CLOSE_MIN_RAYS
from .patches import Patches, cell_areas, patch_size_for, split_counts
from .pressed import free_fraction
from .refine import gap_splits
from .settings import BakeSettings, lightmap_solve
from .transport import probe_count, side_rays

BAKE_EFFICIENCY = 0.5  # the whole bake's rays per second over raw embree's (measured 0.51-0.55)
PER_LIGHT = 0.33  # a light sample costs 1 + this x the light objects rays (the lamp room's three: 2 x)
SETUP_SECONDS = 0.15  # what any bake spends besides its rays (the BVHs, the patches, the solve's start)
# rays a crease corner casts per gather ray (at medium the Cornell box 3.4, the lamp and window rooms 2.7)
CREASE_RAYS_PER_RAY = 3.0
# corners that gather per crease corner, those beside shadow edges and (with as many rays as
# corners.CLOSE_MIN_RAYS) beside sides with close hits among them: in the Cornell box, the
# lamp and the window rooms at medium 1.32, 1.10 and 1.12 with the shadow edges alone, 1.70,
# 1.86 and 2.58 with both
BESIDE = {False: 1.2, True: 1.9}
CALIBRATION_RAYS = 1 << 16  # per thread
CALIBRATION_ROUNDS = 4


def ray_rate(scene: Scene, threads: int, rng=None, caster: RayCaster | None = None) -> float:
    """Incoherent rays per second through the scene's BVH on `threads` threads."""
    caster = caster or RayCaster(scene)
    rng = rng or np.random.default_rng(0)
    tris = np.flatnonzero(scene.valid)
    pick = tris[rng.integers(0, len(tris), CALIBRATION_RAYS)]
    r1, r2 = rng.random(CALIBRATION_RAYS), rng.random(CALIBRATION_RAYS)
    fold_into_triangle(r1, r2)
    p = scene.vertices[scene.triangles[pick]]
    x = p[:, 0] + r1[:, None] * (p[:, 1] - p[:, 0]) + r2[:, None] * (p[:, 2] - p[:, 0])
    n = scene.normal[pick]
    d, _ = cosine_directions(n, rng.random(CALIBRATION_RAYS), rng.random(CALIBRATION_RAYS))
    o = (x + caster.eps * n).astype(np.float32)
    d = d.astype(np.float32)
    caster.intersect(o[:1024], d[:1024])  # warm
    # the fastest of a few rounds: one round's tens of milliseconds swing by 2 x with thread
    # start-up and the clock's ramp, the fastest by a few per cent
    best = np.inf
    for _ in range(CALIBRATION_ROUNDS):
        t0 = time.perf_counter()
        run_chunks([0] * threads, lambda _: caster.intersect(o, d), threads, Tracker(None, None, (("rate", 1),)),
                   "rate")
        best = min(best, time.perf_counter() - t0)
    return threads * CALIBRATION_RAYS / max(best, 1e-9)


SKY_POINTS, SKY_PROBES = 512, 16


def sky_share(scene: Scene, caster: RayCaster, rng=None) -> float:
    """The share of patch sides that see only the sky: of random points on the sides that
    take part (area-weighted), those whose SKY_PROBES cosine rays all miss, as a side's
    probe rays do when it casts no more (transport.form_factors)."""
    rng = rng or np.random.default_rng(1)
    back = ~interior_backs(scene)
    tris = np.flatnonzero(scene.valid)
    w = scene.area[tris] * (1 + back[tris])
    pick = tris[np.minimum(np.searchsorted(np.cumsum(w) / w.sum(), rng.random(SKY_POINTS)), len(tris) - 1)]
    r1, r2 = rng.random(SKY_POINTS), rng.random(SKY_POINTS)
    fold_into_triangle(r1, r2)
    p = scene.vertices[scene.triangles[pick]]
    x = p[:, 0] + r1[:, None] * (p[:, 1] - p[:, 0]) + r2[:, None] * (p[:, 2] - p[:, 0])
    # a side of a two-sided triangle: the back one with half the chance
    flip = back[pick] & (rng.random(SKY_POINTS) < 0.5)
    n = np.repeat(scene.normal[pick] * np.where(flip, -1.0, 1.0)[:, None], SKY_PROBES, axis=0)
    d, _ = cosine_directions(n, rng.random(len(n)), rng.random(len(n)))
    hit = caster.intersect(np.repeat(x, SKY_PROBES, axis=0) + caster.eps * n, d)[0]
    return float(np.mean(np.all(hit.reshape(SKY_POINTS, SKY_PROBES) < 0, axis=1)))


def crease_corners(scene: Scene, hard_edge_degrees: float) -> int:
    """About how many corner points gather light of their own: one per plane at each vertex
    on an edge sharper than hard_edge_degrees or on an open border."""
    tris = scene.triangles[scene.valid]
    if not len(tris):
        return 0
    normal = scene.normal[scene.valid]
    cv = tris.reshape(-1)
    cn = np.repeat(normal, 3, axis=0)
    V = len(scene.vertices)
    # a vertex whose faces' normals spread wider than the hard edge angle
    first = np.full((V, 3), np.nan)
    first[cv[::-1]] = cn[::-1]
    lim = np.cos(np.radians(hard_edge_degrees))
    sharp = np.zeros(V, bool)
    sharp[cv[np.abs(np.einsum("ij,ij->i", cn, first[cv])) < lim]] = True
    sharp |= border_vertices(tris, V)
    on = sharp[cv]
    q = np.round(cn[on] * 1e3).astype(np.int64)
    ids = row_ids(np.concatenate([cv[on, None], q], 1))
    return int(ids.max()) + 1 if len(ids) else 0


def estimate(scene: Scene, quality: str = "medium", texels: int = 0, for_lightmaps: bool = False,
             rate: float | None = None, light_probes: int = 0, **settings: Any) -> dict:
    """A bake's cost before it runs: dict(patches, rays, texels, probes, bytes,
    rays_per_second, seconds). texels: the lightmap texels to gather (0 for colour
    attributes); with for_lightmaps the solve is the lightmap one (its preset's patches and
    rays); light_probes: the probes to gather after it (core.bake_probes). rate: rays per
    second to assume (default: ray_rate() measured now)."""
    kw = lightmap_solve(dict(settings, quality=quality)) if for_lightmaps else dict(settings, quality=quality)
    cfg = BakeSettings.from_quality(kw.pop("quality"), **{k: v for k, v in kw.items() if k != "seed"})
    size = cfg.patch_size or patch_size_for(scene, cfg.target_patches)
    n = split_counts(scene, size)
    caster = RayCaster(scene)
    area, cell_area = preset_patch_area(scene, cfg, size), cell_areas(scene, n)
    probes = 0
    if cfg.refine_gaps:
        # the gaps' refinement, as the bake makes it (its probes cost about a fifth of a draft
        # bake's rays, a twentieth of a medium one's): it can add more patches than there were
        patches_ = Patches(scene, size, n)
        contact = Contact(scene, caster.eps, cfg.threads, caster)
        free = free_fraction(contact, patches_, cell_area=cell_area, patch_area=area)
        sub, probes = gap_splits(scene, caster, patches_, ~interior_backs(scene), np.random.default_rng(0x6A9),
                                 partly_pressed=(free > 0) & (free < 1), threads=cfg.threads)
        cells_of_tri = np.repeat(np.arange(len(n)), n * n)
        per_tri = np.bincount(cells_of_tri, weights=sub * sub, minlength=len(n))
    else:
        per_tri = (n * n).astype(np.float64)
    patches = int(per_tri.sum())
    # the back of a closed solid's face takes no part
    per_tri_sides = per_tri * (1 + ~interior_backs(scene))
    sides = int(per_tri_sides.sum())
    corners = 3 * int(np.sum(scene.valid))
    N = cfg.rays_per_patch
    probe = probe_count(N)
    # a fine mesh's sides cast fewer (transport.side_rays)
    tri_rays = side_rays(cell_area, N, area)
    mean_rays = float(np.sum(tri_rays * per_tri_sides)) / max(sides, 1)
    gather = probe + (mean_rays - probe) * (1 - sky_share(scene, caster))
    # the rays aimed at mirrors and glass for the emitters seen in them (lenses.py)
    pieces = len(Lenses(scene)) if np.any(scene.emission.max(axis=1) > 0) else 0
    gather += pieces * (mean_rays - probe) / AIMED_PER_N
    light = sides * cfg.light_samples + corners * cfg.corner_samples + texels * cfg.texel_light_samples
    # a light probe: its sphere rays, and a shadow ray per sample of each light object and of
    # the emitters
    sources = len(scene.lights) + int(np.any(scene.emission.max(axis=1) > 0))
    light += light_probes * SAMPLES_PER_TEXEL_SAMPLE * cfg.texel_light_samples * sources
    sphere = light_probes * RAYS_PER_TEXEL_RAY * cfg.texel_rays
    gathering = crease_corners(scene, cfg.hard_edge_degrees) * BESIDE[cfg.crease_rays >= CLOSE_MIN_RAYS]
    # with mirrors or glass, taken as in front of every such corner (lens_corner_rays)
    lens = cfg.lens_corner_rays if pieces else 1
    crease = gathering * cfg.crease_rays * lens * (CREASE_RAYS_PER_RAY + pieces / AIMED_PER_K)
    rays = probes + sides * gather + texels * cfg.texel_rays + light + sphere + crease
    # a light sample's NumPy work grows with the light objects it is weighed against
    work = rays + light * PER_LIGHT * len(scene.lights)
    if rate is None:
        rate = ray_rate(scene, cfg.threads, caster=caster)
    return dict(patches=patches, rays=int(rays), texels=int(texels), probes=int(light_probes), threads=cfg.threads,
                bytes=estimate_bytes(patches, len(scene.triangles), len(scene.lights), cfg,
                                     rays_per_side=float(np.sum(tri_rays * per_tri)) / max(patches, 1)),
                rays_per_second=float(rate), seconds=float(SETUP_SECONDS + work / (BAKE_EFFICIENCY * rate)))
