"""What a bake will cost, before it runs: patches, rays, peak memory and time.

The time comes from this machine's ray rate, measured on the scene itself: a short batch of
incoherent rays (cosine directions from random points on its triangles, as the gathers
cast them) through the scene's own BVH, on the bake's threads. The whole bake runs at about
half that raw rate (the per-ray NumPy work around embree), so the estimate divides by
BAKE_EFFICIENCY. Counts are what the bake casts before refinement and adaptive extras, so
the time is a lower estimate of the same order.
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..common.parallel import run_chunks
from ..common.progress import Tracker
from ..common.rays import RayCaster
from ..common.warps import cosine_directions, fold_into_triangle
from ..scene.scene import Scene
from .bake import estimate_bytes
from .patches import patch_size_for, split_counts
from .settings import BakeSettings, lightmap_solve

BAKE_EFFICIENCY = 0.5  # the whole bake's rays per second over raw embree's (measured 0.51-0.55)
CALIBRATION_RAYS = 1 << 16  # per thread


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
    t0 = time.perf_counter()
    run_chunks([0] * threads, lambda _: caster.intersect(o, d), threads, Tracker(None, None, (("rate", 1),)),
               "rate")
    return threads * CALIBRATION_RAYS / max(time.perf_counter() - t0, 1e-9)


def estimate(scene: Scene, quality: str = "medium", texels: int = 0, for_lightmaps: bool = False,
             rate: float | None = None, **settings: Any) -> dict:
    """A bake's cost before it runs: dict(patches, rays, texels, bytes, rays_per_second,
    seconds). texels: the lightmap texels to gather (0 for colour attributes); with
    for_lightmaps the solve is the lightmap one (its preset's patches and rays). rate: rays
    per second to assume (default: ray_rate() measured now)."""
    kw = lightmap_solve(dict(settings, quality=quality)) if for_lightmaps else dict(settings, quality=quality)
    cfg = BakeSettings.from_quality(kw.pop("quality"), **{k: v for k, v in kw.items() if k != "seed"})
    size = cfg.patch_size or patch_size_for(scene, cfg.target_patches)
    n = split_counts(scene, size)
    patches = int(np.sum(n * n))
    sides = 2 * patches
    corners = 3 * int(np.sum(scene.valid))
    rays = sides * (cfg.rays_per_patch + cfg.light_samples) + corners * cfg.corner_samples
    rays += texels * (cfg.texel_rays + cfg.texel_light_samples)
    if rate is None:
        rate = ray_rate(scene, cfg.threads)
    return dict(patches=patches, rays=int(rays), texels=int(texels), threads=cfg.threads,
                bytes=estimate_bytes(patches, len(scene.triangles), len(scene.lights), cfg),
                rays_per_second=float(rate), seconds=float(rays / (BAKE_EFFICIENCY * rate)))
