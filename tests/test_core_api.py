"""The core's contract: relight, reproducibility, progress and cancel, bad input."""
import threading
import time

import numpy as np
import pytest

import core
from tests.support.shapes import box, merge, quad

F32 = 1e-6  # exact up to float32 rounding, the results' type


def lamp_room(**kw):
    """A closed room with a point and an area light and a red floor."""
    v, t = box((0, 0, 0), (4, 3, 2.5), n=3)
    albedo = np.full((len(t), 3), 0.6)
    floor = v[t].mean(1)[:, 2] < 1e-9
    albedo[floor] = (0.7, 0.2, 0.1)
    lights = [core.PointLight((1, 1, 2), 300.0, color=(1, 0.9, 0.8)),
              core.AreaLight((3, 2, 2.4), (0.5, 0, 0), (0, -0.5, 0), 200.0)]
    return core.Scene(v, t, albedo, lights=lights, **kw)


@pytest.fixture(scope="module")
def room():
    scene = lamp_room()
    return scene, core.bake(scene, "draft", seed=7)


OUTPUTS = ("triangle_radiance", "triangle_radiance_back", "vertex_radiance", "triangle_irradiance",
           "corner_radiance", "vertex_irradiance")


def test_relight_light_scale_doubles_exactly(room):
    scene, r = room
    r2 = r.relight(light_scale=2)
    for name in OUTPUTS:
        np.testing.assert_allclose(getattr(r2, name), 2 * getattr(r, name), rtol=1e-6, atol=1e-12)
    assert r2.stats["rays"] == 0
    # one factor per light: the parts add up to the whole to the solve's tolerance (GMRES
    # picks its combination of vectors per right-hand side: linear only to that accuracy),
    # and to 1e-6 when the solve is tight
    for res, rtol in ((r, r._settings.tolerance), (core.bake(scene, "draft", seed=7, tolerance=1e-8), 1e-6)):
        only_point = res.relight(light_scale=[1, 0])
        only_area = res.relight(light_scale=[0, 1])
        np.testing.assert_allclose(only_point.vertex_radiance + only_area.vertex_radiance, res.vertex_radiance,
                                   rtol=rtol, atol=1e-12)


def test_relight_albedo_matches_a_full_rebake(room):
    scene, r = room
    new_albedo = scene.albedo[:, ::-1] * 0.9
    relit = r.relight(albedo=new_albedo)
    rebaked = core.bake(core.Scene(scene.vertices, scene.triangles, new_albedo, lights=scene.lights),
                        "draft", seed=7)
    for name in OUTPUTS:
        np.testing.assert_allclose(getattr(relit, name), getattr(rebaked, name), rtol=1e-5, atol=1e-9)
    # and it is much cheaper than the bake
    assert relit.stats["seconds"] < 0.5 * r.stats["seconds"]


def test_relight_emission_adds_an_emitter_to_a_baked_room(room):
    scene, r = room
    em = np.zeros((len(scene.triangles), 3))
    ceiling = scene.vertices[scene.triangles].mean(1)[:, 2] > 2.49
    em[ceiling] = 1.0
    lit = r.relight(emission=em, light_scale=0)
    assert np.all(lit.triangle_radiance[ceiling] >= 1.0)
    assert lit.triangle_radiance[~ceiling].mean() > 0.1


def test_same_seed_same_arrays_other_seed_differs():
    a = core.bake(lamp_room(), "draft", seed=11)
    b = core.bake(lamp_room(), "draft", seed=11)
    c = core.bake(lamp_room(), "draft", seed=12)
    for name in OUTPUTS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert not np.array_equal(a.triangle_radiance, c.triangle_radiance)


def test_same_seed_same_arrays_with_one_thread():
    a = core.bake(lamp_room(), "draft", seed=5, threads=1)
    b = core.bake(lamp_room(), "draft", seed=5, threads=2)
    assert np.array_equal(a.vertex_radiance, b.vertex_radiance)


@pytest.mark.slow
def test_progress_at_least_once_a_second_and_cancel_within_a_second():
    scene = lamp_room()
    calls = []
    r = core.bake(scene, "medium", progress=lambda f, stage: calls.append((time.monotonic(), f, stage)))
    times = np.array([c[0] for c in calls])
    assert len(calls) >= 3 and calls[-1][1] == pytest.approx(1.0)
    assert np.all(np.diff(times) < 1.0)
    assert np.all(np.diff([c[1] for c in calls]) >= -1e-12)
    assert {"form factors", "solve"} <= {c[2] for c in calls}

    start = [None]

    def cancel():
        if start[0] is None:
            start[0] = time.monotonic()
        return time.monotonic() - start[0] > 0.3

    t0 = time.monotonic()
    with pytest.raises(core.Cancelled):
        core.bake(scene, "high", cancel=cancel)
    assert time.monotonic() - (start[0] + 0.3) < 1.0
    assert time.monotonic() - t0 < r.stats["seconds"] * 20


@pytest.mark.slow
def test_cancel_while_the_solve_runs_beside_the_corners():
    # the solve runs on a thread of its own during the corners (core.bake): a cancel in the
    # solve stage must stop it within a second and leave no thread behind
    scene = lamp_room()
    threads_before = threading.active_count()
    seen = {}

    def progress(f, stage):
        if stage == "solve" and "solve" not in seen:
            seen["solve"] = time.monotonic()

    with pytest.raises(core.Cancelled, match="solve"):
        core.bake(scene, "medium", target_patches=40000, progress=progress, cancel=lambda: "solve" in seen)
    assert time.monotonic() - seen["solve"] < 1.0
    assert threading.active_count() == threads_before


def tri_scene(**kw):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    return v, np.array([[0, 1, 2]])


def test_bad_coordinates_and_indices():
    v, t = tri_scene()
    bad = v.copy()
    bad[1, 0] = np.nan
    with pytest.raises(ValueError, match="NaN or infinite"):
        core.Scene(bad, t, sky=1)
    bad[1, 0] = np.inf
    with pytest.raises(ValueError, match="NaN or infinite"):
        core.Scene(bad, t, sky=1)
    with pytest.raises(ValueError, match="outside 0..2"):
        core.Scene(v, np.array([[0, 1, 3]]), sky=1)
    with pytest.raises(ValueError, match="empty"):
        core.Scene(v, np.zeros((0, 3), int), sky=1)
    with pytest.raises(ValueError, match="zero area"):
        core.Scene(v, np.array([[0, 1, 1]]), sky=1)


def test_zero_area_triangles_are_skipped_and_counted():
    v, t = quad((0, 0, 0), (1, 0, 0), (0, 1, 0))
    t = np.vstack([t, [[0, 1, 1]], [[2, 2, 2]]])
    scene = core.Scene(v, t, np.full((len(t), 3), 0.5), sky=1.0)
    r = core.bake(scene, "draft")
    assert r.stats["degenerate_triangles"] == 2
    assert np.all(r.triangle_radiance[2:] == 0)
    np.testing.assert_allclose(r.triangle_radiance[:2], 0.5)


def test_albedo_out_of_range_is_clamped_with_a_warning():
    v, t = tri_scene()
    with pytest.warns(core.BakeWarning, match="clamped"):
        s = core.Scene(v, t, albedo=[[1.2, -0.1, 0.5]], sky=1)
    assert s.albedo.max() < 1 and s.albedo.min() == 0


def test_negative_emission_or_power_is_refused():
    v, t = tri_scene()
    with pytest.raises(ValueError, match="emission must not be negative"):
        core.Scene(v, t, emission=[[-1, 0, 0]])
    with pytest.raises(ValueError, match="power"):
        core.PointLight((0, 0, 1), -5)
    with pytest.raises(ValueError, match="strength"):
        core.SunLight((0, 0, -1), -1)
    with pytest.raises(ValueError, match="spot_size"):
        core.SpotLight((0, 0, 1), (0, 0, -1), 10, spot_size=0)


def test_no_light_gives_black_and_a_warning():
    v, t = tri_scene()
    with pytest.warns(core.BakeWarning, match="no light"):
        s = core.Scene(v, t)
    r = core.bake(s, "draft")
    assert np.all(r.triangle_radiance == 0) and np.all(r.vertex_radiance == 0)
    assert any("no light" in w for w in r.stats["warnings"])


def test_memory_estimate_refuses_before_any_work():
    scene = lamp_room()
    t0 = time.monotonic()
    with pytest.raises(core.MemoryEstimateError, match=r"needs about .* GiB"):
        core.bake(scene, "high", patch_size=0.001)
    assert time.monotonic() - t0 < 1.0
    with pytest.raises(core.MemoryEstimateError):
        core.bake(scene, "draft", memory_limit=1000)


def test_unknown_quality_or_setting():
    scene = lamp_room()
    with pytest.raises(ValueError, match="unknown quality"):
        core.bake(scene, "ultra")
    with pytest.raises(TypeError, match="unknown bake setting"):
        core.bake(scene, "draft", rays=5)


def test_material_border_stays_sharp_at_corners():
    # one plane, two colours: corners on the border take their own triangle's albedo
    v, t = quad((-1, -1, 0), (2, 0, 0), (0, 2, 0), 2, 2)
    albedo = np.where((v[t].mean(1)[:, 0] < 0)[:, None], [[0.8, 0.8, 0.8]], [[0.2, 0.2, 0.2]])
    scene = core.Scene(v, t, albedo, lights=[core.PointLight((0, 0, 1), 100)])
    r = core.bake(scene, "draft")
    H = r.corner_irradiance
    ratio = r.corner_radiance[..., 0] / np.maximum(H[..., 0], 1e-30)
    np.testing.assert_allclose(ratio, albedo[:, None, 0].repeat(3, 1), rtol=F32)
    # incident light is continuous across the border: every corner at the centre vertex agrees
    centre = np.argmin(np.linalg.norm(v, axis=1))
    at_centre = H[t == centre]
    np.testing.assert_allclose(at_centre, at_centre[0:1].repeat(len(at_centre), 0), rtol=F32)


def test_hard_edge_keeps_faces_apart():
    # an L of floor and wall: a corner on the floor never averages the wall's indirect light
    floor = quad((0, 0, 0), (1, 0, 0), (0, 1, 0), 2, 2)
    wall = quad((0, 0, 0), (0, 1, 0), (0, 0, 1), 2, 2)
    v, t = merge(floor, wall)
    scene = core.Scene(v, t, np.full((len(t), 3), 0.5), lights=[core.SunLight((0.3, 0.2, -1), 2.0)])
    r = core.bake(scene, "draft")
    tr = r._transport
    side_tri = r._patches.tri[tr.interp_cols >> 1]
    row_tri_normal = tr.cnormal[tr.interp_rows]
    dots = np.einsum("ij,ij->i", row_tri_normal, scene.normal[side_tri])
    assert np.all(np.abs(dots) > 0.99)


def test_texture_albedo_is_sampled_per_patch_and_corner():
    # one quad = two triangles; the image is dark on its left half, bright on its right
    v, t = quad((0, 0, 0), (1, 0, 0), (0, 1, 0))
    img = np.full((32, 32, 3), 0.2)
    img[:, 16:] = 0.8
    uv = v[t][..., :2]  # the quad spans uv [0, 1]^2 like its x, y
    scene = core.Scene(v, t, np.full((len(t), 3), 0.5), lights=[core.SunLight((0, 0, -1), np.pi)],
                       textures=[core.Texture(img, np.arange(len(t)), uv)])
    r = core.bake(scene, "draft", patch_size=0.1)
    centre_x = r._patches.corners.mean(1)[:, 0]
    L = r.patch_radiance[:, 0, 0]  # radiance = albedo x S / pi = albedo
    # each patch takes the texture's mean over it: away from the colour border and from the
    # edges (where repeat blends in the other side) that is the plain colour
    np.testing.assert_allclose(L[(centre_x > 0.1) & (centre_x < 0.4)], 0.2, rtol=1e-6)
    np.testing.assert_allclose(L[(centre_x > 0.6) & (centre_x < 0.9)], 0.8, rtol=1e-6)
    # corners take the texture where they sit (x = 0: dark, x = 1: bright; repeat wraps the rest)
    cx = v[t][..., 0]
    np.testing.assert_allclose(r.corner_radiance[..., 0][cx == 0.0], 0.5, rtol=1e-6)  # edge texel blend
    mean = (r.triangle_radiance[:, 0] * scene.area).sum() / scene.area.sum()
    assert mean == pytest.approx(0.5, rel=0.02)
    # a relight with a plain albedo drops the texture
    np.testing.assert_allclose(r.relight(albedo=np.full((len(t), 3), 0.3)).patch_radiance[:, 0], 0.3, rtol=1e-6)


def test_ray_hits_report_the_side_they_land_on():
    """The gather tells front from back hits by embree's geometric normal: it must point the
    way of the right-hand-rule normal, for every triangle of a mesh with mixed windings."""
    from core.common.rays import RayCaster
    v, t = box((0, 0, 0), (1, 1, 1), n=2)
    t = t.copy()
    t[::3] = t[::3, ::-1]  # flip some windings
    scene = core.Scene(v, t, np.full((len(t), 3), 0.5), sky=1.0)
    centre = v[t].mean(1)
    origin = np.full_like(centre, 0.5) + 0.01 * np.random.default_rng(0).normal(size=centre.shape)
    d = centre - origin
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    tri, _, _, _, facing = RayCaster(scene).intersect(origin, d, facing=True)
    hit = tri >= 0
    assert hit.mean() > 0.9
    expect = np.einsum("ij,ij->i", d[hit], scene.normal[tri[hit]])
    assert (expect > 0).any() and (expect < 0).any()
    assert np.all(np.sign(facing[hit]) == np.sign(expect))


def test_rays_of_unequal_shapes_are_refused_before_embree_reads_them():
    """embreex reads origins, directions and distances without bounds checks: a batch whose
    arrays disagree in length is refused instead of read past its end."""
    from core.common.rays import RayCaster
    v, t = box((0, 0, 0), (1, 1, 1), n=1)
    caster = RayCaster(core.Scene(v, t, np.full((len(t), 3), 0.5), sky=1.0))
    o, d = np.full((8, 3), 0.5), np.tile([[0.0, 0.0, 1.0]], (8, 1))
    tri, _, _, dist = caster.intersect(o, d)
    assert np.all(tri >= 0) and np.allclose(dist, 0.5, atol=1e-5)
    with pytest.raises(ValueError, match="one shape"):
        caster.intersect(o, d[:5])
    with pytest.raises(ValueError, match="one shape"):
        caster.visible(o[:, :2], d, np.ones(8))
    with pytest.raises(ValueError, match="one distance each"):
        caster.intersect(o, d, far=np.ones(3))
    with pytest.raises(ValueError, match="one distance each"):
        caster.visible(o, d, np.ones(9))


def test_estimate_counts_the_bakes_rays_within_a_factor_of_two(room):
    from sample_blends.scenes import cornell_box
    v, t, a, e, _, _ = cornell_box()
    for scene in (room[0], core.Scene(v, t, a, e)):
        for quality in ("draft", "medium"):
            est = core.estimate(scene, quality, rate=1e7)
            r = core.bake(scene, quality, seed=0)
            assert est["patches"] == r.stats["patches"]  # the gaps' refinement included
            assert 0.5 <= est["rays"] / r.stats["rays"] <= 2.0, (quality, est["rays"], r.stats["rays"])
            m = core.radiosity.estimate
            assert est["seconds"] >= m.SETUP_SECONDS + est["rays"] / (m.BAKE_EFFICIENCY * 1e7)
