"""Directional lightmaps in the core: the L1 term against closed forms (a floor under a sun,
under a uniform sky, beside a lamp), the flat-normal result against the plain lightmap, and
a relight of a directional lightmap against a new bake."""
import numpy as np
import pytest

import core
from core.lightmap.gather import bake_lightmap
from tests.support.shapes import quad

SUN = 3.0


def floor_scene(**kw):
    v, t = quad((-2, -2, 0), (4, 0, 0), (0, 4, 0), 4, 4)
    return v, t, core.Scene(v, t, np.full((len(t), 3), 0.5), **kw)


def lightmap_of(v, t, scene, quality="draft", **kw):
    result = core.bake(scene, quality, seed=0)
    u = core.unwrap([(v, t)], resolution=64, padding=2)
    return result, (np.arange(len(t)), u.uv[0], u.chart[0], u.width, u.height), \
        bake_lightmap(result, np.arange(len(t)), u.uv[0], u.chart[0], u.width, u.height, directional=True, **kw)


@pytest.mark.parametrize("alpha", [20.0, 55.0])
def test_a_sun_gives_the_exact_light_for_every_tilt(alpha):
    a = np.radians(alpha)
    sun = core.SunLight((np.sin(a), 0.0, -np.cos(a)), SUN, color=(1.0, 0.8, 0.6))
    v, t, scene = floor_scene(lights=[sun])
    _, _, lm = lightmap_of(v, t, scene)
    ok = lm.valid
    colour = np.array([1.0, 0.8, 0.6])
    def same(got, want, **kw):
        np.testing.assert_allclose(got, np.broadcast_to(want, got.shape), **kw)

    same(lm.irradiance[ok], SUN * np.cos(a) / np.pi * colour, rtol=1e-5)
    l1 = lm.l1[ok]  # (k, 3 channels, 3 axes)
    same(l1[..., 0], -SUN * np.sin(a) / np.pi * colour, rtol=1e-5)
    np.testing.assert_allclose(l1[..., 1:], 0.0, atol=1e-6)
    # E/pi(n') = L0 (n . n') + L1 . n' for normals tilted towards the sun and away from it
    for tau in np.radians([-30.0, -10.0, 15.0, 40.0]):
        n2 = np.array([-np.sin(tau), 0.0, np.cos(tau)])
        got = lm.irradiance[ok] * n2[2] + l1 @ n2
        same(got, SUN * max(np.cos(a - tau), 0) / np.pi * colour, rtol=1e-5)


@pytest.mark.parametrize("alpha", [20.0, 55.0])
def test_the_dominant_direction_encoding_under_a_sun(alpha):
    """Unity's encoding, from our L1: the lightmap itself at the surface's normal, the slope
    of the exact light there (its derivative in the tilt), and a unit-half direction in the
    plane of the sun; the half Lambert's constant makes a tilt by tau brighter than the
    exact light by L0 (1 - cos tau) (1 + s) / 2, s = |L1 / L0|^2: the encoding's own error."""
    from core.lightmap.directional import dominant, dominant_light
    a = np.radians(alpha)
    v, t, scene = floor_scene(lights=[core.SunLight((np.sin(a), 0.0, -np.cos(a)), SUN, color=(1.0, 0.8, 0.6))])
    _, _, lm = lightmap_of(v, t, scene)
    ok = lm.valid
    np.testing.assert_allclose(lm.l1_normal[ok], np.broadcast_to([0.0, 0.0, 1.0], lm.l1_normal[ok].shape), atol=1e-6)
    enc = dominant(lm.irradiance, lm.l1, lm.l1_normal)[ok]
    u = enc[:, :3] - 0.5
    np.testing.assert_allclose(np.linalg.norm(u, axis=1), 0.5, rtol=1e-5)
    np.testing.assert_allclose(u[:, 1], 0.0, atol=1e-6)
    assert np.all(u[:, 0] < 0)  # towards the sun
    l0 = lm.irradiance[ok]

    def light(tau):
        n2 = np.broadcast_to([-np.sin(tau), 0.0, np.cos(tau)], (len(enc), 3))
        return dominant_light(l0, enc, n2)
    exact = lambda tau: SUN * max(np.cos(a - tau), 0) / np.pi * np.array([1.0, 0.8, 0.6])  # noqa: E731
    np.testing.assert_allclose(light(0.0), np.broadcast_to(exact(0.0), l0.shape), rtol=1e-5)
    h = 1e-3
    slope = (light(h) - light(-h)) / (2 * h)
    want = (exact(h) - exact(-h)) / (2 * h)
    np.testing.assert_allclose(slope, np.broadcast_to(want, slope.shape), rtol=1e-4)
    s = np.tan(a) ** 2
    for tau in np.radians([-15.0, 15.0, 30.0]):
        excess = light(tau) - exact(tau)
        np.testing.assert_allclose(excess, l0 * (1 - np.cos(tau)) * (1 + s) / 2, rtol=1e-4)


def test_a_uniform_sky_has_no_direction():
    v, t, scene = floor_scene(sky=(0.4, 0.5, 0.6))
    _, _, lm = lightmap_of(v, t, scene)
    ok = lm.valid
    got = lm.irradiance[ok]
    np.testing.assert_allclose(got, np.broadcast_to([0.4, 0.5, 0.6], got.shape), rtol=1e-6)  # E/pi of a uniform sky
    # the slopes of cosine rays around the normal average to nothing: what is left is noise
    mean = lm.l1[ok].mean(0)
    assert np.abs(mean).max() < 0.03 * 0.6
    assert np.abs(lm.l1[ok][..., 2]).max() < 1e-6  # perpendicular to the normal


def test_a_point_light_to_one_side():
    lamp = core.PointLight((1.5, 0.0, 1.0), 400.0)
    v, t, scene = floor_scene(lights=[lamp])
    _, _, lm = lightmap_of(v, t, scene)
    # each texel's own direction to the lamp: L1 = E/pi x (w - (w . n) n) / (w . n)
    x = lm.points
    w = lamp.position - x
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    tex = lm.texels
    ok = np.zeros(len(tex), bool)
    ok[:] = lm.valid.reshape(-1)[tex.pixel]
    E = lm.direct.reshape(-1, 3)[tex.pixel][ok]
    want = E[:, :, None] * (w[ok] * [1, 1, 0] / w[ok, 2:3])[:, None, :]
    got = lm.l1.reshape(-1, 3, 3)[tex.pixel][ok]
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-7)


def test_flat_normal_gives_the_plain_lightmap_and_a_relight_the_new_bake():
    from sample_blends.scenes import cornell_box
    v, t, a, e, _, _ = cornell_box()
    result, args, lm = lightmap_of(v, t, core.Scene(v, t, a, e))
    plain = bake_lightmap(result, *args, seed=0)
    np.testing.assert_allclose(lm.irradiance, plain.irradiance, rtol=1e-6, atol=1e-9)
    assert lm.l1.shape == lm.irradiance.shape[:2] + (3, 3) and np.isfinite(lm.l1).all()
    # the light vector's part along the surface: perpendicular to each texel's normal
    tex = lm.texels
    l1 = lm.l1.reshape(-1, 3, 3)[tex.pixel]
    valid = lm.valid.reshape(-1)[tex.pixel]
    along = np.einsum("kca,ka->kc", l1[valid], lm.normals[valid])
    assert np.abs(along).max() < 1e-3 * lm.irradiance.max()
    recoloured = a.copy()
    recoloured[::4] = (0.2, 0.7, 0.3)
    changed = core.Scene(v, t, recoloured, 2 * e)
    relit = core.relight_lightmap(lm, result.relit(changed))
    again = bake_lightmap(core.bake(changed, "draft", seed=0), *args, directional=True)
    scale = np.abs(again.l1).max()
    assert np.abs(relit.l1 - again.l1).max() <= 1e-4 * scale
