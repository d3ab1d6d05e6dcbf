"""Real geometry: smooth shading and custom normals against converged Cycles bakes, and faces
pressed against another surface (a box on a floor, against a wall), which take no light, and
walls back to back, which keep theirs."""
import os
import sys

import numpy as np
import pytest

import core
from tests.support.shapes import box, merge, quad, solid_box

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _box_on_floor_and_wall():
    """A floor, a wall behind it, a box standing on the floor and a second one pushed against
    the wall (all closed, outward faces), under a sky."""
    floor = quad((-2, -2, 0), (4, 0, 0), (0, 4, 0))
    wall = quad((-2, 1, 0), (4, 0, 0), (0, 0, 2))  # faces -y, into the room
    standing = solid_box((-1.0, -0.5, 0.0), (-0.4, 0.1, 0.6))
    pushed = solid_box((0.4, 0.6, 0.5), (1.0, 1.0, 0.9))  # its +y face lies on the wall
    v, t = merge(floor, wall, standing, pushed)
    return core.Scene(v, t, np.full((len(t), 3), 0.6), sky=1.0)


def _pressed_faces(scene):
    """Triangles lying flat on another surface, facing it: the standing box's bottom and the
    pushed box's back."""
    c = scene.vertices[scene.triangles].mean(1)
    n = scene.normal
    bottom = (n[:, 2] < -0.99) & (np.abs(c[:, 2]) < 1e-9)
    back = (n[:, 1] > 0.99) & (np.abs(c[:, 1] - 1.0) < 1e-9)
    return bottom | back


def test_pressed_faces_take_no_light_and_the_rest_keeps_it():
    scene = _box_on_floor_and_wall()
    pressed = _pressed_faces(scene)
    assert pressed.sum() == 4
    r = core.bake(scene, "draft")
    assert np.all(r.corner_irradiance[pressed] == 0)
    assert np.all(r.triangle_irradiance[pressed] == 0)
    # every face open to the sky still sees a good part of it
    c = scene.vertices[scene.triangles].mean(1)
    top = scene.normal[:, 2] > 0.99
    assert np.all(r.triangle_irradiance[top & (c[:, 2] > 0.5)].mean(1) > 0.3)
    # the floor's own corners, far from the box, are lit
    floor_tris = np.flatnonzero((scene.normal[:, 2] > 0.99) & (np.abs(c[:, 2]) < 1e-9))
    assert np.all(r.corner_irradiance[floor_tris].mean(-1) > 0.1)


def test_walls_back_to_back_take_their_rooms_light():
    """Two rooms side by side, each a box facing in, lit by a panel under its ceiling's
    middle: where they meet, the two walls lie back to back on one plane, which the contact
    test alone takes for a face pressed on another. Each takes its own room's light: by the
    room's mirror symmetry, as much as the room's outer wall across from it."""
    rooms = [box((x, 0, 0), (x + 2, 2, 2), 4, inward=True) for x in (0.0, 2.0)]
    lamps = [quad((x + 0.7, 0.7, 1.99), (0, 0.6, 0), (0.6, 0, 0)) for x in (0.0, 2.0)]  # face down
    v, t = merge(*rooms, *lamps)
    emission = np.zeros((len(t), 3))
    emission[-4:] = 10.0
    scene = core.Scene(v, t, np.full((len(t), 3), 0.6), emission)
    r = core.bake(scene, "draft")
    c = scene.vertices[scene.triangles].mean(1)
    n = scene.normal
    wall = np.abs(n[:, 0]) > 0.99
    shared = wall & (np.abs(c[:, 0] - 2.0) < 1e-9)
    outer = wall & ((np.abs(c[:, 0]) < 1e-9) | (np.abs(c[:, 0] - 4.0) < 1e-9))
    assert shared.sum() == outer.sum() == 64
    assert r._transport.active[0::2][np.isin(r.patch_triangle, np.flatnonzero(shared))].all()
    got = [r.corner_irradiance[m].mean() for m in (shared, outer)]
    assert got[1] > 0.05
    assert abs(got[0] / got[1] - 1) < 0.03, got


def test_pressed_texels_are_dark_in_the_lightmap():
    scene = _box_on_floor_and_wall()
    pressed = np.flatnonzero(_pressed_faces(scene))
    r = core.bake(scene, "draft")
    tris = np.arange(len(scene.triangles))
    u = core.unwrap([(scene.vertices, scene.triangles)], texels_per_metre=32, padding=2)
    lm = core.bake_lightmap(r, tris, u.uv[0], u.chart[0], u.width, u.height)
    tex = lm.texels
    h = lm.irradiance.reshape(-1, 3)[tex.pixel].mean(1)
    on_pressed = np.isin(tex.tri, pressed)
    assert on_pressed.sum() > 50
    assert np.all(h[on_pressed] == 0)
    on_top = np.isin(tex.tri, np.flatnonzero(scene.normal[:, 2] > 0.99)) & ~on_pressed
    assert np.median(h[on_top]) > 0.3


def test_a_patch_pressed_in_part_takes_the_light_of_its_free_part():
    """A floor of two triangles, one patch each, under a sky of 1, with a slab 1 mm thin lying
    on its half x < 0.5 (a quarter of one triangle, three quarters of the other): the floor's
    free part sees (nearly) the whole sky, so the corners out in the open read about 1 from
    the patches, not the share of each left free (0.75 and 0.25); the triangles' own means
    over their whole area are those shares."""
    floor = quad((0, 0, 0), (1, 0, 0), (0, 1, 0))
    slab = solid_box((-0.2, -0.2, 0.0), (0.5, 1.2, 0.001))
    v, t = merge(floor, slab)
    scene = core.Scene(v, t, np.full((len(t), 3), 0.5), sky=1.0)
    # rays enough that where they start covers a quarter of a triangle to within 1 %
    r = core.bake(scene, "medium", patch_size=2.0, refine_gaps=False, rays_per_patch=4096)
    open_corner = scene.vertices[scene.triangles[:2]][..., 0] > 0.99
    h = r.corner_irradiance[:2][open_corner].mean(-1)
    assert np.all(h > 0.95), h
    assert np.all(h < 1.02), h
    area_mean = r.triangle_irradiance[:2].mean(1)
    np.testing.assert_allclose(area_mean, [0.75, 0.25], rtol=0.05)


def test_a_point_resting_on_the_floor_takes_no_light_there():
    """A squat double pyramid standing on its lower tip, its faces there 3 degrees off the
    floor (a hoof): the corners at that tip start their rays under the floor unless they
    count as pressed; they take no light, and the corners around it keep theirs."""
    rim = 0.3 * np.tan(np.radians(3.0))
    tip = np.array([[0, 0, 0], [0.3, 0, rim], [0, 0.3, rim], [-0.3, 0, rim], [0, -0.3, rim], [0, 0, 0.3]], float)
    faces = np.array([[0, 2, 1], [0, 3, 2], [0, 4, 3], [0, 1, 4], [5, 1, 2], [5, 2, 3], [5, 3, 4], [5, 4, 1]])
    floor = quad((-2, -2, 0), (4, 0, 0), (0, 4, 0), 4, 4)
    v, t = merge(floor, (tip, faces))
    scene = core.Scene(v, t, np.full((len(t), 3), 0.5), sky=1.0)
    r = core.bake(scene, "draft")
    oct_tris = np.arange(len(floor[1]), len(t))
    lower = oct_tris[:4]  # the faces round the bottom tip, corner 0 at the tip
    assert np.all(r.corner_irradiance[lower, 0] == 0)
    assert np.all(r.corner_irradiance[lower, 1:].mean(-1) > 0.05)


def test_a_spot_lights_its_cone_edge_through_its_sphere():
    """At a point right on a sharp spot's cone edge, half of the light's sphere (as seen from
    there) lies inside the cone: Cycles takes the cone's angle from the sampled point of the
    sphere, so the point gets about half the light it would get just inside."""
    h, size = 2.0, np.radians(60)
    spot = core.SpotLight((0, 0, h), (0, 0, -1), 100.0, size, spot_blend=0.0, radius=0.1)
    edge = h * np.tan(size / 2)
    x = np.array([[edge, 0, 0], [0.5 * edge, 0, 0]])
    rng = np.random.default_rng(0)
    k = 20000
    g = [spot.sample(np.repeat(x[i:i + 1], k, 0), np.tile([[0, 0, 1.0]], (k, 1)), rng.random((k, 3)))[0].mean()
         for i in range(2)]
    # the inside point's value scaled to the edge point's distance and cosine
    d_in, d_edge = np.hypot(h, 0.5 * edge), np.hypot(h, edge)
    full = g[1] * (h / d_edge) / (h / d_in) * (d_in ** 2 + 0.01) / (d_edge ** 2 + 0.01)
    assert g[0] / full == pytest.approx(0.5, abs=0.05)


def test_corner_normals_are_checked():
    floor = quad((0, 0, 0), (1, 0, 0), (0, 1, 0))
    v, t = floor
    with pytest.raises(ValueError, match="corner_normals"):
        core.Scene(v, t, sky=1.0, corner_normals=np.zeros((len(t), 3)))
    with pytest.raises(ValueError, match="NaN"):
        core.Scene(v, t, sky=1.0, corner_normals=np.full((len(t), 3, 3), np.nan))
    # normals equal to the faces' say nothing new; ones on a face's back are replaced by it
    flat = core.Scene(v, t, sky=1.0, corner_normals=np.tile([0.0, 0.0, 2.0], (len(t), 3, 1)))
    assert flat.shading_normal is None
    back = core.Scene(v, t, sky=1.0, corner_normals=np.tile([0.0, 0.6, -0.8], (len(t), 3, 1)))
    assert back.shading_normal is None


def test_a_tilted_shading_normal_weights_the_light_by_its_own_cosine():
    """A plane under a sun straight above whose corner normals all lean 60 degrees: its
    corners receive the sun by cos 60 (Cycles weights light objects by the shading normal)."""
    v, t = quad((-1, -1, 0), (2, 0, 0), (0, 2, 0))
    lean = np.tile([np.sin(np.radians(60)), 0.0, np.cos(np.radians(60))], (len(t), 3, 1))
    sun = core.SunLight((0, 0, -1), 2.0)
    flat = core.bake(core.Scene(v, t, np.zeros((len(t), 3)), lights=[sun]), "draft")
    tilted = core.bake(core.Scene(v, t, np.zeros((len(t), 3)), lights=[sun], corner_normals=lean), "draft")
    np.testing.assert_allclose(flat.corner_irradiance, 2.0 / np.pi, rtol=1e-6)
    np.testing.assert_allclose(tilted.corner_irradiance, 2.0 / np.pi * 0.5, rtol=1e-6)
    # and so do its texels
    u = core.unwrap([(v, t)], resolution=32, padding=2)
    lm = core.bake_lightmap(tilted, np.arange(len(t)), u.uv[0], u.chart[0], u.width, u.height)
    np.testing.assert_allclose(lm.irradiance[lm.valid], 2.0 / np.pi * 0.5, rtol=1e-5)


bpy = pytest.importorskip("bpy")
if bpy.app.version < (5, 0, 0):
    pytest.skip("the Cycles references are Blender 5.0's", allow_module_level=True)
sys.path.insert(0, os.path.join(ROOT, "addon"))
import standalone  # noqa: E402

from tests.support.agreement import loop_colours  # noqa: E402
from tests.support.geometry_scenes import build  # noqa: E402

standalone.load_extension()


def _against_cycles(name, tmp_path, quality="medium"):
    """Bake scene `name` (tests/support/geometry_scenes.py) through the extension: per mesh
    (ours, Cycles' mean of two seeds) COMBINED per loop."""
    ref = np.load(os.path.join(ROOT, "tests", "data", f"geometry_{name}_vertex.npz"))
    bpy.ops.wm.open_mainfile(filepath=str(build(name, tmp_path / f"{name}.blend")), load_ui=False)
    bpy.context.scene.radiosity.quality = quality
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    return {ob.name: (loop_colours(ob), 0.5 * (ref[f"a/{ob.name}"] + ref[f"b/{ob.name}"]))
            for ob in bpy.context.scene.objects if ob.type == "MESH"}


@pytest.mark.cycles
@pytest.mark.slow
def test_smooth_shading_agrees_with_cycles(tmp_path):
    """A smooth UV sphere, a smooth low-poly column (normals 45 degrees off its faces at the
    rims) and a box with per-vertex custom normals (55 degrees off) on a floor, against
    Cycles' 2048-sample COMBINED bakes (tests/make_geometry_references.py). Measured at
    medium: object means within 0.4 % (sphere), 0.5 % (column), 2.6 % (box: its corners at
    the floor read the floor's patches beside them), 0.1 % (floor); the sphere's corners
    5.0 % RMS, the column's 4.2 % (93 % with face normals), the box's 9.7 % (68 %)."""
    meshes = _against_cycles("smooth_shapes", tmp_path)
    bounds = {"floor": 0.01, "sphere": 0.02, "column": 0.02, "box": 0.05}
    for name, (ours, cyc) in meshes.items():
        ratio = ours.mean(0) / cyc.mean(0)
        assert np.all(np.abs(ratio - 1) < bounds[name]), (name, ratio)
    for name, bound in (("sphere", 0.07), ("column", 0.08), ("box", 0.14)):
        ours, cyc = meshes[name]
        lit = cyc.mean(1) > 0.02 * cyc.mean()
        rms = np.sqrt((((ours - cyc)[lit] / cyc[lit]) ** 2).mean())
        assert rms < bound, (name, rms)
    # the faces standing on the floor (the column's and the box's bottoms) and the floor's
    # corners under them: black in Cycles, and in ours
    for name in ("column", "box", "floor"):
        ours, cyc = meshes[name]
        dark = cyc.mean(1) < 1e-3 * cyc.mean()
        assert dark.sum() >= 4
        assert np.all(ours[dark] == 0), name


# per scene: (bound on every object's mean ratio - 1; the quality its lightmap is held to 3 %
# RMS at, or None). Measured (docs/ACCURACY.md, bench.geometry): every object within 1.8 %
# at medium (panel_gap's ceiling; the rest within 1 %); lightmaps at medium box_contacts
# 0.5 %, slot 1.3 %, frame_gap 3.7 %, panel_gap 4.6 % (its reference's own noise 5.5 %), and
# at high frame_gap 2.9 %, panel_gap 2.5 %
CONTACT_AND_GAP = {
    "box_contacts": (0.02, "medium"),
    "panel_gap": (0.02, "high"),
    "frame_gap": (0.02, "high"),
    "book_on_table": (0.02, None),
    "slot": (0.02, "medium"),
    "walls_on_grid": (0.02, None),
    "real_model": (0.02, None),
}
# the corners' RMS over the whole scene, the reference's noise taken out, within 4 %: the
# sample scenes measure 1.3-2.8 % at medium (agreement.corner_rms), the gap and contact
# scenes 1.4-3.5 % (panel_gap and frame_gap the highest)
SAMPLE_SCENES_RMS = 0.04


@pytest.mark.cycles
@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CONTACT_AND_GAP))
def test_contact_and_gap_scenes_agree_with_cycles(name, tmp_path):
    from bench.geometry import lightmap_figures, vertex_figures
    bound, lightmap_quality = CONTACT_AND_GAP[name]
    figures = vertex_figures(name, "medium", str(tmp_path))
    for obj, f in figures["objects"].items():
        if obj == "(all)":
            continue
        assert abs(f["ratio"] - 1) < bound, (obj, f["ratio"])
        # what Cycles leaves (nearly) black, faces lying on another one or deep in a gap, is
        # within 1 % of the scene's mean of Cycles' value in ours
        if f["contact"]:
            assert abs(f["ours_at_contact"] - f["cycles_at_contact"]) < 0.01 * figures["scene_mean"], obj
    assert figures["objects"]["(all)"]["rms_less_noise"] < SAMPLE_SCENES_RMS, figures["objects"]["(all)"]
    if lightmap_quality is not None:
        lm = lightmap_figures(name, lightmap_quality, str(tmp_path))
        assert lm["rms"] < 0.03, lm["rms"]


@pytest.mark.parametrize("name", ["cornell_box", "cornell_spheres", "lamp_room", "window_room"])
def test_every_sample_scene_has_a_camera(name):
    """So `radiosity render` and F12 work on every sample out of the box."""
    bpy.ops.wm.open_mainfile(filepath=os.path.join(ROOT, "sample_blends", f"{name}.blend"), load_ui=False)
    cam = bpy.context.scene.camera
    assert cam is not None and cam.type == "CAMERA"
