"""The scene the core bakes: triangles as arrays, per-triangle materials, lights and a sky.

All input checking happens here, so the rest of the core can trust its arrays.
"""
from __future__ import annotations

import warnings
from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..common.topology import closed_solids
from .lights import LIGHT_TYPES, Light

if TYPE_CHECKING:
    from .textures import Texture


class BakeWarning(UserWarning):
    """Something was repaired or is probably not what the caller meant; the bake went on."""


class Scene:
    """vertices (V, 3), triangles (T, 3) int, albedo (T, 3) in [0, 1), emission (T, 3) radiance
    emitted from both sides; lights: core.PointLight, SpotLight, AreaLight, SunLight; sky a
    uniform world radiance (r, g, b) or one number; textures: core.Texture albedo maps that
    replace `albedo` on the triangles they cover;
    transparent (T,) bool: triangles light passes straight through (glass, to the diffuse
    light), left out of the bake like zero-area ones but counted apart;
    mirror (T,): the reflectance (0 to 1) of triangles that reflect like a perfect mirror
    (polished metal), 0 elsewhere; glass (T,): the index of refraction of triangles of clear
    glass, 0 elsewhere. Both take no light of their own (no patches): the bake's gather rays
    go on off and through them (core.common.specular), and they cast shadows. Glass that
    does not close a solid (a window pane, one sheet) passes light straight through, as
    transparent does;
    corner_normals (T, 3, 3): the shading normal at each triangle corner (smooth shading,
    custom split normals), which weights the light arriving at corners and texels as Cycles'
    shading does; None, or a corner normal on the back of its face, means the face normal."""

    def __init__(self, vertices: ArrayLike, triangles: ArrayLike, albedo: ArrayLike | None = None,
                 emission: ArrayLike | None = None, lights: Iterable[Light] = (), sky: ArrayLike | None = None,
                 textures: Iterable[Texture] = (), transparent: ArrayLike | None = None,
                 corner_normals: ArrayLike | None = None, mirror: ArrayLike | None = None,
                 glass: ArrayLike | None = None):
        self.warnings = []
        v = np.asarray(vertices, dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != 3:
            raise ValueError(f"vertices must have shape (V, 3), got {v.shape}")
        if not np.all(np.isfinite(v)):
            bad = np.flatnonzero(~np.all(np.isfinite(v), axis=1))
            raise ValueError(f"{len(bad)} vertices have NaN or infinite coordinates (first: vertex {bad[0]})")
        t = np.asarray(triangles)
        if t.size == 0:
            raise ValueError("the scene is empty: there are no triangles to bake")
        if t.ndim != 2 or t.shape[1] != 3:
            raise ValueError(f"triangles must have shape (T, 3), got {t.shape}")
        if not np.issubdtype(t.dtype, np.integer):
            if not np.all(np.equal(np.mod(t, 1), 0)):
                raise ValueError("triangles must hold integer vertex indices")
        t = t.astype(np.int64)
        if t.min() < 0 or t.max() >= len(v):
            bad = int(np.flatnonzero((t < 0).any(1) | (t >= len(v)).any(1))[0])
            raise ValueError(f"triangle {bad} indexes vertex {t[bad].tolist()}, outside 0..{len(v) - 1}")
        self.vertices, self.triangles = v, t
        T = len(t)
        self.albedo = self._per_triangle(albedo, T, "albedo", 0.8)
        if np.any(self.albedo < 0) or np.any(self.albedo >= 1):
            n = int(np.sum(np.any((self.albedo < 0) | (self.albedo >= 1), axis=1)))
            self._warn(f"{n} triangles have albedo outside [0, 1): clamped to [0, 0.999], "
                       "since an albedo of 1 or more never converges")
            self.albedo = np.clip(self.albedo, 0.0, 0.999)
        self.emission = self._per_triangle(emission, T, "emission", 0.0)
        if np.any(self.emission < 0):
            raise ValueError("emission must not be negative (it is a radiance)")
        self.lights = list(lights)
        for i, light in enumerate(self.lights):
            if not isinstance(light, LIGHT_TYPES):
                raise TypeError(f"lights[{i}] is a {type(light).__name__}, not a core light")
        sky = np.zeros(3) if sky is None else np.asarray(sky, dtype=np.float64).reshape(-1)
        if sky.size == 1:
            sky = np.repeat(sky, 3)
        if sky.shape != (3,) or not np.all(np.isfinite(sky)) or np.any(sky < 0):
            raise ValueError(f"sky must be a non-negative radiance (r, g, b), got {sky!r}")
        self.sky = sky
        from .textures import Texture
        self.textures = list(textures)
        for i, tex in enumerate(self.textures):
            if not isinstance(tex, Texture):
                raise TypeError(f"textures[{i}] is a {type(tex).__name__}, not a core.Texture")
            if len(tex.triangles) and (tex.triangles.min() < 0 or tex.triangles.max() >= T):
                raise ValueError(f"textures[{i}] names triangles outside 0..{T - 1}")

        p = v[t]
        cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        double_area = np.linalg.norm(cross, axis=1)
        lo, hi = p.reshape(-1, 3).min(0), p.reshape(-1, 3).max(0)
        self.extent = float(np.linalg.norm(hi - lo))
        # A triangle thinner than float32 can resolve at this scene's size is degenerate.
        self.valid = double_area > (1e-7 * max(self.extent, 1e-30)) ** 2
        if not self.valid.any():
            raise ValueError("every triangle has zero area: there is no surface to bake")
        see_through = np.zeros(T, bool) if transparent is None else np.asarray(transparent, bool).reshape(-1)
        if see_through.shape != (T,):
            raise ValueError(f"transparent must be one flag per triangle ({T}), got shape {see_through.shape}")
        reflectance = self._per_triangle_value(mirror, T, "mirror", 0.0, 1.0)
        ior = self._per_triangle_value(glass, T, "glass", 0.0, np.inf)
        if np.any((ior > 0) & (ior < 1)):
            raise ValueError("glass holds an index of refraction below 1: give 1 or more, or 0 for no glass")
        reflectance[see_through] = ior[see_through] = 0.0
        # one sheet of glass has no inside to refract into: light passes it straight through
        solid, outward = closed_solids(t, len(v), v, (ior > 0) & self.valid)
        see_through |= (ior > 0) & (~solid | (ior == 1.0))  # glass of index 1 bends nothing
        ior[see_through] = 0.0
        # (T,) whether a glass triangle's front faces out of its solid: a ray meeting that
        # side enters the glass
        self.glass_outward = outward & solid
        self.transparent_count = int(np.sum(see_through & self.valid))
        if self.transparent_count and not (self.valid & ~see_through).any():
            raise ValueError("every surface is transparent (glass): there is nothing for the light to land on")
        self.area = 0.5 * double_area * self.valid
        self.normal = np.zeros_like(cross)
        self.normal[self.valid] = cross[self.valid] / double_area[self.valid, None]
        self.degenerate_count = int(np.sum(~self.valid))
        self.shading_normal = self._shading_normals(corner_normals, T)
        # mirrors and glass: in the ray caster's BVH, but no patches of their own
        self.specular = ((reflectance > 0) | (ior > 0)) & self.valid
        self.mirror = np.where(self.specular, reflectance, 0.0)
        self.glass = np.where(self.specular, ior, 0.0)
        self.specular_count = int(self.specular.sum())
        self.valid &= ~see_through & ~self.specular
        if not self.valid.any():
            raise ValueError("every surface is a mirror or glass: there is nothing for the light to land on")
        self.area = self.area * self.valid
        if not self.has_light():
            self._warn("the scene has no light (no lights, no emission, black sky): the result is black")

    def _shading_normals(self, n, T):
        """(T, 3, 3) unit shading normals, or None where every one is its face's normal."""
        if n is None:
            return None
        n = np.asarray(n, dtype=np.float64)
        if n.shape != (T, 3, 3):
            raise ValueError(f"corner_normals must have shape (T, 3, 3) = ({T}, 3, 3), got {n.shape}")
        if not np.all(np.isfinite(n)):
            raise ValueError("corner_normals hold NaN or infinite values")
        length = np.linalg.norm(n, axis=2, keepdims=True)
        n = n / np.maximum(length, 1e-30)
        face = np.broadcast_to(self.normal[:, None, :], n.shape)
        # a zero normal, or one on the back of its face (a mesh whose custom normals disagree
        # with its winding), says nothing about the surface this side shades
        bad = (length[..., 0] < 1e-12) | (np.einsum("tkc,tkc->tk", n, face) <= 1e-6)
        n = np.where(bad[..., None], face, n)
        if np.allclose(np.einsum("tkc,tkc->tk", n, face), 1.0, atol=1e-9):
            return None
        return n

    def shading_at(self, tri: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(n, 3) unit shading normals at barycentric (u, v) on triangles tri (n,): the corner
        normals interpolated as Blender does, or the face normals of a flat-shaded scene."""
        if self.shading_normal is None:
            return self.normal[tri]
        c = self.shading_normal[tri]
        n = c[:, 0] + u[:, None] * (c[:, 1] - c[:, 0]) + v[:, None] * (c[:, 2] - c[:, 0])
        length = np.linalg.norm(n, axis=1, keepdims=True)
        return np.where(length > 1e-12, n / np.maximum(length, 1e-30), self.normal[tri])

    def _per_triangle(self, a, T, name, default):
        if a is None:
            return np.full((T, 3), default, dtype=np.float64)
        a = np.asarray(a, dtype=np.float64)
        if a.ndim == 1 and a.shape[0] == 3:
            a = np.broadcast_to(a, (T, 3))
        if a.shape != (T, 3):
            raise ValueError(f"{name} must have shape (T, 3) = ({T}, 3), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} holds NaN or infinite values")
        return np.array(a)

    def _per_triangle_value(self, a, T, name, lo, hi):
        if a is None:
            return np.zeros(T)
        a = np.asarray(a, dtype=np.float64).reshape(-1)
        if a.size == 1:
            a = np.repeat(a, T)
        if a.shape != (T,) or not np.all(np.isfinite(a)) or np.any(a < lo) or np.any(a > hi):
            raise ValueError(f"{name} must be one value per triangle ({T}), each from {lo:g} to {hi:g}")
        return np.array(a)

    @property
    def occluders(self) -> np.ndarray:
        """(T,) bool: the triangles rays can meet, the patches' and the mirrors' and glass's."""
        return self.valid | self.specular

    def _warn(self, message):
        self.warnings.append(message)
        warnings.warn(message, BakeWarning, stacklevel=3)

    def has_light(self) -> bool:
        lit = any(np.any(light.scale > 0) for light in self.lights)
        return bool(lit or np.any(self.emission[self.valid] > 0) or np.any(self.sky > 0))

    @property
    def total_area(self) -> float:
        return float(self.area.sum())
