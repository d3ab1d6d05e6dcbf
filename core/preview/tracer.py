"""The ray-traced preview (Whitted): a ray through every pixel, the nearest hit through
Embree, and from there mirror and refraction rays; the diffuse light at each hit is the
radiosity solution's, looked up, not traced, so the picture is free of noise.

With sharp shadows the direct light at each primary hit is sampled again with shadow rays,
the same pattern of light samples for every pixel (a flat wall stays flat, a penumbra is
a smooth ramp), and only the indirect part comes from the bake.

A render splits into tiles of rows (run_chunks' unit of work, progress and cancel); a
_Tracer holds what every tile reads (scene, camera, surfaces, bake, light pattern) and
traces one tile: the camera's rays (_Tracer.camera_rays), at each bounce their hits
(surface), how the hit's material splits the light (lobes), the diffuse light there
(shade, with sharp shadows direct), and the reflected and refracted rays (spawn).
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..common.emitters import Emitters
from ..common.parallel import machine_threads, run_chunks
from ..common.progress import Tracker
from ..common.rays import RayCaster
from ..common.sequences import ShiftedLattice
from ..radiosity.direct import DirectLight
from ..radiosity.solve import light_scales, spmv
from ..scene.scene import Scene
from .camera import Camera
from .optics import fresnel_dielectric, reflect, refract, schlick
from .surfaces import BakedLight, Surfaces

# surfaces smoother than this reflect as a mirror (rougher dielectrics are diffuse only)
MIRROR_ROUGHNESS = 0.2
# a ray carrying less than this of its pixel's light is not followed
MIN_THROUGHPUT = 1e-3
TILE_RAYS = 1 << 16  # primary rays per tile: a tile is the unit of progress and of cancel


@dataclass(frozen=True)
class PreviewSettings:
    samples: int = 4  # per pixel, stratified
    max_depth: int = 8  # reflections and refractions after the primary hit
    sharp_shadows: bool = False
    light_samples: int = 16  # per primary hit, with sharp shadows
    threads: int = field(default_factory=machine_threads)

    def __post_init__(self) -> None:
        if self.samples < 1 or self.max_depth < 0 or self.light_samples < 1:
            raise ValueError("samples and light samples must be at least 1 and the depth at least 0")


class Preview:
    """combined, diffuse, specular (h, w, 3) float32 linear, row 0 at the bottom, for the
    pixels of `region` (x0, y0, x1, y1) of the camera's image; stats dict (rays, seconds,
    rays_per_second, samples, pixels, sharp_shadows)."""
    combined: np.ndarray
    diffuse: np.ndarray
    specular: np.ndarray
    region: tuple[int, int, int, int]
    stats: dict


_R2 = np.array([0.7548776662466927, 0.5698402909980532])  # the plastic number's lattice steps


def _stratified(samples, pixel, seed):
    """(n, samples, 2) points in the unit pixel for pixels `pixel` (n,) (their index in the
    whole image): one per cell of a grid, each cell's point shifted by the pixel's own offset
    on an R2 lattice, so a pixel gets the same samples whatever region or tile it is drawn in."""
    nx = int(np.ceil(np.sqrt(samples)))
    ny = int(np.ceil(samples / nx))
    k = np.arange(samples)
    cell = np.stack([k % nx, (k // nx) % ny], 1).astype(np.float64)
    shift = ((pixel[:, None].astype(np.float64) + 1 + 7919 * seed) * _R2) % 1.0
    jitter = (shift[:, None, :] + k[None, :, None] * _R2[::-1]) % 1.0
    return (cell[None] + jitter) / np.array([nx, ny], np.float64)


def render(scene: Scene, camera: Camera, surfaces: Surfaces, light: BakedLight,
           settings: PreviewSettings | None = None, region: tuple[int, int, int, int] | None = None,
           seed: int = 0, progress: Callable[[float, str], object] | None = None,
           cancel: Callable[[], bool] | None = None, caster: RayCaster | None = None) -> Preview:
    """Render the scene (core.Scene) from camera (core.Camera) with surfaces (core.Surfaces)
    and the baked diffuse light (core.BakedLight); region (x0, y0, x1, y1) a part of the
    camera's image; progress(fraction, stage) and cancel() as for core.bake; caster: a
    core.common.rays.RayCaster of the scene already built, to build its BVH once."""
    t0 = time.perf_counter()
    settings = settings or PreviewSettings()
    x0, y0, x1, y1 = region or (0, 0, camera.width, camera.height)
    if not (0 <= x0 < x1 <= camera.width and 0 <= y0 < y1 <= camera.height):
        raise ValueError(f"region {(x0, y0, x1, y1)} is not inside the {camera.width} x {camera.height} image")
    if settings.sharp_shadows and light.indirect is None:
        raise ValueError("sharp shadows need the bake's indirect light apart from its direct light")
    w, h = x1 - x0, y1 - y0
    tracker = Tracker(progress, cancel, (("preview", 1),))
    tracker.update("preview", 0.0, force=True)
    tracer = _Tracer(scene, camera, surfaces, light, settings, (x0, y0), w, seed, caster or RayCaster(scene))
    rows_per_tile = max(1, TILE_RAYS // max(1, w * settings.samples))
    tiles = [(r, min(r + rows_per_tile, h)) for r in range(0, h, rows_per_tile)]
    results = run_chunks(tiles, tracer.tile, settings.threads, tracker, "preview",
                         weight_of=lambda rows: rows[1] - rows[0])
    out = Preview()
    out.combined, out.diffuse, out.specular = (np.zeros((h, w, 3), np.float32) for _ in range(3))
    rays = 0
    for (r0, r1), (comb, diff, spec, n) in zip(tiles, results):
        out.combined[r0:r1] = comb.reshape(r1 - r0, w, 3)
        out.diffuse[r0:r1] = diff.reshape(r1 - r0, w, 3)
        out.specular[r0:r1] = spec.reshape(r1 - r0, w, 3)
        rays += n
    seconds = time.perf_counter() - t0
    out.region = (x0, y0, x1, y1)
    out.stats = dict(rays=int(rays), seconds=seconds, rays_per_second=rays / max(seconds, 1e-9),
                     samples=settings.samples, pixels=w * h, sharp_shadows=settings.sharp_shadows)
    tracker.update("preview", 1.0, force=True)
    return out


@dataclass
class _Rays:
    """Rays in flight in a tile: origins o and unit directions d (n, 3), each one's reach
    far (n,), throughput thr (n, 3) (the share of its pixel's light it carries), who (n,) its
    pixel within the tile and aa (n,) which of that pixel's anti-aliasing samples it serves."""
    o: np.ndarray
    d: np.ndarray
    far: np.ndarray
    thr: np.ndarray
    who: np.ndarray
    aa: np.ndarray


@dataclass
class _Hits:
    """The surface where rays landed: triangle t (n,), barycentric u, v (n,) float64, the
    ray's direction d and the point p (n, 3), front (n,) whether the front side was hit, the
    geometric normal n_g and the shading normal n_s (n, 3), both towards the ray's side, and
    cos_i (n,) = -d . n_s."""
    t: np.ndarray
    u: np.ndarray
    v: np.ndarray
    d: np.ndarray
    p: np.ndarray
    front: np.ndarray
    n_g: np.ndarray
    n_s: np.ndarray
    cos_i: np.ndarray


@dataclass
class _Lobes:
    """How the light at hits splits (a Principled BSDF reduced to three lobes), each weight
    (n, 3) with Fresnel applied: diffuse, mirror reflection and refraction; eta (n,) the
    ratio of indices n_from / n_to across the surface."""
    diffuse: np.ndarray
    reflect: np.ndarray
    refract: np.ndarray
    eta: np.ndarray


class _Tracer:
    """One render's context, shared by the tiles on every thread: the scene, its BVH, the
    camera, the surfaces, the bake, and the fixed pattern of light samples that sharp
    shadows use at every pixel (its table of lattice points grows on first use, in the
    tiles). x0, y0 the region's bottom-left pixel in the image, w the region's width."""

    def __init__(self, scene, camera, surfaces, light, settings, origin, w, seed, caster):
        self.scene, self.camera, self.surfaces, self.light = scene, camera, surfaces, light
        self.settings, self.seed, self.caster = settings, seed, caster
        self.x0, self.y0 = origin
        self.w = w
        self.eps = caster.eps
        emitters = Emitters(scene) if settings.sharp_shadows else None
        self.scales = light_scales(scene, light.light_scale if light.light_scale is not None
                                   else np.ones(len(scene.lights)))
        # one pattern of light samples for all pixels: the same estimator everywhere, no noise
        self.pattern = ShiftedLattice(1, 5, np.random.default_rng(seed + 0x5EED))
        self.lighting = DirectLight(scene, caster, emitters, 1, Tracker())
        self.sky = np.asarray(scene.sky, np.float64)

    def tile(self, rows):
        """Rows r0..r1-1 of the region: the combined, diffuse and specular passes, each
        ((r1 - r0) * w, 3) float64, and the rays cast."""
        r0, r1 = rows
        n_local = (r1 - r0) * self.w
        comb, diff, spec = (np.zeros((n_local, 3)) for _ in range(3))
        rays = self.camera_rays(r0, r1)
        count = 0
        for depth in range(self.settings.max_depth + 1):
            if not len(rays.who):
                break
            tri, hu, hv, dist, facing = self.caster.intersect(rays.o, rays.d, facing=True, far=rays.far)
            count += len(tri)
            miss = np.flatnonzero(tri < 0)
            if len(miss) and self.sky.any():
                add = rays.thr[miss] * self.sky
                _accumulate(comb, rays.who[miss], add)
                if depth:
                    _accumulate(spec, rays.who[miss], add)
            hit = np.flatnonzero(tri >= 0)
            if not len(hit):
                break
            hits = self.surface(rays, tri, hit, hu, hv, dist, facing)
            lobes = self.lobes(hits)
            thr, who, aa = rays.thr[hit], rays.who[hit], rays.aa[hit]
            L, shadow_rays = self.shade(hits, lobes, aa)
            count += shadow_rays
            add = thr * L
            _accumulate(comb, who, add)
            _accumulate(spec if depth else diff, who, add)
            if depth == self.settings.max_depth:
                break
            rays = self.spawn(hits, lobes, thr, who, aa)
        return comb, diff, spec, count

    def camera_rays(self, r0, r1):
        """The primary rays of rows r0..r1-1, settings.samples per pixel, laid out (pixel,
        sample), starting at the near clipping distance."""
        w, S = self.w, self.settings.samples
        ys, xs = np.mgrid[r0:r1, 0:w]
        pix = (ys * w + xs).reshape(-1)
        sub = _stratified(S, ((ys + self.y0) * self.camera.width + xs + self.x0).reshape(-1), self.seed)
        px = (xs.reshape(-1, 1) + self.x0 + sub[..., 0]).reshape(-1)
        py = (ys.reshape(-1, 1) + self.y0 + sub[..., 1]).reshape(-1)
        o, d, near, far = self.camera.rays(px, py)
        o = o + d * near[:, None]
        far = far - near
        who = np.repeat(pix - r0 * w, S)
        aa = np.tile(np.arange(S), len(pix))
        thr = np.full((len(who), 3), 1.0 / S)
        return _Rays(o, d, far, thr, who, aa)

    def surface(self, rays, tri, hit, hu, hv, dist, facing):
        """_Hits of the rays `hit` (indices into rays) from the intersection's fields for all
        of them: triangle tri, barycentric hu, hv, distance dist, facing (its sign the side)."""
        t = tri[hit]
        u, v = hu[hit].astype(np.float64), hv[hit].astype(np.float64)
        d = rays.d[hit]
        p = rays.o[hit] + d * dist[hit, None].astype(np.float64)
        front = facing[hit] < 0
        side = np.where(front, 1.0, -1.0)[:, None]
        n_g = self.scene.normal[t] * side  # towards the ray's side
        shading_normals = self.surfaces.shading_normals
        if shading_normals is not None:
            wts = np.stack([1 - u - v, u, v], 1)
            n_s = np.einsum("nk,nkc->nc", wts, shading_normals[t])
            n_s /= np.maximum(np.linalg.norm(n_s, axis=1, keepdims=True), 1e-30)
            n_s *= side
            # an interpolated normal that faces away from the ray would shade the hidden side
            away = np.einsum("ij,ij->i", d, n_s) >= 0
            n_s[away] = n_g[away]
        else:
            n_s = n_g
        cos_i = -np.einsum("ij,ij->i", d, n_s)
        return _Hits(t, u, v, d, p, front, n_g, n_s, cos_i)

    def lobes(self, hits):
        """The diffuse, mirror and refraction weights at hits: metals reflect their base
        colour (Schlick), opaque dielectrics reflect by Schlick's Fresnel when smooth and are
        diffuse for the rest, glass reflects and refracts by the dielectric Fresnel."""
        s, t, cos_i = self.surfaces, hits.t, hits.cos_i
        m = s.metallic[t]
        tr_w = (1 - m) * s.transmission[t]
        opaque = (1 - m) * (1 - s.transmission[t])
        base = s.base[t]
        smooth = s.roughness[t] < MIRROR_ROUGHNESS
        ior = s.ior[t]
        f0 = (((ior - 1) / (ior + 1)) ** 2 * 2 * s.specular[t])[:, None]
        f_spec = np.where(smooth[:, None], np.minimum(schlick(np.repeat(f0, 3, 1), cos_i), 1.0), 0.0)
        eta = np.where(hits.front, 1.0 / ior, ior)
        f_glass = fresnel_dielectric(cos_i, eta)
        w_diffuse = opaque[:, None] * (1 - f_spec)
        w_reflect = (m[:, None] * schlick(base, cos_i) + opaque[:, None] * f_spec
                     + (tr_w * f_glass)[:, None])
        w_refract = (tr_w * (1 - f_glass))[:, None] * base
        return _Lobes(w_diffuse, w_reflect, w_refract, eta)

    def shade(self, hits, lobes, aa):
        """The light (n, 3) that leaves hits towards the ray apart from their mirror and
        refraction lobes: emission plus the diffuse lobe's share of the bake's light, or with
        sharp shadows of the direct light sampled here plus the bake's indirect part; and
        the shadow rays cast. aa (n,): the anti-aliasing sample each hit's ray serves."""
        scene, light = self.scene, self.light
        t, u, v = hits.t, hits.u, hits.v
        L = light.outgoing(scene, t, u, v, hits.front)
        emission = scene.emission[t]
        w_diffuse = lobes.diffuse
        L_diffuse = emission + w_diffuse * (L - emission)
        rays = 0
        if self.settings.sharp_shadows:
            need = np.flatnonzero(hits.front & (w_diffuse.max(1) > 0) & (scene.albedo[t].max(1) > 0)
                                  & ~light.probe_lit[t])
            if len(need):
                n_g = hits.n_g[need]
                D, rays = self.direct(hits.p[need] + self.eps * n_g, n_g, aa[need])
                H = D + light.indirect_at(t[need], u[need], v[need])
                albedo = light.albedo_at(scene, t[need], u[need], v[need])
                L_diffuse[need] = emission[need] + w_diffuse[need] * albedo * H
        return L_diffuse, rays

    def direct(self, p, n_g, aa):
        """Direct E/pi (n, 3) at points p (n, 3) with unit normals n_g (n, 3), from the fixed
        light pattern, and the rays cast: a pixel's anti-aliasing sample aa takes the
        pattern's samples aa * M .. aa * M + M - 1, so a pixel integrates samples x M distinct
        light samples, and every pixel the same."""
        m = len(p)
        M = self.settings.light_samples

        def points(g, k):
            return p[g], n_g[g], self.pattern(np.zeros(len(g), np.int64), k + M * aa[g])

        lights, (er, et, ew), rays, _, _ = self.lighting.sample(np.arange(m), m, M, points, "preview",
                                                             gather_rays=np.zeros(m))
        return lights.T @ self.scales + spmv(er, et, ew, self.scene.emission, m), rays

    def spawn(self, hits, lobes, thr, who, aa):
        """The next bounce's rays from hits: a mirror ray (about the shading normal, or the
        geometric one where that would go below the surface) and a refracted ray (none on
        total internal reflection or where it would not cross the surface), each carrying
        thr (n, 3) times its lobe's weight, and only those above MIN_THROUGHPUT."""
        d, n_s, n_g = hits.d, hits.n_s, hits.n_g
        r_dir = reflect(d, n_s)
        bad = np.einsum("ij,ij->i", r_dir, n_g) <= 0
        r_dir[bad] = reflect(d[bad], n_g[bad])
        t_dir, tir = refract(d, n_s, lobes.eta)
        through = ~tir & (np.einsum("ij,ij->i", t_dir, n_g) < 0)
        thr_r = thr * lobes.reflect
        thr_t = thr * lobes.refract * through[:, None]
        keep_r = np.flatnonzero(thr_r.max(1) > MIN_THROUGHPUT)
        keep_t = np.flatnonzero(thr_t.max(1) > MIN_THROUGHPUT)
        p, eps = hits.p, self.eps
        o = np.concatenate([p[keep_r] + eps * n_g[keep_r], p[keep_t] - eps * n_g[keep_t]])
        d = np.concatenate([r_dir[keep_r], t_dir[keep_t]])
        thr = np.concatenate([thr_r[keep_r], thr_t[keep_t]])
        who = np.concatenate([who[keep_r], who[keep_t]])
        aa = np.concatenate([aa[keep_r], aa[keep_t]])
        return _Rays(o, d, np.full(len(who), np.inf), thr, who, aa)


def enclosure(scene, point, rays=64, threshold=0.75, caster=None):
    """The fraction of rays from point that meet the inner faces of closed meshes, when it is
    above threshold (the point is inside a solid), else None."""
    from ..common.topology import interior_backs
    k = np.arange(rays) + 0.5
    z = 1 - 2 * k / rays
    phi = np.pi * (1 + 5 ** 0.5) * k
    r = np.sqrt(1 - z * z)
    d = np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)  # a Fibonacci sphere
    origins = np.repeat(np.asarray(point, np.float64)[None], rays, 0)
    tri, _, _, _, facing = (caster or RayCaster(scene)).intersect(origins, d, facing=True)
    inner = (tri >= 0) & (facing > 0) & interior_backs(scene)[np.maximum(tri, 0)]
    share = float(inner.mean())
    return share if share >= threshold else None


def _accumulate(image, who, values):
    for c in range(3):
        image[:, c] += np.bincount(who, weights=values[:, c], minlength=len(image))
