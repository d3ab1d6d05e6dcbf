"""Gather rays that meet a mirror or glass go on: off the mirror, or through the glass, to
the diffuse surface or the sky they end on.

Radiosity moves light between diffuse patches only. A mirror or a glass ball has no patch
of its own (Scene.specular); a gather ray that meets one is reflected (a mirror keeps it
with the chance of its reflectance) or, at glass, reflected or refracted by the chance
Fresnel's equations give, until it meets a diffuse surface, escapes, or has turned
MAX_BOUNCES times. Each ray is one path, kept or lost whole, so the records built from the
rays stay counts over rays. A path's random choices come from a hash of its ray's key and
the bounce, so a bake stays the same for a seed whatever its chunks and threads.

Light samples are not continued: a shadow ray that meets a mirror or glass is blocked, as
in Cycles. The light that reaches a surface by way of a mirror or a lens (a caustic) is
found only by the gather rays that end on an emitter after a bounce (Paths.bent): they
carry the emitter's light whole, since no light sample could have found that path.
"""
from typing import NamedTuple

import numpy as np

from .sequences import hashed_uniform

MAX_BOUNCES = 8  # a ray in a glass ball turns at least twice, and total reflection adds more


class Paths(NamedTuple):
    """Where rays end after any turns at mirrors and glass. tri, u, v, dist, facing are the
    last segment's hit as RayCaster.intersect gives it (tri -1 for the sky and for lost
    rays), origin and direction (n, 3) float32 that segment's start and way (the ray's own
    where it met no mirror or glass), bent (n,) bool the rays that turned at least once,
    lost (n,) bool the rays a mirror absorbed or that turned too often: neither a hit nor
    the sky."""
    tri: np.ndarray
    u: np.ndarray
    v: np.ndarray
    dist: np.ndarray
    facing: np.ndarray
    origin: np.ndarray
    direction: np.ndarray
    bent: np.ndarray
    lost: np.ndarray


def trace(caster, scene, origin, direction, key, far=None):
    """Paths of rays origin, direction (n, 3); key (n,) integers unique to each ray of the
    bake (its random choices); far (n,) the first segment's reach, or None."""
    origin = np.ascontiguousarray(origin, np.float32)
    direction = np.ascontiguousarray(direction, np.float32)
    tri, u, v, dist, facing = caster.intersect(origin, direction, facing=True, far=far)
    n = len(tri)
    bent = np.zeros(n, bool)
    lost = np.zeros(n, bool)
    if not scene.specular_count:
        return Paths(tri, u, v, dist, facing, origin, direction, bent, lost)
    cur = np.flatnonzero(tri >= 0)
    cur = cur[scene.specular[tri[cur]]]
    if not len(cur):
        return Paths(tri, u, v, dist, facing, origin, direction, bent, lost)
    origin, direction = origin.copy(), direction.copy()
    key = np.asarray(key).astype(np.uint64)
    for bounce in range(MAX_BOUNCES):
        t = tri[cur]
        y = origin[cur] + direction[cur].astype(np.float64) * dist[cur, None]
        d = direction[cur].astype(np.float64)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        new_d, keep = _turn(scene, t, u[cur], v[cur], d, facing[cur], hashed_uniform(key[cur], bounce))
        gone = cur[~keep]
        lost[gone] = True
        tri[gone] = -1
        cur = cur[keep]
        if not len(cur):
            break
        new_d = new_d[keep]
        face = scene.normal[t[keep]]
        # off the face on the side the ray leaves by
        side = np.sign(np.einsum("ij,ij->i", new_d, face))[:, None]
        origin[cur] = y[keep] + caster.eps * side * face
        direction[cur] = new_d
        bent[cur] = True
        t2, u2, v2, d2, f2 = caster.intersect(origin[cur], direction[cur], facing=True)
        tri[cur], u[cur], v[cur], dist[cur], facing[cur] = t2, u2, v2, d2, f2
        cur = cur[t2 >= 0]
        cur = cur[scene.specular[tri[cur]]]
        if not len(cur):
            break
    else:
        lost[cur] = True
        tri[cur] = -1
    return Paths(tri, u, v, dist, facing, origin, direction, bent, lost)


def _turn(scene, t, u, v, d, facing, xi):
    """New unit directions (n, 3) of rays d (n, 3) that met mirror or glass triangles t at
    barycentric (u, v) on the side facing says (< 0: the front), and (n,) bool whether each
    goes on; xi (n,) uniform numbers."""
    front = facing < 0
    face = np.where(front[:, None], scene.normal[t], -scene.normal[t])
    # the shading normal on the side the ray comes from; the face's where the two disagree
    n = scene.shading_at(t, u.astype(np.float64), v.astype(np.float64))
    n = np.where(front[:, None], n, -n)
    ci = -np.einsum("ij,ij->i", d, n)
    bad = ci <= 1e-6
    n[bad] = face[bad]
    ci[bad] = -np.einsum("ij,ij->i", d[bad], n[bad])
    out = d + 2 * ci[:, None] * n
    keep = np.ones(len(t), bool)
    mirror = scene.mirror[t] > 0
    keep[mirror] = xi[mirror] < scene.mirror[t[mirror]]
    glass = np.flatnonzero(~mirror)
    if len(glass):
        # the ray enters where it meets the side that faces out of the solid
        entering = front[glass] == scene.glass_outward[t[glass]]
        ior = scene.glass[t[glass]]
        eta = np.where(entering, 1 / ior, ior)  # n1 / n2
        c = ci[glass]
        k = 1 - eta * eta * (1 - c * c)
        ct = np.sqrt(np.maximum(k, 0))
        # Fresnel's reflectance of unpolarised light, n1 cos_i against n2 cos_t (n2 = n1 / eta)
        rs = (eta * c - ct) / np.maximum(eta * c + ct, 1e-12)
        rp = (c - eta * ct) / np.maximum(c + eta * ct, 1e-12)
        fresnel = np.where(k <= 0, 1.0, 0.5 * (rs * rs + rp * rp))
        refract = np.flatnonzero(xi[glass] >= fresnel)
        g = glass[refract]
        out[g] = eta[refract, None] * d[g] + (eta * c - ct)[refract, None] * n[g]
    out /= np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-30)
    return out, keep

