"""A lightmap relit: its own gather rays and light samples, evaluated against a relit solution.

Every texel's light is linear in what its rays found: its light samples (per unit of each
light's power and each emitter's emission), the patch sides its gather rays hit (times what
each side sends back) and the uneven hits' first bounce. A lightmap baked with keep holds
those records (gather.KeptLightmap); here they meet a solution relit with new light values
(BakeResult.relit), and the same firefly cap, sharing and albedo as the bake's turn them into
a Lightmap. Not a ray is cast.
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from ..radiosity.relight import SceneChanged
from ..radiosity.solve import first_bounce, record_light, spmv
from .directional import add_weighted, direct_l1
from .gather import Lightmap, direct_irradiance, finish, near_light, patch_light, patch_sends

if TYPE_CHECKING:
    from ..radiosity.bake import BakeResult


def relight_lightmap(lightmap: Lightmap, result: BakeResult) -> Lightmap:
    """lightmap under result's light values; result is the solution it was baked from,
    relit (BakeResult.relit). Raises ValueError when the lightmap kept no records or result
    is another geometry's."""
    t0 = time.perf_counter()
    k = getattr(lightmap, "kept", None)
    if k is None:
        raise ValueError("this lightmap kept no gather records (too large, or baked with keep=False): bake it again")
    solution = result.gather_inputs()
    if result.fingerprint != k.fingerprint or solution.patches.count != k.patches:
        raise SceneChanged(["the solution is not the one the lightmap was gathered from"])
    scene, m = solution.scene, len(k.tex)
    D = direct_irradiance(k.direct, k.idx, m, scene, result.light_scale, result.emission)
    D += spmv(*k.emitter_hits, result.emission, m)
    sent = patch_sends(result, solution)
    directional = bool(k.gather) and k.gather[0].slope is not None
    I = np.zeros((m, 3))
    indirect = np.zeros((m, 3, 3)) if directional else None  # a directional lightmap's L1
    for g in k.gather:
        I += np.stack([np.bincount(g.texel, weights=g.count * sent[g.side, c], minlength=m) for c in range(3)], 1)
        b = g.bounce
        if len(b.weight):
            I += first_bounce(b.row, b.source, b.weight, b.patch, solution.patch_albedo, scene, result.emission,
                              result.light_scale, m)
        if g.near is not None:
            near_I, near_l1 = near_light(g.near, m, result, solution)
            I += near_I
            if directional:
                indirect += near_l1
        if directional:
            add_weighted(indirect, g.texel, sent[g.side], g.slope)
            if len(b.weight):
                amounts = record_light(b.source, b.weight, b.patch, solution.patch_albedo, scene, result.emission,
                                       result.light_scale)
                add_weighted(indirect, b.row, amounts, b.slope)
    I /= k.rays_of[:, None]
    I += k.sky[:, None] * scene.sky[None, :]
    l1 = None
    if directional:
        indirect /= k.rays_of[:, None, None]
        indirect += k.sky_l1[:, None, :] * scene.sky[None, :, None]
        l1 = (direct_l1(k.direct, k.idx, m, scene, k.points, result.light_scale, result.emission, k.emitter_hits),
              indirect)
    _, pI = patch_light(result, solution, k.points, k.tex)
    out, hot = finish(k.tex, k.points, k.ok, k.idx, k.pressed, D, I, k.reach, pI, scene, result.emission, k.padding,
                      l1, k.free)
    out.kept = k
    out.stats = dict(lightmap.stats, rays=0, relit=True, fireflies=int(hot.sum()), seconds=time.perf_counter() - t0)
    return out
