"""Light probes in the core against closed forms: the L2 basis and its cosine lobe, a sun
and a lamp (deltas), a uniform sky, a small glowing square (its solid angle), a closed
glowing room (Le / (1 - rho) everywhere), the inside flag, and a probe's light independent
of the batch it is baked in."""
import numpy as np
import pytest

import core
from core.probes import grid, sh
from core.probes.gather import bake_probes, fibonacci_sphere
from tests.support.shapes import box, merge, quad, solid_box


def test_the_basis_gives_the_l2_clamped_cosine_and_a_uniform_light():
    d = np.array([[0.0, 0.6, 0.8]])
    coeffs = sh.basis(d).T @ np.ones((1, 3))  # a unit delta of light arriving from d
    n = fibonacci_sphere(200)
    c = n @ d[0]
    # Ramamoorthi and Hanrahan: the clamped cosine to second order
    want = 0.25 + c / 2 + 5 / 32 * (3 * c * c - 1)
    np.testing.assert_allclose(sh.irradiance(coeffs, n)[:, 0], want, atol=1e-5)
    uniform = np.zeros((9, 3))
    uniform[0] = 2.0 * np.sqrt(4 * np.pi)  # radiance 2 everywhere
    np.testing.assert_allclose(sh.irradiance(uniform, n), 2 * np.pi, rtol=1e-5)


def test_turning_the_coefficients_turns_the_light():
    rng = np.random.default_rng(3)
    c = rng.standard_normal((9, 3))
    to_gltf = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # (x, y, z) -> (x, z, -y)
    w = fibonacci_sphere(50)
    np.testing.assert_allclose(sh.radiance(sh.rotation(to_gltf) @ c, w @ to_gltf.T), sh.radiance(c, w), atol=1e-9)


def black_floor(**kw):
    v, t = quad((-5, -5, 0), (10, 0, 0), (0, 10, 0), 2, 2)
    return core.Scene(v, t, np.zeros((len(t), 3)), **kw)


def test_a_sun_and_a_lamp_are_deltas_of_their_light():
    a = np.radians(35)
    sun = core.SunLight((np.sin(a), 0.0, -np.cos(a)), 3.0, color=(1.0, 0.5, 0.25))
    lamp = core.PointLight((1.0, 2.0, 3.0), 500.0)
    scene = black_floor(lights=[sun, lamp])
    x = np.array([[0.0, 0.0, 1.0], [0.5, -1.0, 2.0]])
    p = bake_probes(core.bake(scene, "draft"), x)
    for k in range(2):
        w = lamp.position - x[k]
        r = np.linalg.norm(w)
        want = (3.0 * np.array([1.0, 0.5, 0.25]) * sh.basis(-np.array([sun.direction]))[0][:, None]
                + 500.0 / (4 * np.pi * r * r) * sh.basis([w / r])[0][:, None])
        np.testing.assert_allclose(p.sh[k], want, rtol=1e-6, atol=1e-9)
    assert not p.inside.any() and np.all(p.back_share == 0)


def test_a_uniform_sky_lights_every_normal_alike():
    scene = black_floor(sky=(0.2, 0.3, 0.4))
    p = bake_probes(core.bake(scene, "draft"), [(0.0, 0.0, 1e3)])  # far above: the floor is a speck
    n = fibonacci_sphere(100)
    np.testing.assert_allclose(p.irradiance(n, np.zeros(100, int)), np.pi * np.broadcast_to([0.2, 0.3, 0.4], (100, 3)),
                               rtol=2e-3)


def test_a_small_glowing_square_counts_its_solid_angle():
    side, h, Le = 0.5, 1.0, 4.0
    v, t = quad((-side / 2, -side / 2, h), (0, side, 0), (side, 0, 0))  # facing down
    scene = core.Scene(v, t, np.zeros((2, 3)), np.full((2, 3), Le))
    p = bake_probes(core.bake(scene, "draft"), [(0.0, 0.0, 0.0)], light_samples=256)
    omega = 4 * np.arcsin(side ** 2 / (side ** 2 + 4 * h * h))
    np.testing.assert_allclose(p.sh[0, 0], Le * 0.282095 * omega, rtol=0.01)
    # overhead: the z coefficient is Le x 0.488603 x the cosine-weighted solid angle, pi x the
    # square's form factor from a point below its centre (four corner rectangles)
    a = side / (2 * h)
    ff = 4 / np.pi * a / np.sqrt(1 + a * a) * np.arctan(a / np.sqrt(1 + a * a))
    np.testing.assert_allclose(p.sh[0, 2], Le * 0.488603 * np.pi * ff, rtol=0.01)
    np.testing.assert_allclose(p.sh[0, [1, 3, 4, 5, 7, 8]], 0.0, atol=5e-3 * p.sh[0, 0, 0])


def test_a_closed_glowing_room_and_the_inside_flag():
    rho, Le = 0.5, 1.0
    v, t = box((0, 0, 0), (2, 2, 2), n=4)
    vs, ts = solid_box((0.7, 0.7, 0.2), (1.3, 1.3, 0.8))
    scene = core.Scene(v, t, np.full((len(t), 3), rho), np.full((len(t), 3), Le))
    p = bake_probes(core.bake(scene, "draft"), [(1.0, 1.0, 1.0), (0.4, 1.5, 0.6), (2.05, 1.0, 1.0)])
    n = fibonacci_sphere(60)
    for k in range(2):
        np.testing.assert_allclose(p.irradiance(n, np.full(60, k)), np.pi * Le / (1 - rho), rtol=0.02)
    # the third is just behind a wall: half its rays meet the wall's back
    assert p.inside.tolist() == [False, False, True] and 0.4 < p.back_share[2] < 0.6
    v2, t2 = merge((v, t), (vs, ts))
    scene2 = core.Scene(v2, t2, np.full((len(t2), 3), rho), np.full((len(t2), 3), Le))
    inside = bake_probes(core.bake(scene2, "draft"), [(1.0, 1.0, 0.5), (1.0, 1.0, 1.5)])
    assert inside.inside.tolist() == [True, False] and inside.back_share[0] > 0.99


def test_a_probes_light_does_not_depend_on_its_batch():
    v, t = box((0, 0, 0), (2, 2, 2), n=2)
    scene = core.Scene(v, t, np.full((len(t), 3), 0.6), lights=[core.PointLight((1.0, 1.0, 1.8), 100.0, radius=0.1)])
    result = core.bake(scene, "draft")
    x = grid.box_points((0.2, 0.2, 0.2), (1.8, 1.8, 1.8), (4, 4, 4))
    many = bake_probes(result, x, seed=5)
    again = bake_probes(result, x, seed=5)
    np.testing.assert_array_equal(many.sh, again.sh)
    one = bake_probes(result, x[[0, 37]], seed=5)  # their index in the batch seeds them: 0 is 0
    np.testing.assert_array_equal(one.sh[0], many.sh[0])
    assert not np.array_equal(bake_probes(result, x, seed=6).sh, many.sh)


def test_grids_of_a_box_and_of_a_volume():
    pts = grid.box_points((0, 0, 0), (2, 4, 6), (2, 1, 3))
    assert pts.shape == (6, 3)
    np.testing.assert_allclose(pts[:2], [[0.5, 2, 1], [1.5, 2, 1]])  # x fastest, cell centres
    m = np.eye(4)
    m[:3, :3] = np.diag([2.0, 1.0, 1.0]) @ np.array([[0, -1.0, 0], [1.0, 0, 0], [0, 0, 1.0]])
    m[:3, 3] = (10, 0, 0)
    vol = grid.volume_points(m, (2, 2, 2))
    assert np.allclose(vol.mean(0), (10, 0, 0)) and np.allclose(vol[0], (10 + 2 * 0.5, -0.5, -0.5))
    with pytest.raises(ValueError, match="at least one probe"):
        grid.box_points((0, 0, 0), (1, 1, 1), (0, 2, 2))
    with pytest.raises(ValueError, match="lower the grid"):
        grid.volume_points(np.eye(4), (200, 200, 200))


def test_the_estimate_counts_the_probes_rays():
    """core.estimate with light_probes adds what bake_probes casts: its sphere rays and a
    shadow ray per light and emitter sample (those that can reach: within a fifth)."""
    v, t = box((0, 0, 0), (2, 2, 2), n=2)
    e = np.zeros((len(t), 3))
    e[0] = 5.0
    scene = core.Scene(v, t, np.full((len(t), 3), 0.6), e, lights=[core.PointLight((1.0, 1.0, 1.8), 100.0)])
    x = grid.box_points((0.2, 0.2, 0.2), (1.8, 1.8, 1.8), (3, 3, 3))
    plain = core.estimate(scene, "draft", rate=1e6)
    with_probes = core.estimate(scene, "draft", rate=1e6, light_probes=len(x))
    assert with_probes["probes"] == 27 and with_probes["seconds"] > plain["seconds"]
    cast = bake_probes(core.bake(scene, "draft"), x).stats["rays"]
    np.testing.assert_allclose(with_probes["rays"] - plain["rays"], cast, rtol=0.2)
