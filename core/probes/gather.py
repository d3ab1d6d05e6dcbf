"""The light at probe points: the radiance arriving from every direction, projected onto L2
spherical harmonics (sh.py), from a solved bake.

Three parts, each sampled on its own, per probe:
- rays over the whole sphere (a Fibonacci lattice, turned at random per probe) that find
  the surfaces' reflected light, as the bake reconstructs it at the hit point (the
  preview's BakedLight), or the sky where they miss;
- the emitting triangles, sampled by area, balanced against the sphere rays that also find
  them (multiple importance sampling, the power heuristic): a small lamp is found by its
  area samples, a glowing wall around the probe by the rays;
- each light object, sampled over its shape from the probe with shadow rays, each sample
  a delta of light in its own direction.
A probe whose rays meet back faces for more than INSIDE_SHARE of them stands inside a
solid (or outside a closed room): it is flagged, for engines to skip or push out.
"""
import time
from typing import NamedTuple

import numpy as np

from ..common import specular
from ..common.emitters import Emitters
from ..common.parallel import run_chunks
from ..common.progress import Tracker
from ..common.rays import RayCaster
from ..common.sequences import lattice_points
from ..lightmap.directional import towards_lights
from ..preview.surfaces import BakedLight
from ..radiosity.solve import light_scales
from . import sh

INSIDE_SHARE = 0.25
CHUNK_RAYS = 1 << 17
RAYS_PER_TEXEL_RAY = 32      # a probe's sphere rays: 32 x the preset's texel rays (2560 at medium)
SAMPLES_PER_TEXEL_SAMPLE = 8  # its light and emitter samples: 8 x the texels' (384 at medium)


class Probes(NamedTuple):
    """positions (N, 3); sh (N, 9, 3) the incoming radiance's coefficients per colour
    channel (sh.py), W m^-2 sr^-1, in the scene's own axes; inside (N,) bool, flagged as in
    geometry; back_share (N,) the share of its rays that met back faces; stats."""
    positions: np.ndarray
    sh: np.ndarray
    inside: np.ndarray
    back_share: np.ndarray
    stats: dict

    def irradiance(self, normals, index):
        """(n, 3) E at unit normals (n, 3) from probes index (n,)."""
        return sh.irradiance(self.sh[np.asarray(index, np.int64)], normals)


def fibonacci_sphere(n):
    """(n, 3) unit directions of equal area cells (a Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (1 + 5 ** 0.5) * k
    r = np.sqrt(np.maximum(1 - z * z, 0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


def _rotations(rng, n):
    """(n, 3, 3) uniformly random rotations."""
    q, r = np.linalg.qr(rng.standard_normal((n, 3, 3)))
    q *= np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]
    q[np.linalg.det(q) < 0, :, 0] *= -1
    return q


def bake_probes(result, positions, rays=None, light_samples=None, seed=0, progress=None, cancel=None):
    """Probes at positions (N, 3) from a core.bake result (its relit copies too). rays:
    sphere rays per probe, light_samples: samples per light object and of the emitters per
    probe (defaults from the bake's preset)."""
    t0 = time.perf_counter()
    x = np.asarray(positions, np.float64).reshape(-1, 3)
    if not np.all(np.isfinite(x)):
        raise ValueError("probe positions must be finite")
    inputs = result.gather_inputs()
    scene, settings = inputs.scene, inputs.settings
    N = int(rays or RAYS_PER_TEXEL_RAY * settings.texel_rays)
    M = int(light_samples or SAMPLES_PER_TEXEL_SAMPLE * settings.texel_light_samples)
    if N < 16 or M < 1:
        raise ValueError(f"a probe needs at least 16 rays and 1 light sample, got {N} and {M}")
    tracker = Tracker(progress, cancel, [("probes", 1.0)])
    tracker.update("probes", 0.0, force=True)
    P = len(x)
    if P == 0:
        return Probes(x, np.zeros((0, 9, 3)), np.zeros(0, bool), np.zeros(0), dict(probes=0, rays=0, seconds=0.0))
    caster = RayCaster(scene)
    gather = _ProbeGather(result, scene, caster, N, M, int(seed) + 0x9B0E)
    per = max(1, CHUNK_RAYS // (N + M * (len(scene.lights) + 1)))
    chunks = [np.arange(i, min(i + per, P)) for i in range(0, P, per)]
    out = run_chunks(chunks, lambda c: gather.chunk(x[c], c), settings.threads, tracker, "probes")
    coeffs = np.concatenate([o[0] for o in out])
    back = np.concatenate([o[1] for o in out])
    rays_cast = int(sum(o[2] for o in out))
    tracker.update("probes", 1.0, force=True)
    return Probes(x, coeffs, back > INSIDE_SHARE, back, dict(probes=P, rays=rays_cast, rays_per_probe=N,
                                                             light_samples=M, seconds=time.perf_counter() - t0))


class _ProbeGather:
    def __init__(self, result, scene, caster, N, M, seed):
        self.scene, self.caster, self.N, self.M = scene, caster, N, M
        self.light = BakedLight.from_result(result)
        self.emission = np.asarray(result.emission, np.float64)
        self.scales = light_scales(scene, result.light_scale)
        self.emitters = Emitters(scene)
        self.sphere = fibonacci_sphere(N)
        self.lattice = lattice_points(3, M)
        self.seed = seed

    def chunk(self, x, index):
        scene, N, M = self.scene, self.N, self.M
        G = len(x)
        # per probe its own turn of the sphere's lattice and shift of the light samples,
        # seeded by its index: a probe's light does not depend on the chunk it falls in
        rngs = [np.random.default_rng([self.seed, int(k)]) for k in index]
        turn = np.stack([_rotations(r, 1)[0] for r in rngs])
        shift = np.stack([r.random(3) for r in rngs])
        d = np.einsum("gij,nj->gni", turn, self.sphere).reshape(-1, 3)
        o = np.repeat(x, N, 0)
        # off mirrors and through glass to where each ray ends (common/specular.py)
        key = np.repeat(np.asarray(index, np.int64), N) * N + np.tile(np.arange(N), G) if scene.specular_count else None
        tri, u, v, dist, facing, _, d_end, bent, lost = specular.trace(self.caster, scene, o, d, key)
        hit = tri >= 0
        front = facing < 0
        L = np.broadcast_to(scene.sky, (len(d), 3)).copy()
        L[lost] = 0.0
        h = np.flatnonzero(hit)
        if len(h):
            t = tri[h]
            # an emitter seen off a mirror or through glass: no light sample finds it
            share = np.where(bent[h], 1.0, self._ray_share(t, d_end[h], dist[h].astype(np.float64)))
            L[h] = self.light.outgoing(scene, t, u[h], v[h], front[h]) - self.emission[t] * (1 - share)[:, None]
        y = sh.basis(d)
        coeffs = np.einsum("gnk,gnc->gkc", y.reshape(G, N, 9), L.reshape(G, N, 3)) * (4 * np.pi / N)
        back = (hit & ~front).reshape(G, N).mean(1)
        rays = len(d)
        samples = (self.lattice[None] + shift[:, None, :]) % 1.0  # (G, M, 3)
        xs = np.repeat(x, M, 0)
        if len(self.emitters):
            c, n = self._emitters(xs, samples.reshape(-1, 3))
            coeffs += c.reshape(G, M, 9, 3).sum(1) / M
            rays += n
        for k, towards in enumerate(towards_lights(scene, x)):
            c, n = self._light(k, xs, np.repeat(towards, M, 0), samples.reshape(-1, 3)[:, :2])
            coeffs += c.reshape(G, M, 9, 3).sum(1) / M
            rays += n
        return coeffs, back, rays

    def _densities(self, tri, w, dist):
        """The sphere rays' and the area samples' densities (per probe, all samples counted)
        of directions w (n, 3) that reach emitter triangles tri at distances dist."""
        cos_e = np.abs(np.einsum("ij,ij->i", self.scene.normal[tri], w))
        area = np.where(cos_e > 1e-9, self.M * self.emitters.area_pdf[tri] * dist * dist / np.maximum(cos_e, 1e-9),
                        np.inf)
        return np.full(len(tri), self.N / (4 * np.pi)), area

    def _ray_share(self, tri, w, dist):
        """(n,) the power heuristic's share of an emitter's light the sphere rays w that hit
        it at dist carry (0 on triangles that do not emit)."""
        if not len(self.emitters):
            return np.zeros(len(tri))
        rays, area = self._densities(tri, w, dist)
        share = rays ** 2 / (rays ** 2 + np.where(np.isfinite(area), area, 0.0) ** 2)
        return np.where(self.emitters.prob[tri] > 0, share, 0.0)

    def _emitters(self, xs, u):
        """Per sample, its emitter's radiance over the sample's solid-angle density, times
        the basis in its direction and its share of the power heuristic (n, 9, 3); and the
        shadow rays cast."""
        tri, p = self.emitters.sample(self.scene, u)
        dvec = p - xs
        dist = np.linalg.norm(dvec, axis=1)
        w = dvec / np.maximum(dist, 1e-30)[:, None]
        rays, area = self._densities(tri, w, dist)
        # (the sample's light over its density) x its share, over M samples: M / area x area^2 / (...)
        weight = np.where(np.isfinite(area), self.M * area / (rays ** 2 + np.where(np.isfinite(area), area, 0) ** 2),
                          0.0)
        live = np.flatnonzero(weight > 0)
        vis = self.caster.visible(xs[live], w[live], np.maximum(dist[live] * (1 - 1e-4) - self.caster.eps, 0))
        weight[live[~vis]] = 0.0
        value = self.emission[tri] * weight[:, None]
        return sh.basis(w)[:, :, None] * value[:, None, :], len(live)

    def _light(self, k, xs, towards, u):
        """Light object k's samples as deltas in their own directions: the light at normal
        incidence times the basis there (n, 9, 3); and the shadow rays cast."""
        light = self.scene.lights[k]
        val, tgt, dirs, dist = light.sample(xs, towards, u)
        cos = np.einsum("ij,ij->i", towards, dirs)
        e = np.where(cos > 1e-6, np.pi * val / np.maximum(cos, 1e-6), 0.0)
        live = np.flatnonzero(e > 0)
        reach = dist[live] - self.caster.eps if tgt is not None else np.full(len(live), np.inf)
        vis = self.caster.visible(xs[live], dirs[live], np.maximum(reach, 0))
        e[live[~vis]] = 0.0
        return sh.basis(dirs)[:, :, None] * (e[:, None] * self.scales[k])[:, None, :], len(live)
