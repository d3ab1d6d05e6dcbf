"""Large and finely meshed scenes: a fine mesh's near field follows its own triangles, not
the preset's patch size, and the passes split into chunks and threads give the same answer
as one pass."""
import numpy as np

import core
from core.common import contact as contact_mod
from core.common.emitters import NEAR_RADII, Emitters, near_points, point_triangle_distance
from core.common.rays import RayCaster
from core.common.topology import interior_backs
from core.radiosity import direct, refine
from core.radiosity import pressed as pressed_mod
from core.radiosity.corners import NEAR_CORNER_HEIGHTS
from core.radiosity.patches import WIDTH_EDGES, Patches
from core.radiosity.transport import FEWEST_RAYS, side_rays
from tests.support.shapes import box, merge, quad


def _fine_room(n=16):
    """A 4 x 4 x 3 m room of n x n quads a face, lit by a panel 1 cm under its ceiling, with
    a block on its floor (so it has shadow edges and a footprint)."""
    room = box((0, 0, 0), (4, 4, 3), n, inward=True)
    lamp = quad((1.6, 1.6, 2.99), (0, 0.8, 0), (0.8, 0, 0), 4, 4)  # faces down
    block = box((0.8, 0.8, 0), (1.6, 1.6, 0.9), 4, inward=False)
    v, t = merge(room, lamp, block)
    emission = np.zeros((len(t), 3))
    emission[len(room[1]):len(room[1]) + len(lamp[1])] = 8.0
    return core.Scene(v, t, np.full((len(t), 3), 0.6), emission)


def test_a_fine_mesh_under_a_large_patch_size_bakes_as_under_its_own():
    """A mesh finer than the patch size is one patch a triangle whatever the size; the
    lengths the near field and the corners' gap test go by are then the triangles' own
    (WIDTH_EDGES x their longest edge), so a patch size of 100 m (what a preset's patch
    count gives over a whole level of such rooms) bakes like one just over that length. With
    the patch size itself as the length, every corner of the room (1875 of 1909) would take
    a gap's gather and every gather hit across it would be followed."""
    scene = _fine_room()
    # a patch size just over WIDTH_EDGES x the longest edge: still one patch a triangle, and
    # the same near-field length as under 100 m
    own_size = WIDTH_EDGES * np.sqrt(2) * 4 / 16 * 1.01
    own = core.bake(scene, "draft", patch_size=own_size)
    large = core.bake(scene, "draft", patch_size=100.0)
    assert large.stats["patches"] == own.stats["patches"]
    gathering = [int(r._transport.cedge.sum()) for r in (own, large)]
    corners = len(large._transport.cpoint)
    assert gathering[1] < 0.5 * corners, gathering
    assert gathering[1] <= 1.25 * gathering[0], gathering
    assert large.stats["rays"] <= 1.25 * own.stats["rays"], (own.stats["rays"], large.stats["rays"])
    # and the light is the same to within the draft's noise
    a, b = own.corner_radiance.mean(0), large.corner_radiance.mean(0)
    np.testing.assert_allclose(b, a, rtol=0.03)


def test_a_fine_mesh_casts_the_presets_rays_per_area():
    """Patches far under the preset's area cast rays in proportion to it (transport.side_rays),
    each row of F weighted by its own count: a furnace (a closed box emitting 1 everywhere
    with albedo 0.5) of 19200 triangles comes out 2 as a coarse one does, and a fine
    room's light is what it is with every side casting the preset's rays."""
    from tests.support.shapes import box as closed_box
    v, t = closed_box((0, 0, 0), (1, 1, 1), n=40)
    furnace = core.Scene(v, t, np.full((len(t), 3), 0.5), np.ones((len(t), 3)))
    r = core.bake(furnace, "draft", tolerance=1e-6)
    # each side 1/40^2 / 2 of the box's face against the preset's 6 / 1500: 32 rays, not 128
    assert set(r._transport.side_rays[r._transport.active].tolist()) == {32}
    # each side's F row and sky share add up to 1 over its own rays, not over the preset's:
    # 2 on the whole to the solve's tolerance, and each patch within draft's noise (0.8 %
    # RMS with these rays, 0.2 % with 128)
    P = r.patch_radiance[:, 0]
    assert abs(P.mean() / 2.0 - 1) < 1e-3, P.mean()
    assert np.all(np.abs(P / 2.0 - 1) < 0.05), (P.min(), P.max())

    # a patch size over every triangle's edges: one cell a triangle, the room's at a ninth
    # of the size's area, so 32 rays a side; with 4 x the rays a patch, 128, as the preset's
    scene = _fine_room(n=40)
    few = core.bake(scene, "draft", patch_size=0.3)
    every = core.bake(scene, "draft", patch_size=0.3, rays_per_patch=512)
    room = np.repeat(few.patch_triangle < 12 * 40 * 40, 2)
    assert few.stats["patches"] == every.stats["patches"]  # refined ones included
    assert set(few._transport.side_rays[room].tolist()) == {32}
    assert set(every._transport.side_rays[room].tolist()) == {128}
    lit = every.patch_radiance.mean(1).max(1) > 0
    for side in (0, 1):
        a, b = every.patch_radiance[lit, side].mean(0), few.patch_radiance[lit, side].mean(0)
        np.testing.assert_allclose(b, a, rtol=0.03)


def test_side_rays_follow_the_area_down_to_the_fewest():
    """N at half the preset's patch area and above, then halved with the area, never below
    FEWEST_RAYS x N nor the probe rays."""
    got = side_rays(np.array([1.0, 0.5, 0.3, 0.2, 0.1, 0.05, 1e-6]), 128, 1.0)
    assert got.tolist() == [128, 128, 128, 64, 32, 16, 16]
    assert side_rays(np.array([1e-6]), 16, 1.0).tolist() == [16]  # the probes
    assert side_rays(np.array([1e-6]), 2048, 1.0).tolist() == [int(2048 * FEWEST_RAYS)]


def test_a_fine_mesh_takes_fewer_contact_points_and_finds_its_footprints():
    """A fine mesh's cells under half the preset's patch area take fewer contact points
    (patches.per_area) and still find what every patch's full count finds: a block standing
    off the floor's grid presses its footprint's area to within 2 %."""
    floor = quad((0, 0, 0), (4, 0, 0), (0, 4, 0), 40, 40)
    lo, hi = np.array([0.83, 0.87, 0.0]), np.array([1.61, 1.55, 0.5])
    v, t = merge(floor, box(lo, hi, 3, inward=False))
    scene = core.Scene(v, t, sky=1.0)
    caster = RayCaster(scene)
    contact = contact_mod.Contact(scene, caster.eps)
    patches = Patches(scene, 0.3)
    on_floor = patches.tri < len(floor[1])
    footprint = np.prod((hi - lo)[:2])
    cell_area = scene.area  # one cell a triangle
    for patch_area in (None, 0.045):
        free = pressed_mod.free_fraction(contact, patches, cell_area=cell_area, patch_area=patch_area)
        pressed_area = np.sum((1 - free[on_floor]) * patches.area[on_floor])
        assert abs(pressed_area / footprint - 1) < 0.02, (patch_area, pressed_area, footprint)


def test_points_near_emitters_are_found_as_by_testing_every_pair():
    """near_points bins the points in a grid; what it finds is what testing every point
    against every emitter triangle finds."""
    rng = np.random.default_rng(4)
    panels = [quad((x, y, 2.9), (0, 0.5, 0), (0.5, 0, 0)) for x in (0.5, 3.0, 7.5) for y in (1.0, 6.0)]
    floor = quad((0, 0, 0), (9, 0, 0), (0, 8, 0), 4, 4)
    v, t = merge(floor, *panels)
    emission = np.zeros((len(t), 3))
    emission[len(floor[1]):] = 5.0
    scene = core.Scene(v, t, np.full((len(t), 3), 0.5), emission)
    emitters = Emitters(scene)
    x = rng.uniform([0, 0, 2.0], [9, 8, 3.2], (4000, 3))
    normal = np.tile([0.0, 0.0, 1.0], (len(x), 1))
    normal[::3] = [1.0, 0.0, 0.0]
    radius = rng.uniform(0.02, 0.3, len(x))
    found = near_points(scene, x, radius, normal, emitters)
    grazing = near_points(scene, x, radius, normal, emitters, NEAR_CORNER_HEIGHTS)
    want = np.zeros(len(x), bool)
    want_grazing = np.zeros(len(x), bool)
    for e in emitters.tris:
        a, b, c = scene.vertices[scene.triangles[e]]
        d = point_triangle_distance(x, a, b, c)
        facing = np.abs(normal @ scene.normal[e]) > 0.5
        height = np.abs((x - a) @ scene.normal[e])
        near = (d < NEAR_RADII * radius) & facing & (height > 1e-3 * radius)
        want |= near
        want_grazing |= near & (d < NEAR_CORNER_HEIGHTS * height)
    assert want.sum() > 100
    assert 0 < want_grazing.sum() < want.sum()
    np.testing.assert_array_equal(found, want)
    np.testing.assert_array_equal(grazing, want_grazing)


def test_contact_and_gap_probes_give_one_answer_in_any_chunks(monkeypatch):
    """The contact test and the gaps' probes run in chunks on threads; the chunks' size and
    the threads change nothing (each chunk of probes draws its numbers where one pass would)."""
    scene = _fine_room()
    caster = RayCaster(scene)
    patches = Patches(scene, 0.4)
    points = patches.corners.mean(1)
    whole = contact_mod.Contact(scene, caster.eps, threads=1).pressed(patches.tri, points)
    monkeypatch.setattr(contact_mod, "CHUNK", 97)
    parts = contact_mod.Contact(scene, caster.eps, threads=2).pressed(patches.tri, points)
    assert whole.sum() > 0
    np.testing.assert_array_equal(parts, whole)

    back = ~interior_backs(scene)
    rng_a, rng_b = np.random.default_rng(9), np.random.default_rng(9)
    one = refine.gap_splits(scene, caster, patches, back, rng_a, threads=1)
    monkeypatch.setattr(direct, "CHUNK_RAYS", 50 * refine.PROBES)
    many = refine.gap_splits(scene, caster, patches, back, rng_b, threads=2)
    assert np.any(one[0] > 1)
    np.testing.assert_array_equal(many[0], one[0])
    assert many[1] == one[1]
    # both generators end in the same place
    assert rng_a.random() == rng_b.random()


def test_near_points_with_no_points_or_one():
    """The grid copes with the degenerate inputs: no points, and a single point."""
    v, t = quad((0, 0, 1), (0, 1, 0), (1, 0, 0))
    scene = core.Scene(v, t, np.full((len(t), 3), 0.5), np.full((len(t), 3), 3.0))
    emitters = Emitters(scene)
    assert near_points(scene, np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3)), emitters).shape == (0,)
    one = near_points(scene, np.array([[0.5, 0.5, 0.9]]), np.array([0.1]), np.array([[0, 0, 1.0]]), emitters)
    assert one.tolist() == [True]
