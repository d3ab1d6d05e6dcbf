"""Lightmaps in the core: xatlas charts and padding, per-texel light, leaks, seams, inside
texels, bad requests, and the image files (read back by independent decoders where the
test can: zlib for PNG, the format's own layout for HDR and EXR)."""
import numpy as np
import pytest

import core
from core.formats import images
from core.lightmap.gather import bake_lightmap
from core.lightmap.texels import Texels
from sample_blends.scenes import cornell_box
from tests.support.shapes import box, merge, quad, solid_box, uv_sphere


def world_area(v, t):
    return 0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1)


def uv_area(uv, w, h):
    p = uv * [w, h]
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    return 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


@pytest.fixture(scope="module")
def cornell():
    v, t, a, e, _, _ = cornell_box()
    scene = core.Scene(v, t, a, e)
    return scene, core.bake(scene, "draft", seed=1)


def mixed_meshes():
    v1, t1, *_ = cornell_box()
    v2, t2 = uv_sphere(0.3, rings=12, segments=24, inward=False)
    return [(v1, t1), (v2 + [2.0, 0.0, 0.0], t2)]


@pytest.mark.parametrize("padding", [1, 3])
def test_charts_never_share_a_texel_and_keep_the_padding(padding):
    u = core.unwrap(mixed_meshes(), texels_per_metre=128, padding=padding)
    uv = np.concatenate(u.uv)
    chart = np.concatenate(u.chart)
    tex = Texels(uv, chart, u.width, u.height)
    assert len(np.unique(chart)) > 10
    assert not tex.shared.any()
    # every pair of texels touched by different charts lies more than `padding` texels
    # apart (Chebyshev): no chart's texels within the padding ring of another's
    lab = tex.touched_chart
    H, W = lab.shape
    for dy in range(-padding, padding + 1):
        for dx in range(-padding, padding + 1):
            a = lab[max(dy, 0):H + min(dy, 0), max(dx, 0):W + min(dx, 0)]
            b = lab[max(-dy, 0):H + min(-dy, 0), max(-dx, 0):W + min(-dx, 0)]
            assert not np.any((a >= 0) & (b >= 0) & (a != b)), (dx, dy)


def test_texel_density_within_ten_percent_on_every_chart():
    request = 200.0
    meshes = mixed_meshes()
    u = core.unwrap(meshes, texels_per_metre=request, padding=2)
    assert u.texels_per_metre == pytest.approx(request)
    checked = 0
    for (v, t), uv, chart in zip(meshes, u.uv, u.chart):
        wa, ua = world_area(v, t), uv_area(uv, u.width, u.height)
        for c in np.unique(chart):
            sel = chart == c
            if wa[sel].sum() * request ** 2 < 16:  # a chart xatlas clamps to its minimum size
                continue
            density = np.sqrt(ua[sel].sum() / wa[sel].sum())
            assert density == pytest.approx(request, rel=0.10), c
            checked += 1
    assert checked > 10


def test_fixed_resolution_fills_exactly_that_image():
    v, t, *_ = cornell_box()
    u = core.unwrap([(v, t)], resolution=256, padding=2)
    assert (u.width, u.height) == (256, 256)
    assert u.uv[0].min() >= 0 and u.uv[0].max() <= 1
    assert uv_area(u.uv[0], 256, 256).sum() > 0.4 * 256 * 256


def test_unwrap_is_repeatable_and_can_be_cancelled():
    meshes = mixed_meshes()
    a = core.unwrap(meshes, texels_per_metre=64, padding=2)
    b = core.unwrap(meshes, texels_per_metre=64, padding=2)
    assert (a.width, a.height) == (b.width, b.height)
    for x, y in zip(a.uv, b.uv):
        np.testing.assert_array_equal(x, y)
    with pytest.raises(InterruptedError):
        core.unwrap(meshes, texels_per_metre=64, cancel=lambda: True)


def test_an_unwrap_child_killed_by_a_signal_is_run_again(monkeypatch):
    """A child that dies by a signal (a crash inside xatlas) is tried again; one that fails
    with an exit code of its own (a refusal) is not."""
    import core.lightmap.atlas as atlas
    real, calls = atlas._run_child, []

    def crashing_once(*args):
        calls.append(1)
        return (-11, "") if len(calls) == 1 else real(*args)

    monkeypatch.setattr(atlas, "_run_child", crashing_once)
    u = core.unwrap(mixed_meshes(), texels_per_metre=64, padding=2)
    assert len(calls) == 2 and u.width > 0
    calls.clear()
    monkeypatch.setattr(atlas, "_run_child", lambda *args: calls.append(1) or (-11, ""))
    with pytest.raises(ValueError, match="xatlas failed: exit code -11"):
        core.unwrap(mixed_meshes(), texels_per_metre=64, padding=2)
    assert len(calls) == atlas.CRASH_TRIES


def test_requests_beyond_the_limits_are_refused_with_the_estimate():
    v, t, *_ = cornell_box()
    with pytest.raises(ValueError, match="16384"):
        core.unwrap([(v, t)], resolution=20000)
    with pytest.raises(ValueError, match=r"about \d+ x \d+ texels"):
        core.unwrap([(v, t)], texels_per_metre=100000)
    v, t, a, e, _, _ = cornell_box()
    scene = core.Scene(v, t, a, e)
    r = core.bake(scene, "draft")
    u = core.unwrap([(v, t)], resolution=64)
    with pytest.raises(core.MemoryEstimateError, match="GiB"):
        bake_lightmap(r, np.arange(len(t)), u.uv[0], u.chart[0], 64, 64, memory_limit=1000)


def test_lightmap_agrees_with_the_patch_solution_on_average(cornell):
    """Mean light per wall from the texels equals the bake's own triangle means (the same
    solution, sampled differently) within the noise of a draft bake: over 40 seeds the
    worst of the five walls was off by 2.0 % in the median and 3.9 % at most, so 3 % failed
    one seed in twenty (with the earlier per-side shifts as well); 4 % fails on a bias
    beyond that noise."""
    scene, r = cornell
    u = core.unwrap([(scene.vertices, scene.triangles)], resolution=256, padding=2)
    lm = bake_lightmap(r, np.arange(len(scene.triangles)), u.uv[0], u.chart[0], 256, 256)
    tex = lm.texels
    ok = lm.valid.reshape(-1)[tex.pixel] & tex.centre_inside
    vals = lm.irradiance.reshape(-1, 3)[tex.pixel]
    # walls: the pairs of triangles 0-1 (floor), 8-9, 10-11, ...
    for pair in [(0, 1), (8, 9), (10, 11), (12, 13), (14, 15)]:
        sel = ok & np.isin(tex.tri, pair)
        area = scene.area[list(pair)]
        expect = (r.triangle_irradiance[list(pair)] * area[:, None]).sum(0) / area.sum()
        np.testing.assert_allclose(vals[sel].mean(0), expect, rtol=0.04)
    assert lm.stats["valid_texels"] > 0.9 * len(tex)
    # radiance is emission + albedo x incident light
    rad = lm.radiance.reshape(-1, 3)[tex.pixel][ok]
    t = tex.tri[ok]
    np.testing.assert_allclose(rad, scene.emission[t] + scene.albedo[t] * vals[ok], rtol=1e-4, atol=1e-6)


def test_shadow_is_as_sharp_as_the_texels_not_the_patches():
    """A sun straight down over a floor, a 0.5 m cube above it: the shadow edge in the
    lightmap sits within two texels of where geometry puts it, with patches 20x larger."""
    floor = quad((-2, -2, 0), (4, 0, 0), (0, 4, 0))
    cube = solid_box((-0.25, -0.25, 1.0), (0.25, 0.25, 1.5))
    v, t = merge(floor, cube)
    scene = core.Scene(v, t, np.full((len(t), 3), 0.5),
                       lights=[core.SunLight((0, 0, -1), 3.0)])
    r = core.bake(scene, "draft", patch_size=0.4)
    density = 50.0  # 2 cm texels, patches 40 cm
    u = core.unwrap([(v, t[:2])], texels_per_metre=density, padding=2)
    lm = bake_lightmap(r, np.array([0, 1]), u.uv[0], u.chart[0], u.width, u.height)
    p = lm.points
    d = lm.direct.reshape(-1, 3)[lm.texels.pixel][:, 0]
    lit = 3.0 / np.pi
    inside = np.max(np.abs(p[:, :2]), 1)
    assert np.all(d[inside < 0.25 - 2 / density] < 0.01 * lit)
    assert np.all(d[inside > 0.25 + 2 / density] > 0.99 * lit)


@pytest.mark.slow
def test_no_light_leaks_through_a_thin_wall():
    """A closed room split by a 1 cm solid wall; a lamp in one half. No texel of the dark
    half gets more than 1 % of the lit half's mean."""
    room = box((0, 0, 0), (4, 2, 2.5), n=4)
    wall = solid_box((1.995, 0, 0), (2.005, 2, 2.5))
    v, t = merge(room, wall)
    nroom = len(room[1])
    scene = core.Scene(v, t, np.full((len(t), 3), 0.7),
                       lights=[core.PointLight((1.0, 1.0, 1.5), 500.0)])
    r = core.bake(scene, "draft")
    tris = np.arange(nroom)
    vv, tt = scene.vertices, scene.triangles[tris]
    u = core.unwrap([(vv, tt)], texels_per_metre=40, padding=2)
    lm = bake_lightmap(r, tris, u.uv[0], u.chart[0], u.width, u.height)
    tex = lm.texels
    valid = lm.valid.reshape(-1)[tex.pixel]
    h = lm.irradiance.reshape(-1, 3)[tex.pixel].mean(1)
    x = lm.points[:, 0]
    lit = valid & (x < 1.995)
    dark = valid & (x > 2.005)
    assert lit.sum() > 1000 and dark.sum() > 1000
    assert h[dark].max() <= 0.01 * h[lit].mean()
    # the floor, walls and ceiling under the wall itself are inside it: not sampled
    under = (x > 1.995 + 1e-3) & (x < 2.005 - 1e-3)
    assert not valid[under].any()


def bilinear(image, uv):
    """Sample an (H, W, 3) image, row 0 at the bottom, at uv (n, 2) as a GPU does (texel
    centres at (i + 0.5) / W, clamped at the border)."""
    H, W = image.shape[:2]
    x, y = uv[:, 0] * W - 0.5, uv[:, 1] * H - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    out = 0.0
    for dx, dy, w in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)), (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        out = out + w * image[np.clip(y0 + dy, 0, H - 1), np.clip(x0 + dx, 0, W - 1)]
    return out


@pytest.mark.slow
def test_seams_agree_on_both_sides():
    """Cut every Cornell wall into two charts along its diagonal (each triangle its own
    chart). Along each cut, the lightmap read as an engine reads it (bilinear) on one side and
    on the other differs by at most 2 % on average."""
    v, t, a, e, _, _ = cornell_box()
    scene = core.Scene(v, t, a, e)
    r = core.bake(scene, "medium", seed=1)
    walls = np.array([0, 1, 8, 9, 10, 11, 12, 13, 14, 15])  # floor, ceiling, back, left, right
    tt = scene.triangles[walls]
    u = core.unwrap([(v[tt[k]], np.array([[0, 1, 2]])) for k in range(len(walls))], resolution=512, padding=2)
    uv = np.concatenate(u.uv)
    # the "high" preset's samples a texel: the seam itself, not the texels' noise, is measured
    high = core.BakeSettings.from_quality("high")
    lm = bake_lightmap(r, walls, uv, np.arange(len(walls)), 512, 512, gather_rays=high.texel_rays,
                       light_samples=high.texel_light_samples)
    lamp = v[t[e.max(1) > 0]].reshape(-1, 3)
    lamp_centre, lamp_half = 0.5 * (lamp.max(0) + lamp.min(0)), 0.5 * (lamp.max(0) - lamp.min(0)) + 1e-9
    diffs = []
    for k in range(0, len(walls), 2):
        shared = np.intersect1d(tt[k], tt[k + 1])
        assert len(shared) == 2
        p0, p1 = v[shared]
        s = np.linspace(0.02, 0.98, 400)[:, None]
        points = p0 + s * (p1 - p0)
        side = []
        for j in (k, k + 1):
            corners = v[tt[j]]
            # barycentric coordinates of the cut's points in triangle j, then its UVs there
            m = np.stack([corners[1] - corners[0], corners[2] - corners[0]], 1)
            bc = np.linalg.lstsq(m, (points - corners[0]).T, rcond=None)[0].T
            puv = uv[j, 0] + bc[:, :1] * (uv[j, 1] - uv[j, 0]) + bc[:, 1:] * (uv[j, 2] - uv[j, 0])
            side.append(bilinear(lm.irradiance, puv).mean(1))
        lit = np.minimum(*side) > 0.05 * np.mean(side)
        # the ceiling's cut runs under the lamp, whose rim is a 100-fold step in the light
        # itself (the lamp hangs a hair below the ceiling): not a seam, left out
        flat = lamp_half > 1e-6  # the lamp's own plane
        lit &= np.max(np.abs(points - lamp_centre)[:, flat] / lamp_half[flat] - 1, axis=1) > 0.2
        diffs.append(np.abs(side[0] - side[1])[lit] / (0.5 * (side[0] + side[1]))[lit])
    d = np.concatenate(diffs)
    assert len(d) > 1500
    assert d.mean() <= 0.02, (d.mean(), [x.mean() for x in diffs])
    print(f"seam difference: mean {d.mean():.4f}, per wall", [round(float(x.mean()), 4) for x in diffs])


def test_texels_under_a_solid_are_marked_and_filled():
    floor = quad((0, 0, 0), (2, 0, 0), (0, 2, 0), 2, 2)
    block = solid_box((0.5, 0.5, 0.0), (1.0, 1.0, 0.5))
    v, t = merge(floor, block)
    scene = core.Scene(v, t, np.full((len(t), 3), 0.5), sky=1.0)
    r = core.bake(scene, "draft")
    nf = len(floor[1])
    u = core.unwrap([(v, t[:nf])], texels_per_metre=64, padding=2)
    lm = bake_lightmap(r, np.arange(nf), u.uv[0], u.chart[0], u.width, u.height)
    tex = lm.texels
    valid = lm.valid.reshape(-1)[tex.pixel]
    p = lm.points
    under = (p[:, 0] > 0.52) & (p[:, 0] < 0.98) & (p[:, 1] > 0.52) & (p[:, 1] < 0.98)
    away = (np.abs(p[:, 0] - 0.75) > 0.3) | (np.abs(p[:, 1] - 0.75) > 0.3)
    assert not valid[under].any() and valid[away].all()
    assert lm.stats["inside_geometry"] == (~valid).sum()
    # filled from the neighbours, not left black for bilinear filtering to pull in
    assert np.all(lm.irradiance.reshape(-1, 3)[tex.pixel[under]] > 0)


def open_box_on_a_floor():
    """A 2 m floor (two triangles, as the Cornell box's) and an open-bottomed box (0.5 to 1.0
    in x and y, 0.5 m tall) standing on it."""
    floor = quad((0, 0, 0), (2, 0, 0), (0, 2, 0))
    bv, bt = solid_box((0.5, 0.5, 0.0), (1.0, 1.0, 0.5))
    v, t = merge(floor, (bv, bt[[i for i in range(12) if i not in (0, 6)]]))  # no bottom: open underneath
    return v, t, len(floor[1])


def test_a_texel_half_under_an_open_box_is_half_lit():
    """As Cycles bakes a texel: the light over its footprint, so a floor texel whose footprint
    lies partly under an open-bottomed box (dark inside) takes its free part's share of the
    light beside it, not its neighbours' whole light (the Cornell box's blocks are open)."""
    v, t, nf = open_box_on_a_floor()
    scene = core.Scene(v, t, np.full((len(t), 3), 0.5), sky=1.0)
    r = core.bake(scene, "draft", patch_size=0.05, texel_rays=256)
    # texels across the floor's chart (2 m): the wall at x = 0.5 lies 0.125 texel past a
    # texel's centre
    size = 60.5
    uv = (1.5 + scene.vertices[scene.triangles[:nf]][..., :2] / 2.0 * size) / 64
    lm = bake_lightmap(r, np.arange(nf), uv, np.zeros(nf, np.int64), 64, 64)
    tex = lm.texels
    valid = lm.valid.reshape(-1)[tex.pixel]
    h = lm.irradiance.reshape(-1, 3)[tex.pixel].mean(1)
    x, y = lm.points[:, 0], lm.points[:, 1]
    w = 2.0 / size
    # texels along the wall at x = 0.5 (outside x < 0.5), away from the box's corners: d is
    # how far outside the wall each texel's centre lies, in texels
    along = valid & (y > 0.5 + 3 * w) & (y < 1.0 - 3 * w)
    d = (0.5 - x) / w
    straddle = along & (d > 0.02) & (d < 0.23)
    assert straddle.sum() >= 8
    # the footprint is 0.5 texel wide: the part outside the box, 0.5 + 2 d of it, takes the
    # light there, found from the two rows of texels beside it (1 and 2 texels out)
    rows = [h[along & (d > k) & (d < k + 1)].mean() for k in (1, 2)]
    dd = d[straddle]
    centre = (dd + 0.25) / 2  # of the free part, in texels from the wall
    outside = rows[0] + (rows[0] - rows[1]) * (np.mean(d[along & (d > 1) & (d < 2)]) - centre)
    ratio = h[straddle] / ((0.5 + 2 * dd) * outside)
    # (sharing the whole light with the neighbours instead gives about 1.2)
    assert abs(float(np.mean(ratio)) - 1) < 0.05, ratio


def test_a_room_whose_walls_face_out_is_lit_as_one_whose_walls_face_in():
    # a closed room lit by a lamp, its walls and ceiling once facing in and once out (the
    # floor in): from the floor every ray then meets a face's back, and the light per free
    # part (share_indirect) must not turn that into less light
    v, t = box((0, 0, 0), (3, 3, 2.5), n=4)
    floor = np.flatnonzero(v[t][..., 2].max(1) < 1e-9)
    rest = np.setdiff1d(np.arange(len(t)), floor)
    flipped = t.copy()
    flipped[rest] = t[rest][:, ::-1]
    maps = []
    for tt in (t, flipped):
        scene = core.Scene(v, tt, np.full((len(tt), 3), 0.6), lights=[core.PointLight((1.5, 1.5, 2.0), 300.0)])
        r = core.bake(scene, "draft")
        u = core.unwrap([(v, tt[floor])], texels_per_metre=16, padding=2)
        lm = bake_lightmap(r, floor, u.uv[0], u.chart[0], u.width, u.height)
        valid = lm.valid.reshape(-1)[lm.texels.pixel]
        maps.append(lm.indirect.reshape(-1, 3)[lm.texels.pixel][valid].mean())
    assert maps[0] > 0.5 and maps[1] == pytest.approx(maps[0], rel=0.03)


def test_same_seed_same_lightmap(cornell):
    scene, r = cornell
    u = core.unwrap([(scene.vertices, scene.triangles)], resolution=64)
    a = bake_lightmap(r, np.arange(len(scene.triangles)), u.uv[0], u.chart[0], 64, 64, seed=3)
    b = bake_lightmap(r, np.arange(len(scene.triangles)), u.uv[0], u.chart[0], 64, 64, seed=3)
    np.testing.assert_array_equal(a.irradiance, b.irradiance)


def test_cancel_stops_a_lightmap_bake(cornell):
    scene, r = cornell
    u = core.unwrap([(scene.vertices, scene.triangles)], resolution=512)
    with pytest.raises(core.Cancelled):
        bake_lightmap(r, np.arange(len(scene.triangles)), u.uv[0], u.chart[0], 512, 512, cancel=lambda: True)


def _exr_channels(data):
    """Parse our scanline EXR by the format's layout (header attributes, offset table, blocks
    of per-line planes, half or float, uncompressed or ZIP: zlib, then the running byte sum
    less 128 undone, then the two halves of the bytes interleaved again), independently of
    exr_bytes' own code paths."""
    import struct
    import zlib
    assert struct.unpack("<i", data[:4])[0] == 20000630
    pos, attrs = 8, {}
    while data[pos] != 0:
        end = data.index(b"\0", pos)
        name = data[pos:end].decode()
        end2 = data.index(b"\0", end + 1)
        size = struct.unpack("<i", data[end2 + 1:end2 + 5])[0]
        attrs[name] = data[end2 + 5:end2 + 5 + size]
        pos = end2 + 5 + size
    x0, y0, x1, y1 = struct.unpack("<iiii", attrs["dataWindow"])
    w, h = x1 - x0 + 1, y1 - y0 + 1
    kind = np.float16 if struct.unpack("<i", attrs["channels"][2:6])[0] == 1 else np.float32
    lines = {0: 1, 3: 16}[attrs["compression"][0]]
    blocks = -(-h // lines)
    offsets = struct.unpack(f"<{blocks}Q", data[pos + 1:pos + 1 + 8 * blocks])
    img = np.zeros((h, w, 3), np.float32)
    size = np.dtype(kind).itemsize
    for off in offsets:
        first, nbytes = struct.unpack("<ii", data[off:off + 8])
        body = data[off + 8:off + 8 + nbytes]
        n = min(lines, h - first)
        if len(body) < n * 3 * w * size:  # compressed
            d = np.frombuffer(zlib.decompress(body), np.uint8).astype(np.int64)
            d[1:] -= 128
            d = (np.cumsum(d) % 256).astype(np.uint8)
            half = (len(d) + 1) // 2
            raw = np.empty_like(d)
            raw[0::2], raw[1::2] = d[:half], d[half:]
            body = raw.tobytes()
        planes = np.frombuffer(body, kind).reshape(n, 3, w)  # per line B, G, R
        img[first:first + n] = planes[:, ::-1].transpose(0, 2, 1)
    return img[::-1]


def test_image_files_hold_the_values(tmp_path):
    rng = np.random.default_rng(0)
    rgb = (rng.random((37, 53, 3)) * 4).astype(np.float32)
    rgb[0, 0] = 0
    rgb[5:20, 10:50] = 1.25  # a flat run, which ZIP packs
    images.write_exr(tmp_path / "a.exr", rgb)
    np.testing.assert_array_equal(_exr_channels((tmp_path / "a.exr").read_bytes()),
                                  rgb.astype(np.float16).astype(np.float32))
    for half, zipped in ((False, True), (False, False), (True, False)):
        images.write_exr(tmp_path / "b.exr", rgb, half=half, zip_compression=zipped)
        want = rgb.astype(np.float16).astype(np.float32) if half else rgb
        np.testing.assert_array_equal(_exr_channels((tmp_path / "b.exr").read_bytes()), want)
    big = np.full((64, 64, 3), 1e6, np.float32)
    assert _exr_channels(images.exr_bytes(big)).max() == 65504.0  # half's largest, not infinity
    images.write_hdr(tmp_path / "a.hdr", rgb)
    data = (tmp_path / "a.hdr").read_bytes()
    head, body = data.split(b"\n\n", 1)
    dims, px = body.split(b"\n", 1)
    assert dims == b"-Y 37 +X 53"
    e = np.frombuffer(px, np.uint8).reshape(37, 53, 4)[::-1].astype(np.float64)
    back = np.where(e[..., 3:] > 0, (e[..., :3] + 0.5) * 2.0 ** (e[..., 3:] - 136), 0)
    # RGBE shares one exponent per pixel: each channel is exact to 1/256 of the brightest
    assert np.all(np.abs(back - rgb) <= rgb.max(-1, keepdims=True) / 128 + 1e-6)
    px8, scale = images.rgbm(rgb)
    images.write_png(tmp_path / "a.png", px8)
    np.testing.assert_array_equal(images.read_png(tmp_path / "a.png"), px8)
    np.testing.assert_allclose(images.from_rgbm(px8, scale), rgb, rtol=0.05, atol=0.01)
    assert not list(tmp_path.glob("*.tmp*"))


@pytest.mark.slow
def test_unwrapping_leaves_the_caller_free():
    """xatlas holds the GIL for its whole run: unwrap keeps it in a child process,
    so the caller's other threads (Blender's UI) never wait more than half a second."""
    import threading
    import time
    n = 160
    x, y = np.meshgrid(np.linspace(0, 10, n), np.linspace(0, 10, n))
    v = np.stack([x, y, np.sin(3 * x) * np.cos(2 * y)], -1).reshape(-1, 3)
    i = np.arange(n * n).reshape(n, n)
    a, b, c, d = i[:-1, :-1].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel(), i[:-1, 1:].ravel()
    t = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    done = []
    worker = threading.Thread(target=lambda: done.append(core.unwrap([(v, t)], texels_per_metre=30)))
    worker.start()
    gaps, last = [], time.perf_counter()
    while worker.is_alive():
        time.sleep(0.01)
        now = time.perf_counter()
        gaps.append(now - last)
        last = now
    assert done and done[0].uv[0].shape == (len(t), 3, 2)
    assert len(gaps) > 50  # the unwrap took a while ...
    assert max(gaps) < 0.5  # ... and this thread kept running
