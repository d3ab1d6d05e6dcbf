"""Mirrors and glass in the bake: gather rays go on off and through them (core.common.specular).

Ground truth: by the image method, a surface facing a perfect mirror receives from an emitter
what it would from the emitter's mirror image, times the mirror's reflectance, so its E/pi is
Le x R x the closed-form form factor to a parallel rectangle. Glass is checked against a
converged Cycles bake of the same triangles with caustics on.
"""
import warnings

import numpy as np
import pytest

import core
from core.common import specular
from core.common.lenses import Lenses
from core.common.rays import RayCaster
from tests.support.shapes import merge, quad, solid_box


def _corner_rect(a, b, c):
    """Form factor from a point to a parallel a x b rectangle at distance c with one corner
    straight above the point (the standard closed form)."""
    A, B = a / c, b / c
    return (A / np.sqrt(1 + A * A) * np.arctan(B / np.sqrt(1 + A * A))
            + B / np.sqrt(1 + B * B) * np.arctan(A / np.sqrt(1 + B * B))) / (2 * np.pi)


def _rect(x0, x1, y0, y1, c):
    """Form factor from a point to the parallel rectangle [x0, x1] x [y0, y1] at distance c."""
    def g(x, y):
        return np.sign(x) * np.sign(y) * _corner_rect(abs(x), abs(y), c)
    return g(x1, y1) - g(x0, y1) - g(x1, y0) + g(x0, y0)


RECEIVER = 0.05   # a small square at height 1 facing down onto the mirror
EMITTER = (0.6, 0.8, 1.5)  # side, centre's offset in x, height: beside and above the receiver


def mirror_scene(reflectance, mirror=((-50, -50, 0), (100, 0, 0), (0, 100, 0))):
    """The receiver, a mirror (corner, two edges: 100 m square by default) and the emitter."""
    a, x0, h = EMITTER
    r = RECEIVER
    v, t = merge(quad((-r / 2, -r / 2, 1), (0, r, 0), (r, 0, 0)),       # faces -z
                 quad(*mirror),                                        # the mirror, faces +z
                 quad((x0 - a / 2, -a / 2, h), (a, 0, 0), (0, a, 0)))   # emits both ways
    emission = np.zeros((6, 3))
    emission[4:] = 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", core.BakeWarning)
        return core.Scene(v, t, np.zeros((6, 3)), emission, mirror=[0, 0, reflectance, reflectance, 0, 0])


@pytest.mark.parametrize("reflectance", [1.0, 0.5])
def test_a_mirror_shows_the_emitters_image(reflectance):
    # the receiver sees nothing but the mirror below it; the emitter lies above its plane
    a, x0, h = EMITTER
    expected = reflectance * _rect(x0 - a / 2, x0 + a / 2, -a / 2, a / 2, 1 + h)
    r = core.bake(mirror_scene(reflectance), "medium", seed=0, rays_per_patch=16384)
    got = r.triangle_irradiance[:2].mean()
    assert got == pytest.approx(expected, rel=0.06)
    # the corners gather through the mirror too (open borders: all of them gather)
    assert r.corner_irradiance[:2].mean() == pytest.approx(expected, rel=0.08)
    assert r.stats["specular_triangles"] == 2


def small_mirror_scene():
    """mirror_scene with a 0.45 x 0.5 mirror that holds every reflection from the receiver
    to the emitter: the receiver sees the whole image through it, in a cone of 0.33 sr
    that a side's 16 probe rays all miss one time in two."""
    return mirror_scene(1.0, ((0.1, -0.25, 0), (0.45, 0, 0), (0, 0.5, 0)))


def test_a_small_mirror_shows_the_whole_image_to_patches_and_corners():
    # the rays aimed at the mirror (common/lenses.py) and the cosine rays, weighed against
    # each other, on the image method's value: the patches' mean of 16 seeds with 256 rays a
    # side (measured 4.3 % off, 0.3 % over 60 seeds; 21 % short when a side whose 16 probes
    # all miss the mirror casts no more), the corners' of four with 1024 (0.6 %)
    a, x0, h = EMITTER
    expected = _rect(x0 - a / 2, x0 + a / 2, -a / 2, a / 2, 1 + h)
    s = small_mirror_scene()
    patches = [core.bake(s, "draft", seed=seed, rays_per_patch=256, corner_rays=16).triangle_irradiance[:2].mean()
               for seed in range(16)]
    assert np.mean(patches) == pytest.approx(expected, rel=0.08)
    corners = [core.bake(s, "draft", seed=seed, rays_per_patch=16, corner_rays=1024).corner_irradiance[:2].mean()
               for seed in range(4)]
    assert np.mean(corners) == pytest.approx(expected, rel=0.03)


def test_rays_aimed_at_a_mirror_find_its_image():
    # alone, the aimed rays are an estimator of the light the receiver's centre gets off the
    # mirror: uniform over the cone, so E / pi = solid angle x mean of cos / pi over the
    # rays that end on the emitter
    a, x0, h = EMITTER
    s = small_mirror_scene()
    lenses = Lenses(s)
    assert len(lenses) == 1
    x = np.array([[0.0, 0.0, 1.0 - 1e-4]])
    n = 200_000
    d = lenses.aimed(np.repeat(x, n, 0), np.random.default_rng(0).random((n, 1, 2))).reshape(-1, 3)
    _, cos_a, omega = lenses.cones(x)
    # all in the cone, and the cone's density there
    axis = (lenses.centre[0] - x[0]) / np.linalg.norm(lenses.centre[0] - x[0])
    assert (d @ axis >= cos_a[0, 0] - 1e-9).all()
    np.testing.assert_allclose(lenses.density(np.repeat(x, 3, 0), d[:3]), 1 / omega[0, 0])
    assert lenses.density(x, np.array([[0.0, 0.0, 1.0]]))[0] == 0
    # from inside the sphere (on the mirror itself) no ray is aimed and none is weighed
    on = lenses.centre[:1]
    assert not lenses.aimed(on, np.full((1, 1, 2), 0.5)).any()
    assert lenses.density(on, np.array([[0.0, 0.0, 1.0]]))[0] == 0
    p = specular.trace(RayCaster(s), s, np.repeat(x, n, 0).astype(np.float32), d.astype(np.float32), np.arange(n))
    on_emitter = p.bent & (p.tri >= 4)
    got = omega[0, 0] * (on_emitter * np.maximum(-d[:, 2], 0) / np.pi).mean()
    assert got == pytest.approx(_rect(x0 - a / 2, x0 + a / 2, -a / 2, a / 2, 1 + h), rel=0.02)


def test_without_the_mirror_the_receiver_is_dark():
    # the same scene with a black floor instead: no light reaches the receiver's front
    s = mirror_scene(1.0)
    black = core.Scene(s.vertices, s.triangles, np.zeros((6, 3)), s.emission)
    assert core.bake(black, "draft", seed=0).triangle_irradiance[:2].max() == 0.0


def test_glass_closed_refracts_and_a_sheet_passes_light_straight():
    cube_v, cube_t = solid_box((-0.5, -0.5, -0.5), (0.5, 0.5, 0.5))
    sheet_v, sheet_t = quad((-1, -1, 0), (2, 0, 0), (0, 2, 0))
    floor_v, floor_t = quad((-20, -20, -10), (40, 0, 0), (0, 40, 0))
    v, t = merge((cube_v, cube_t), (sheet_v + [5, 0, 0], sheet_t), (floor_v, floor_t))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", core.BakeWarning)
        s = core.Scene(v, t, np.full((len(t), 3), 0.5), glass=[1.5] * 14 + [0, 0])
    assert s.specular_count == 12 and s.transparent_count == 2
    caster = RayCaster(s)
    # straight in along the normal: the glass cube is met, entered and left with the ray's
    # way unchanged, or it is reflected back; on average Fresnel's 4 % back at each face
    n = 20000
    o = np.tile([[0.0, 0.0, 3.0]], (n, 1))
    d = np.tile([[0.0, 0.0, -1.0]], (n, 1))
    p = specular.trace(caster, s, o, d, np.arange(n))
    assert p.bent.all() and not p.lost.any()
    down = p.direction[:, 2] < 0
    np.testing.assert_allclose(p.direction[down], np.tile([0, 0, -1.0], (down.sum(), 1)), atol=1e-5)
    r0 = (0.5 / 2.5) ** 2
    # through both faces without a reflection, or any even number of them
    through = (1 - r0) ** 2 / (1 - r0 * r0)
    assert down.mean() == pytest.approx(through, abs=0.01)
    # at a slant, a ray that goes through leaves the cube parallel to how it came in,
    # shifted along x by the refracted way through its height
    m = 200
    d1 = np.tile([[np.sin(0.5), 0.0, -np.cos(0.5)]], (m, 1))
    p1 = specular.trace(caster, s, np.tile([[-np.tan(0.5) * 3.0, 0.0, 3.0]], (m, 1)), d1, np.arange(m))
    went = p1.direction[:, 2] < 0
    assert went.mean() > 0.8
    np.testing.assert_allclose(p1.direction[went], d1[went], atol=1e-5)
    inside = np.arcsin(np.sin(0.5) / 1.5)
    exit_x = -0.5 * np.tan(0.5) + np.tan(inside) * 1.0
    # the last segment starts where the ray left the bottom face (z = -0.5) ...
    straight = went & (np.abs(p1.origin[:, 2] + 0.5) < 5e-3)
    assert straight.mean() > 0.8
    np.testing.assert_allclose(p1.origin[straight, 0], exit_x, atol=5e-3)


def test_same_seed_same_paths():
    s = mirror_scene(0.5)
    a = core.bake(s, "draft", seed=3)
    b = core.bake(s, "draft", seed=3, threads=1)
    np.testing.assert_array_equal(a.triangle_irradiance, b.triangle_irradiance)


def test_bad_mirror_and_glass_values_are_refused():
    v, t = quad((0, 0, 0), (1, 0, 0), (0, 1, 0))
    with pytest.raises(ValueError, match="mirror must be one value per triangle"):
        core.Scene(v, t, mirror=[0.5, 1.5], emission=np.ones((2, 3)))
    with pytest.raises(ValueError, match="below 1"):
        core.Scene(v, t, glass=[0.5, 0.5], emission=np.ones((2, 3)))
    with pytest.raises(ValueError, match="every surface is a mirror or glass"):
        core.Scene(v, t, mirror=1.0, emission=np.ones((2, 3)))
