"""The core against closed-form answers (docs/ACCURACY.md): form factors, furnace, sphere,
light objects in Cycles' units."""
import numpy as np
import pytest

import core
from tests.support.shapes import box, disk, merge, quad, uv_sphere

RHO = 0.5

F32 = 1e-6  # exact up to float32 rounding, the results' type


def receiver_mean(result, scene, tris):
    a = scene.area[tris]
    return (result.triangle_radiance[tris] * a[:, None]).sum(0) / a.sum()


def single_bounce_F(receiver, emitter, **settings):
    """Receiver albedo RHO, emitter radiance 1 and black: radiance = RHO F."""
    v, t = merge(receiver, emitter)
    nr = len(receiver[1])
    albedo = np.zeros((len(t), 3))
    albedo[:nr] = RHO
    emission = np.zeros((len(t), 3))
    emission[nr:] = 1.0
    scene = core.Scene(v, t, albedo, emission)
    r = core.bake(scene, "medium", seed=3, **settings)
    return receiver_mean(r, scene, np.arange(nr))[0] / RHO


def test_parallel_unit_squares():
    F = single_bounce_F(quad((0, 0, 0), (1, 0, 0), (0, 1, 0)), quad((0, 0, 1), (0, 1, 0), (1, 0, 0)))
    assert F == pytest.approx(0.199825, rel=0.01)


def test_perpendicular_squares_sharing_an_edge():
    F = single_bounce_F(quad((0, 0, 0), (1, 0, 0), (0, 1, 0)), quad((0, 0, 0), (0, 0, 1), (1, 0, 0)))
    assert F == pytest.approx(0.200044, rel=0.01)


def test_coaxial_unit_disks():
    # polygons of 128 sides: their form factor is within 0.05 % of the circles'
    F = single_bounce_F(disk((0, 0, 0), 1.0), disk((0, 0, 1), 1.0, normal_up=False))
    assert F == pytest.approx(0.381966, rel=0.02)


@pytest.mark.slow
def test_furnace_closed_box():
    v, t = box((0, 0, 0), (1, 1, 1), n=2)
    scene = core.Scene(v, t, np.full((len(t), 3), 0.5), np.ones((len(t), 3)))
    r = core.bake(scene, "medium", tolerance=1e-6)
    P = r.patch_radiance[:, 0]  # front sides face the room
    assert np.all(np.abs(P / 2.0 - 1) < 0.005), (P.min(), P.max())
    assert r.stats["residual"] < 1e-6
    # the corners too, the ones on the room's creases included: each sees the next wall's
    # emission right beside it, which the direct light's samples must not miss (at draft too)
    for q in ("medium", "draft"):
        H = (r if q == "medium" else core.bake(scene, q)).corner_irradiance
        assert abs(H.mean() / 2.0 - 1) < 0.01 and np.all(np.abs(H / 2.0 - 1) < 0.05), (q, H.min(), H.max())


@pytest.mark.slow
def test_sphere_interior_upper_half_emitting():
    v, t = uv_sphere(1.0, rings=24, segments=48, inward=True)
    centre_z = v[t].mean(1)[:, 2]
    upper = centre_z > 0
    emission = np.where(upper[:, None], 1.0, 0.0) * np.ones(3)
    rho = 0.6
    scene = core.Scene(v, t, np.full((len(t), 3), rho), emission)
    r = core.bake(scene, "medium")
    Ebar = (scene.area * emission[:, 0]).sum() / scene.area.sum()
    expect = rho * Ebar / (1 - rho)
    got = r.triangle_radiance[~upper, 0]
    assert np.all(np.abs(got / expect - 1) < 0.03), (got.min() / expect, got.max() / expect)
    # closed mesh with inward normals: nothing is skipped, the room is the inside
    assert r.stats["active_sides"] == 2 * r.stats["patches"]


def big_plane(size=20.0, n=8, albedo=RHO):
    v, t = quad((-size / 2, -size / 2, 0), (size, 0, 0), (0, size, 0), n, n)
    return v, t, np.full((len(t), 3), albedo)


def radiance_at_origin(result, scene):
    """Value at the vertex nearest the origin, front side."""
    i = np.argmin(np.linalg.norm(scene.vertices, axis=1))
    return result.vertex_radiance[i]


def test_point_light_over_plane():
    v, t, a = big_plane()
    P, h = 1000.0, 2.0
    scene = core.Scene(v, t, a, lights=[core.PointLight((0, 0, h), P)])
    r = core.bake(scene, "medium")
    assert radiance_at_origin(r, scene)[0] == pytest.approx(RHO * P / (4 * np.pi ** 2 * h ** 2), rel=0.02)
    # the plane is lit only on its upper side
    assert np.all(r.triangle_radiance_back == 0)


def test_point_light_radius_soft_falloff():
    v, t, a = big_plane()
    P, h, rad = 1000.0, 2.0, 0.5
    for soft, d2 in ((True, h * h + rad * rad), (False, h * h)):
        scene = core.Scene(v, t, a, lights=[core.PointLight((0, 0, h), P, radius=rad, soft_falloff=soft)])
        r = core.bake(scene, "draft")
        assert radiance_at_origin(r, scene)[0] == pytest.approx(RHO * P / (4 * np.pi ** 2 * d2), rel=0.02)


def test_sun_at_60_degrees():
    v, t, a = big_plane()
    S = 3.0
    th = np.radians(60)
    sun = core.SunLight((np.sin(th), 0, -np.cos(th)), S, color=(1, 0.5, 0.25))
    scene = core.Scene(v, t, a, lights=[sun])
    r = core.bake(scene, "draft")
    expect = RHO * S * np.cos(th) / np.pi * np.array([1, 0.5, 0.25])
    np.testing.assert_allclose(r.triangle_radiance, np.broadcast_to(expect, r.triangle_radiance.shape), rtol=1e-6)


def test_normalized_disk_area_light_on_axis():
    v, t, a = big_plane()
    R, h, P = 0.5, 1.0, 200.0
    light = core.AreaLight((0, 0, h), (2 * R, 0, 0), (0, -2 * R, 0), P, shape="DISK")  # u x v = -z: down
    scene = core.Scene(v, t, a, lights=[light])
    r = core.bake(scene, "medium", corner_light_samples=1024)
    L = P / (np.pi * np.pi * R * R)
    expect = RHO * L * R * R / (R * R + h * h)  # E/pi = L F, F = r^2/(r^2+h^2)
    assert radiance_at_origin(r, scene)[0] == pytest.approx(expect, rel=0.02)


def test_area_light_is_one_sided():
    v, t, a = big_plane()
    up = core.AreaLight((0, 0, 1), (1, 0, 0), (0, 1, 0), 100.0)  # shines to +z, away from the plane
    scene = core.Scene(v, t, a, lights=[up])
    r = core.bake(scene, "draft")
    assert np.all(r.triangle_radiance == 0)


def test_spot_inside_and_outside_its_cone():
    v, t, a = big_plane(n=20)
    P, h = 500.0, 2.0
    size = np.radians(60)  # cone edge at 2 tan(30 deg) = 1.155 m from the axis
    spot = core.SpotLight((0, 0, h), (0, 0, -1), P, size, spot_blend=0.0)
    scene = core.Scene(v, t, a, lights=[spot])
    r = core.bake(scene, "medium")
    d = np.linalg.norm(scene.vertices[:, :2], axis=1)
    centre = r.vertex_radiance[np.argmin(d), 0]
    assert centre == pytest.approx(RHO * P / (4 * np.pi ** 2 * h ** 2), rel=0.02)  # same as a point light
    inside = (d > 0.3) & (d < 0.9)
    pos = scene.vertices[inside]
    dist2 = h * h + (pos[:, :2] ** 2).sum(1)
    cos = h / np.sqrt(dist2)
    np.testing.assert_allclose(r.vertex_radiance[inside, 0], RHO * P * cos / (4 * np.pi ** 2 * dist2), rtol=0.02)
    outside = d > 1.5
    assert np.all(r.vertex_radiance[outside] < 1e-3 * centre)


def test_sky_over_open_plane_lights_both_faces():
    v, t = quad((0, 0, 0), (1, 0, 0), (0, 1, 0), 2, 2)
    sky = (0.2, 0.4, 0.8)
    scene = core.Scene(v, t, np.full((len(t), 3), RHO), sky=sky)
    r = core.bake(scene, "draft")
    np.testing.assert_allclose(r.triangle_radiance, np.broadcast_to(RHO * np.array(sky), (len(t), 3)), rtol=F32)
    np.testing.assert_allclose(r.triangle_radiance_back, r.triangle_radiance, rtol=F32)
    np.testing.assert_allclose(r.triangle_irradiance, np.broadcast_to(sky, (len(t), 3)), rtol=F32)


def test_two_parallel_plates():
    # B1 = (E1 + rho1 E2) / (1 - rho1 rho2) when each plate sees only the other: big plates, tiny gap
    size, gap = 10.0, 0.05
    p1 = quad((0, 0, 0), (size, 0, 0), (0, size, 0), 4, 4)
    p2 = quad((0, 0, gap), (0, size, 0), (size, 0, 0), 4, 4)
    v, t = merge(p1, p2)
    n1 = len(p1[1])
    rho = np.zeros((len(t), 3))
    rho[:n1], rho[n1:] = 0.5, 0.3
    em = np.zeros((len(t), 3))
    em[:n1], em[n1:] = 1.0, 2.0
    scene = core.Scene(v, t, rho, em)
    r = core.bake(scene, "draft", patch_size=0.5)
    cx = v[t].mean(1)[:, :2]
    middle = np.all(np.abs(cx - size / 2) < 2.0, axis=1)
    B1 = (1.0 + 0.5 * 2.0) / (1 - 0.5 * 0.3)
    got = r.triangle_radiance[:n1][middle[:n1], 0]
    np.testing.assert_allclose(got, B1, rtol=0.01)


def test_corner_beside_a_close_emitter():
    # A ceiling 0.8 mm above an emitter whose edge is 4.5 mm away, as the Cornell lamp sits
    # under its ceiling: the corner sees the emitter's top at grazing angles. (Shadow rays
    # once took their direction from the unlifted point and missed this light entirely.)
    ceil = quad((-0.0045, -0.05, 0.0008), (-0.2, 0, 0), (0, 0.1, 0))  # faces down
    em = quad((0, -0.05, 0), (0.13, 0, 0), (0, 0.1, 0))
    v, t = merge(ceil, em)
    n = len(ceil[1])
    albedo = np.zeros((len(t), 3))
    albedo[:n] = 0.5
    emission = np.zeros((len(t), 3))
    emission[n:] = 17.0
    scene = core.Scene(v, t, albedo, emission)
    assert scene.normal[0, 2] < 0
    r = core.bake(scene, "medium", corner_light_samples=4096)
    i = int(np.argmin(np.linalg.norm(v - [-0.0045, 0.0, 0.0008], axis=1) + 10 * (np.arange(len(v)) >= len(ceil[0]))))
    # E/pi = L/pi * integral of cos cos / d^2 over the emitter, on a fine grid
    xs, ys = np.linspace(0, 0.13, 1500), np.linspace(-0.05, 0.05, 1500)
    X, Y = np.meshgrid(xs, ys)
    p = v[i]
    d2 = (X - p[0]) ** 2 + (Y - p[1]) ** 2 + p[2] ** 2
    expect = 17.0 / np.pi * (p[2] ** 2 / d2 ** 2).sum() * (xs[1] - xs[0]) * (ys[1] - ys[0])
    # the corner is evaluated a hair inside and above its vertex, which at 0.8 mm costs a few %
    assert r.vertex_irradiance[i, 0] == pytest.approx(expect, rel=0.15)
