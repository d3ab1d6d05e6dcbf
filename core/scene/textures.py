"""Albedo textures: an image (linear RGB) mapped onto triangles through per-corner UVs.

Patches take the texture's mean over their area, corners the texture at the corner itself,
so a textured floor made of two triangles still gets its pattern at the patches' resolution."""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


class Texture:
    """image (H, W, 3) albedo, row 0 at the bottom (as Blender stores pixels); triangles (k,)
    the triangles it covers; uv (k, 3, 2) their corners' texture coordinates. Sampled
    bilinearly with repeat, like Blender's Image Texture node (Linear, Repeat). With srgb the
    image holds 8-bit sRGB-encoded values: Cycles filters those before decoding, and so
    does this (between a dark and a light texel the two orders differ by a third)."""

    def __init__(self, image: ArrayLike, triangles: ArrayLike, uv: ArrayLike, srgb: bool = False):
        img = np.asarray(image, np.float64)
        if img.ndim != 3 or img.shape[2] < 3 or img.shape[0] < 1 or img.shape[1] < 1:
            raise ValueError(f"a texture image must have shape (H, W, 3), got {img.shape}")
        if not np.all(np.isfinite(img[..., :3])):
            raise ValueError("a texture image holds NaN or infinite values")
        self.srgb = bool(srgb)
        self.image = np.clip(img[..., :3], 0.0, 1.0 if self.srgb else 0.999)
        self.triangles = np.asarray(triangles, np.int64).reshape(-1)
        self.uv = np.asarray(uv, np.float64).reshape(len(self.triangles), 3, 2)
        if not np.all(np.isfinite(self.uv)):
            raise ValueError("texture coordinates hold NaN or infinite values")

    def sample(self, uv: np.ndarray) -> np.ndarray:
        """(n, 3) albedo at texture coordinates uv (n, 2)."""
        H, W = self.image.shape[:2]
        x = uv[:, 0] * W - 0.5
        y = uv[:, 1] * H - 0.5
        x0, y0 = np.floor(x), np.floor(y)
        fx, fy = (x - x0)[:, None], (y - y0)[:, None]
        x0, y0 = x0.astype(np.int64) % W, y0.astype(np.int64) % H
        x1, y1 = (x0 + 1) % W, (y0 + 1) % H
        im = self.image
        c = ((1 - fx) * (1 - fy) * im[y0, x0] + fx * (1 - fy) * im[y0, x1]
             + (1 - fx) * fy * im[y1, x0] + fx * fy * im[y1, x1])
        if self.srgb:
            c = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
        return np.minimum(c, 0.999)

    def at(self, local: np.ndarray, bary_uv: np.ndarray) -> np.ndarray:
        """Texture at barycentric (u, v) points of this texture's local triangles `local`."""
        c = self.uv[local]
        w0 = 1 - bary_uv[:, 0] - bary_uv[:, 1]
        uv = w0[:, None] * c[:, 0] + bary_uv[:, :1] * c[:, 1] + bary_uv[:, 1:2] * c[:, 2]
        return self.sample(uv)


# 16 points evenly spread over a triangle (barycentric a, b of its second and third corner)
_PATCH_POINTS = [((i + 1 / 3) / 4, (j + 1 / 3) / 4) for i in range(4) for j in range(4 - i)] + \
                [((i + 2 / 3) / 4, (j + 2 / 3) / 4) for i in range(3) for j in range(3 - i)]


def patch_and_corner_albedo(scene, patches):
    """(P, 3) float32 albedo per patch and (T, 3, 3) per triangle corner, textures applied
    (the corners' a read-only view of the triangles' albedo when the scene has no textures)."""
    pa = scene.albedo[patches.tri].astype(np.float32)
    ca = corner_albedo(scene.albedo)
    if scene.textures:
        ca = ca.copy()
    for tex in scene.textures:
        local = np.full(len(scene.triangles), -1, np.int64)
        local[tex.triangles] = np.arange(len(tex.triangles))
        sel = np.flatnonzero(local[patches.tri] >= 0)
        if len(sel):
            # a patch's albedo is the texture's mean over it (a patch can straddle texels of
            # different colours), from a fixed lattice of points inside it
            acc = np.zeros((len(sel), 3))
            for a, b in _PATCH_POINTS:
                c = patches.uv[sel]
                p_uv = c[:, 0] + a * (c[:, 1] - c[:, 0]) + b * (c[:, 2] - c[:, 0])
                acc += tex.at(local[patches.tri[sel]], p_uv)
            pa[sel] = acc / len(_PATCH_POINTS)
        corners_uv = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
        for k in range(3):
            n = len(tex.triangles)
            ca[tex.triangles, k] = tex.at(np.arange(n), np.repeat(corners_uv[k:k + 1], n, 0))
    return pa, ca


def corner_albedo(albedo):
    """(T, 3, 3) each triangle's albedo (T, 3) at its three corners: a read-only view,
    since a million triangles' copy is 72 MB."""
    return np.broadcast_to(albedo[:, None, :], (len(albedo), 3, 3))


def point_albedo(scene, tri, bary_uv):
    """(n, 3) float32 albedo at points (triangle tri, barycentric u, v of its second and third
    corner), textures applied; None when the scene has no textures (the triangle's albedo,
    as its patches', is then the whole story)."""
    if not scene.textures:
        return None
    out = scene.albedo[tri].astype(np.float32)
    for tex in scene.textures:
        local = np.full(len(scene.triangles), -1, np.int64)
        local[tex.triangles] = np.arange(len(tex.triangles))
        sel = np.flatnonzero(local[tri] >= 0)
        if len(sel):
            out[sel] = tex.at(local[tri[sel]], bary_uv[sel])
    return out
