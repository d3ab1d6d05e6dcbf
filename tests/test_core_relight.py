"""Relight in the core: a re-solve with no ray against a full bake with the same seed, the
transport kept on disk and read back, and the refusals once the rays no longer fit."""
import numpy as np
import pytest

import core
from core.radiosity.settings import lightmap_solve
from sample_blends.scenes import cornell_box
from tests.support.shapes import box

OUTPUTS = ("corner_radiance", "corner_irradiance", "triangle_radiance", "patch_radiance")


def lamp_room(p1=300.0, c1=(1, 0.9, 0.8), p2=200.0, floor=(0.7, 0.2, 0.1), sky=None, lift=0.0):
    v, t = box((0, 0, 0), (4, 3, 2.5), n=3)
    albedo = np.full((len(t), 3), 0.6)
    albedo[v[t].mean(1)[:, 2] < 1e-9] = floor
    lights = [core.PointLight((1, 1, 2 + lift), p1, color=c1),
              core.AreaLight((3, 2, 2.4), (0.5, 0, 0), (0, -0.5, 0), p2)]
    return core.Scene(v, t, albedo, lights=lights, sky=sky)


def worst(a, b):
    """Largest difference over the largest value."""
    return float(np.abs(a - b).max() / np.abs(b).max())


@pytest.fixture(scope="module")
def baked():
    return core.bake(lamp_room(), "draft", seed=3)


@pytest.mark.parametrize("change", [dict(floor=(0.2, 0.5, 0.3)), dict(p1=600.0, p2=400.0), dict(p1=900.0),
                                    dict(p1=0.0), dict(c1=(0.2, 0.4, 1.0)), dict(sky=(0.1, 0.2, 0.3)),
                                    dict(floor=(0.1, 0.8, 0.4), p2=50.0, c1=(1, 0.2, 0.2))],
                         ids=["albedo", "both lights x2", "one light x3", "one light off", "colour", "sky",
                              "all at once"])
def test_relit_equals_a_bake_of_the_changed_scene(baked, change):
    scene = lamp_room(**change)
    relit = baked.relit(scene)
    again = core.bake(scene, "draft", seed=3)
    assert relit.stats["rays"] == 0 and relit.stats["relit"]
    for name in OUTPUTS:
        assert worst(getattr(relit, name), getattr(again, name)) <= 1e-4, name


def test_relight_refuses_what_only_a_bake_can_follow(baked):
    moved_light = lamp_room(lift=0.1)
    assert baked.changes(moved_light) == [core.radiosity.relight.PART_NAMES["lights"]]
    with pytest.raises(core.SceneChanged, match="placement"):
        baked.relit(moved_light)
    s = lamp_room()
    bent = core.Scene(s.vertices + [0, 0, 0.01], s.triangles, s.albedo, lights=s.lights)
    assert "geometry" in baked.changes(bent)[0]
    emission = np.zeros((len(s.triangles), 3))
    emission[0] = 1.0
    glowing = core.Scene(s.vertices, s.triangles, s.albedo, emission=emission, lights=s.lights)
    assert "emit light that did not" in baked.changes(glowing)[0]
    assert baked.changes(lamp_room(p1=0.0, floor=(0.1, 0.1, 0.1))) == []


def test_a_kept_transport_read_back_relights_as_the_bake_does(baked, tmp_path):
    path = str(tmp_path / "room.npz")
    size = core.save_transport(baked, path, extra=dict(note="kept"))
    assert size > 0 and core.radiosity.stored.read_header(path)["extra"] == dict(note="kept")
    scene = lamp_room(floor=(0.2, 0.5, 0.3), p1=600.0, p2=400.0)
    read = core.load_transport(path, scene)
    assert read.stats["rays"] == 0
    for name in OUTPUTS:
        assert worst(getattr(read, name), getattr(baked.relit(scene), name)) <= 1e-9, name
    with pytest.raises(core.SceneChanged, match="placement"):
        core.load_transport(path, lamp_room(lift=0.1))
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(core.radiosity.stored.StoredTransportError):
        core.load_transport(str(tmp_path / "junk.npz"), scene)


@pytest.fixture(scope="module")
def cornell_lightmap():
    v, t, a, e, _, _ = cornell_box()
    kw = lightmap_solve(dict(quality="draft", seed=0))
    quality = kw.pop("quality")
    result = core.bake(core.Scene(v, t, a, e), quality, **kw)
    u = core.unwrap([(v, t)], resolution=128, padding=2)
    args = (np.arange(len(t)), u.uv[0], u.chart[0], u.width, u.height)
    return (v, t, a, e), (quality, kw), args, result, core.bake_lightmap(result, *args, seed=0)


@pytest.mark.parametrize("change", ["emission x2", "emission colour", "albedo", "all at once"])
def test_relit_lightmap_equals_a_bake_of_the_changed_scene(cornell_lightmap, change):
    (v, t, a, e), (quality, kw), args, result, lm = cornell_lightmap
    assert lm.stats["kept"]
    recoloured = a.copy()
    recoloured[: len(t) // 3] = (0.3, 0.6, 0.2)
    scene = {"emission x2": core.Scene(v, t, a, 2 * e),
             "emission colour": core.Scene(v, t, a, e * [0.2, 1.0, 3.0]),
             "albedo": core.Scene(v, t, recoloured, e),
             "all at once": core.Scene(v, t, recoloured, e * [3.0, 1.0, 0.5], sky=(0.1, 0.1, 0.2))}[change]
    relit = core.relight_lightmap(lm, result.relit(scene))
    again = core.bake_lightmap(core.bake(scene, quality, **kw), *args, seed=0)
    assert relit.stats["rays"] == 0
    for name in ("radiance", "irradiance", "direct", "indirect"):
        assert worst(getattr(relit, name), getattr(again, name)) <= 1e-4, name


def test_a_lightmap_without_records_is_not_relit(cornell_lightmap):
    _, _, args, result, _ = cornell_lightmap
    unkept = core.bake_lightmap(result, *args, seed=0, keep=False)
    with pytest.raises(ValueError, match="kept no gather"):
        core.relight_lightmap(unkept, result)


def test_a_lightmap_stored_with_its_transport_relights_as_the_kept_one(tmp_path):
    v, t, a, e, _, _ = cornell_box()
    result = core.bake(core.Scene(v, t, a, e), "draft", seed=0)
    u = core.unwrap([(v, t)], resolution=64, padding=2)
    lm = core.bake_lightmap(result, np.arange(len(t)), u.uv[0], u.chart[0], u.width, u.height, seed=0)
    path = str(tmp_path / "box.npz")
    core.save_transport(result, path, lightmaps=[lm])
    alb = a.copy()
    alb[::3] = (0.3, 0.6, 0.2)
    changed = core.Scene(v, t, alb, 3 * e)
    read = core.load_transport(path, changed)
    (stored,) = core.load_lightmaps(path, read)
    want = core.relight_lightmap(lm, result.relit(changed))
    got = core.relight_lightmap(stored, read)
    for name in ("radiance", "irradiance"):
        assert worst(getattr(got, name), getattr(want, name)) <= 1e-6, name
    assert got.valid.sum() == want.valid.sum() > 0
