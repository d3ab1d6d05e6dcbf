"""Directional lightmaps: how a texel's light changes as its shading normal tilts.

A texel's incident light E/pi at a shading normal n' near its normal n is

    E(n') / pi = L0 (n . n') + L1 . n'                                   (*)

per colour channel, with L0 = E(n) / pi (the plain lightmap) and L1 the part of the light
vector V = int L(w) w dw along the surface, over pi: L1 = (V - (V . n) n) / pi, a world-space
vector perpendicular to n. (*) is exact for any n' as long as no light arrives from between
the two planes n and n' leave open (it is the light vector's projection, V . n' / pi), and to
first order in the tilt always. L0 and L1 are one RGB term plus an RGB vector, as an L1
spherical-harmonic lightmap stores them; at n' = n, (*) is the plain lightmap.

Both come from the rays the lightmap casts anyway: a gather ray in direction w, cosine-
sampled about n, that finds radiance L adds L to E / pi's estimate (over K rays) and
L (w - (w . n) n) / (w . n) to L1's; a light sample adds its E/pi times the same slope of the
direction to the light (its centre: exact for point and spot lights and the sun, the centroid
for area lights and emitting triangles). The slope is capped at 1 / COS_MIN for grazing rays
(which carry little light and most of the noise).
"""
import numpy as np

from ..radiosity.solve import light_scales

COS_MIN = 0.05  # the slope's cap: directions within 3 degrees of the surface weigh as at 3 degrees


def slopes(directions, normals):
    """(n, 3) float32: (w - (w . n) n) / max(w . n, COS_MIN) for unit directions w and
    normals n (n, 3)."""
    d = np.asarray(directions, np.float32)
    n = np.asarray(normals, np.float32)
    cos = np.einsum("ij,ij->i", d, n)
    out = d - cos[:, None] * n
    out /= np.maximum(cos, np.float32(COS_MIN))[:, None]
    return out


def add_weighted(out, rows, values, slope):
    """out (m, 3 channels, 3 axes) += sum over records of values (k, 3) x slope (k, 3) into
    rows (k,)."""
    m = len(out)
    for c in range(3):
        for a in range(3):
            out[:, c, a] += np.bincount(rows, weights=values[:, c] * slope[:, a], minlength=m)


def towards_lights(scene, x):
    """(L, n, 3) unit directions from points x (n, 3) to each light object (a sun's: its own)."""
    out = np.zeros((len(scene.lights), len(x), 3))
    for k, light in enumerate(scene.lights):
        if hasattr(light, "strength"):  # the sun: a direction, not a place
            out[k] = -np.asarray(light.direction)
            continue
        pos = getattr(light, "position", None)
        pos = light.center if pos is None else pos
        d = pos - x
        out[k] = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-30)
    return out


def towards_triangles(scene, x, tri):
    """(n, 3) unit directions from points x (n, 3) to the centroids of triangles tri (n,)."""
    d = scene.vertices[scene.triangles[tri]].mean(1) - x
    return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-30)


def direct_l1(found, idx, m, scene, points, light_scale, emission, hits):
    """(m, 3, 3) the direct light's L1 at the texels: each light object's E/pi (DirectSamples
    found of texels idx) times the slope towards it, and the emitter records' (found's area
    samples, rows into idx, and the gather's emitter hits, rows into all m texels) times the
    slope towards their triangle."""
    out = np.zeros((m, 3, 3))
    if not len(idx):
        return out
    x, n = points.x[idx], points.shade[idx]
    part = np.zeros((len(idx), 3, 3))
    scales = light_scales(scene, light_scale)
    for k, d in enumerate(towards_lights(scene, x)):
        s = slopes(d, n)
        part += (found.light[k][:, None] * scales[k])[:, :, None] * s[:, None, :]
    er, et, ew = found.records
    if len(ew):
        rows = np.asarray(er, np.int64)
        add_weighted(part, rows, ew[:, None] * emission[et], slopes(towards_triangles(scene, x[rows], et), n[rows]))
    out[idx] = part
    hr, ht, hw = hits
    if len(hw):
        rows = np.asarray(hr, np.int64)
        add_weighted(out, rows, hw[:, None] * emission[ht],
                     slopes(towards_triangles(scene, points.x[rows], ht), points.shade[rows]))
    return out


# Dominant direction (Unity's directional lightmap encoding): per texel one direction u
# (|u| = 1/2) and a rebalancing factor w, read back as
#
#     E(n') / pi = L0 (n' . u + 1/2) / w                                   (**)
#
# With r = L1 / L0 (luminance-weighted, one vector for all three channels) and s = |r|^2,
# u = (1 - s) / (2 (1 + s)) n + r / (1 + s) and w = 1 / (1 + s) make (**) equal the
# lightmap at n' = n and turn with the tilt as (*) does, to first order (where the colours'
# L1 / L0 differ, as their luminance-weighted mean). The half Lambert's constant 1/2 makes
# it differ from (*) at second order: it is brighter than (*) for normals turned far away.
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
DOMINANT_RATIO_MAX = 2.0  # |r| capped as the L1 PNGs' ratio is


def dominant(l0, l1, normals):
    """(..., 4) float32: u + 1/2 (xyz) and w of the dominant-direction encoding (**) from L0
    (..., 3), L1 (..., 3 channels, 3 axes) and the unit normals n (..., 3) they belong to."""
    l0 = np.asarray(l0, np.float64)
    y0 = l0 @ LUMINANCE
    y1 = np.einsum("c,...ca->...a", LUMINANCE, np.asarray(l1, np.float64))
    r = y1 / np.maximum(y0, 1e-12)[..., None]
    n = np.asarray(normals, np.float64)
    r -= np.einsum("...a,...a->...", r, n)[..., None] * n  # along the surface (sharing between texels bends it)
    length = np.linalg.norm(r, axis=-1, keepdims=True)
    r *= np.minimum(1.0, DOMINANT_RATIO_MAX / np.maximum(length, 1e-30))
    r[y0 <= 0] = 0.0
    s = np.einsum("...a,...a->...", r, r)[..., None]
    u = (1 - s) / (2 * (1 + s)) * n + r / (1 + s)
    return np.concatenate([u + 0.5, 1 / (1 + s)], -1).astype(np.float32)


def dominant_light(l0, encoded, shading_normals):
    """(..., 3) E/pi at shading normals n' (..., 3) from L0 (..., 3) and dominant()'s
    encoding (..., 4): (**)."""
    e = np.asarray(encoded, np.float64)
    half_lambert = np.einsum("...a,...a->...", np.asarray(shading_normals, np.float64), e[..., :3] - 0.5) + 0.5
    return np.asarray(l0) * (half_lambert / np.maximum(e[..., 3], 1e-4))[..., None]
