"""What the preview needs to shade a hit: each triangle's optical parameters (a Principled
BSDF reduced to diffuse, mirror and glass) and the diffuse light a bake left on it."""
from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike

from ..probes.lookup import probe_irradiance
from ..radiosity.bake import BakeResult
from ..scene.scene import Scene
from ..scene.textures import point_albedo


def _per_triangle(x, T, default, width=None):
    if x is None:
        shape = (T,) if width is None else (T, width)
        return np.full(shape, default, np.float64)
    x = np.asarray(x, np.float64)
    if width is not None and x.shape == (width,):
        x = np.broadcast_to(x, (T, width))
    elif width is None and x.ndim == 0:
        x = np.full(T, float(x))
    want = (T,) if width is None else (T, width)
    if x.shape != want or not np.all(np.isfinite(x)):
        raise ValueError(f"surface parameters must be finite with shape {want}, got {x.shape}")
    return np.array(x)


class Surfaces:
    """Per triangle (T,): base colour (T, 3) (a metal's reflectance, glass's tint), metallic,
    roughness, transmission in [0, 1], ior, specular (Blender's Specular IOR Level: 0.5 is
    the IOR's own reflectance); shading_normals (T, 3, 3) per corner, or None for flat."""
    base: np.ndarray
    metallic: np.ndarray
    roughness: np.ndarray
    transmission: np.ndarray
    ior: np.ndarray
    specular: np.ndarray
    shading_normals: np.ndarray | None

    def __init__(self, n_triangles: int, base: ArrayLike | None = None, metallic: ArrayLike | None = None,
                 roughness: ArrayLike | None = None, transmission: ArrayLike | None = None,
                 ior: ArrayLike | None = None, specular: ArrayLike | None = None,
                 shading_normals: ArrayLike | None = None) -> None:
        T = int(n_triangles)
        self.base = np.clip(_per_triangle(base, T, 0.8, 3), 0.0, 1.0)
        self.metallic = np.clip(_per_triangle(metallic, T, 0.0), 0.0, 1.0)
        self.roughness = np.clip(_per_triangle(roughness, T, 0.5), 0.0, 1.0)
        self.transmission = np.clip(_per_triangle(transmission, T, 0.0), 0.0, 1.0)
        self.ior = np.maximum(_per_triangle(ior, T, 1.5), 1.0 + 1e-6)
        self.specular = np.clip(_per_triangle(specular, T, 0.5), 0.0, 1.0)
        if shading_normals is not None:
            sn = np.asarray(shading_normals, np.float64)
            if sn.shape != (T, 3, 3) or not np.all(np.isfinite(sn)):
                raise ValueError(f"shading normals must be finite with shape ({T}, 3, 3)")
            shading_normals = sn
        self.shading_normals = shading_normals

    @classmethod
    def diffuse(cls, n_triangles: int) -> Surfaces:
        """Diffuse everywhere: fully rough, no specular layer, the default base colour."""
        return cls(n_triangles, roughness=1.0, specular=0.0)


class BakedLight:
    """The diffuse light left on the scene by a bake, to be looked up at hit points.

    corners (T, 3, 3) front-side values at each triangle corner, back (T, 3) back-side
    values per triangle; irradiance (T,) bool: True where the values are incident light E/pi
    (outgoing = emission + albedo x value), False where they are outgoing radiance. lightmaps:
    a list of (image (H, W, 3) linear, row 0 at the bottom, triangles (k,), uv (k, 3, 2),
    is_irradiance) that replace the corner values on the front of those triangles.
    indirect (T, 3, 3): the indirect part of the front irradiance at each corner, which the
    preview's sharp shadows add to the direct light they sample per pixel; light_scale the
    bake's factor per light (L,), or None for 1 each. probes: (positions (N, 3), radiance
    coefficients (N, 9, 3), inside (N,)) of baked light probes and probe_lit (T,) the
    triangles they light instead (moving objects, left out of the bake), their light the
    nearest probes' irradiance at the hit's shading normal (core.probes.lookup)."""
    corners: np.ndarray
    back: np.ndarray
    irradiance: np.ndarray
    indirect: np.ndarray | None
    light_scale: ArrayLike | None
    lightmap_of: np.ndarray  # (T,) the lightmap of each triangle's front, or -1
    lightmaps: list[tuple[np.ndarray, np.ndarray, bool]]  # image, uv (T, 3, 2), is_irradiance

    def __init__(self, corners: ArrayLike, back: ArrayLike | None = None, irradiance: ArrayLike = False,
                 lightmaps: Iterable[tuple[ArrayLike, ArrayLike, ArrayLike, bool]] = (),
                 indirect: ArrayLike | None = None, light_scale: ArrayLike | None = None,
                 probes: tuple | None = None, probe_lit: ArrayLike | None = None) -> None:
        corners = np.asarray(corners, np.float64)
        if corners.ndim != 3 or corners.shape[1:] != (3, 3):
            raise ValueError(f"corner values must have shape (T, 3, 3), got {corners.shape}")
        T = len(corners)
        self.corners = corners
        self.back = np.zeros((T, 3)) if back is None else np.asarray(back, np.float64)
        self.irradiance = np.broadcast_to(np.asarray(irradiance, bool), (T,)).copy()
        self.indirect = None if indirect is None else np.asarray(indirect, np.float64)
        self.light_scale = light_scale
        self.probes = probes
        self.probe_lit = np.zeros(T, bool) if probe_lit is None or probes is None else np.asarray(probe_lit, bool)
        self.lightmap_of = np.full(T, -1, np.int64)
        self.lightmaps = []
        for k, (image, tris, uv, is_irr) in enumerate(lightmaps):
            image = np.asarray(image, np.float32)
            tris = np.asarray(tris, np.int64)
            full_uv = np.zeros((T, 3, 2))
            full_uv[tris] = uv
            self.lightmap_of[tris] = k
            self.lightmaps.append((image, full_uv, bool(is_irr)))

    @classmethod
    def from_result(cls, result: BakeResult, probes: tuple | None = None,
                    probe_lit: ArrayLike | None = None) -> BakedLight:
        """The light of a core.bake result: radiance at the corners, and its indirect part;
        probes and probe_lit as the constructor takes them."""
        return cls(result.corner_radiance, result.triangle_radiance_back, False,
                   indirect=result.corner_indirect, light_scale=result.light_scale, probes=probes,
                   probe_lit=probe_lit)

    def albedo_at(self, scene: Scene, tri: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(n, 3) albedo at hits, textures applied."""
        a = point_albedo(scene, tri, np.stack([u, v], 1))
        return scene.albedo[tri] if a is None else a.astype(np.float64)

    def outgoing(self, scene: Scene, tri: np.ndarray, u: np.ndarray, v: np.ndarray,
                 front: np.ndarray) -> np.ndarray:
        """Diffuse outgoing radiance (n, 3) at hits (triangle, barycentric u, v; front side?)."""
        w = np.stack([1 - u - v, u, v], 1)
        val = np.where(front[:, None], np.einsum("nk,nkc->nc", w, self.corners[tri]), self.back[tri])
        for k, (image, uv, _) in enumerate(self.lightmaps):
            sel = np.flatnonzero(front & (self.lightmap_of[tri] == k))
            if len(sel):
                st = np.einsum("nk,nkc->nc", w[sel], uv[tri[sel]])
                val[sel] = bilinear(image, st)
        irr = self.irradiance[tri].copy()
        for k, (_, _, is_irr) in enumerate(self.lightmaps):
            irr[front & (self.lightmap_of[tri] == k)] = is_irr
        lit = np.flatnonzero(self.probe_lit[tri])
        if len(lit):
            t = tri[lit]
            corners = scene.vertices[scene.triangles[t]]
            x = np.einsum("nk,nkc->nc", w[lit], corners)
            n = scene.shading_at(t, u[lit], v[lit]) * np.where(front[lit], 1.0, -1.0)[:, None]
            val[lit] = probe_irradiance(*self.probes, x, n) / np.pi
            irr[lit] = True
        out = val
        if irr.any():
            i = np.flatnonzero(irr)
            out[i] = scene.emission[tri[i]] + self.albedo_at(scene, tri[i], u[i], v[i]) * val[i]
        return out

    def indirect_at(self, tri: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(n, 3) indirect part of the front irradiance at hits, interpolated from the corners."""
        w = np.stack([1 - u - v, u, v], 1)
        return np.einsum("nk,nkc->nc", w, self.indirect[tri])


def bilinear(image, st):
    """Bilinear lookup of image (H, W, C) at texture coordinates st (n, 2), texel centres at
    (i + 0.5) / W, clamped at the borders."""
    H, W = image.shape[:2]
    x = np.clip(st[:, 0] * W - 0.5, 0, W - 1)
    y = np.clip(st[:, 1] * H - 0.5, 0, H - 1)
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    x1, y1 = np.minimum(x0 + 1, W - 1), np.minimum(y0 + 1, H - 1)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    return ((image[y0, x0] * (1 - fx) + image[y0, x1] * fx) * (1 - fy)
            + (image[y1, x0] * (1 - fx) + image[y1, x1] * fx) * fy).astype(np.float64)
