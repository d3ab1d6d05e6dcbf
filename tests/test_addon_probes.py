"""Light probes in the real bpy module: baked at a Light Probe Volume's points or the panel's
grid, kept in the .blend, cleared, exported (probes.json, probes.bin), from the command line,
lighting a dynamic object in the preview, and against Cycles' light on small white spheres
at the probe points."""
import json
import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

bpy = pytest.importorskip("bpy")
sys.path.insert(0, os.path.join(ROOT, "addon"))
import standalone  # noqa: E402

from core.formats.probes import TO_GLTF, read_probe_files  # noqa: E402
from core.probes import grid, sh  # noqa: E402
from tests.support.blends import cornell_blend  # noqa: E402

standalone.load_extension()
cli = sys.modules[standalone.MODULE + ".addon.cli"]
scene_probes = sys.modules[standalone.MODULE + ".addon.probes"]
LTS = bpy.app.version < (5, 0, 0)
CENTRE = np.array([0.278, 0.274, 0.28])  # the Cornell box's middle


def _volume(scene, res=(3, 2, 2), scale=0.15):
    data = bpy.data.lightprobes.new("Probe Volume", "VOLUME")
    data.resolution_x, data.resolution_y, data.resolution_z = res
    ob = bpy.data.objects.new("Probe Volume", data)
    scene.collection.objects.link(ob)
    ob.location, ob.scale = CENTRE, (scale, scale, scale)
    ob.rotation_euler = (0.0, 0.0, 0.3)
    bpy.context.view_layer.update()
    return ob


def test_probes_at_a_volumes_points_kept_exported_and_cleared(tmp_path):
    cornell_blend(tmp_path)
    scene = bpy.context.scene
    s = scene.radiosity
    s.quality, s.probes = "draft", "VOLUMES"
    # no volume: refused before any work, nothing written
    with pytest.raises(RuntimeError, match="the scene has none: add one"):
        bpy.ops.radiosity.bake()
    assert scene_probes.STORE not in scene
    assert not any(ob.data.color_attributes for ob in scene.objects if ob.type == "MESH")
    vol = _volume(scene)
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    x, c, inside, grids = scene_probes.stored(scene)
    np.testing.assert_allclose(x, grid.volume_points(np.array(vol.matrix_world), (3, 2, 2)), atol=1e-6)
    assert c.shape == (12, 9, 3) and np.isfinite(c).all() and not inside.any()
    assert grids == [dict(name="Probe Volume", kind="volume", resolution=[3, 2, 2],
                          matrix=np.array(vol.matrix_world).tolist(), first=0, count=12)]
    # the lamp is in the ceiling (+z): every probe gets more light looking up than down
    up = sh.irradiance(c, np.tile([0.0, 0.0, 1.0], (12, 1)))
    down = sh.irradiance(c, np.tile([0.0, 0.0, -1.0], (12, 1)))
    assert np.all(up > 2 * down)
    # saved with the .blend
    path = str(tmp_path / "saved.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path, load_ui=False)
    scene = bpy.context.scene
    np.testing.assert_array_equal(scene_probes.stored(scene)[1], c)
    # exported in the .glb's frame: positions (x, z, -y), the light turned with them
    folder = tmp_path / "set"
    assert bpy.ops.radiosity.export_lightmaps(directory=str(folder)) == {"FINISHED"}  # probes, no lightmaps
    assert {"probes.json", "probes.bin", "scene.glb", "lightmaps.json"} <= set(os.listdir(folder))
    manifest = (folder / "probes.json").read_text()
    assert json.loads(manifest)["count"] == 12 and json.loads(manifest)["grids"][0]["count"] == 12
    xg, cg, inside_g = read_probe_files(manifest, (folder / "probes.bin").read_bytes())
    np.testing.assert_allclose(xg, x @ TO_GLTF.T, atol=1e-6)
    n = np.random.default_rng(1).standard_normal((12, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    np.testing.assert_allclose(sh.irradiance(cg, n @ TO_GLTF.T), sh.irradiance(c, n), rtol=1e-5, atol=1e-6)
    assert json.loads((folder / "lightmaps.json").read_text())["probes"] == "probes.json"
    # Clear takes them, and so does a bake with probes off
    assert bpy.ops.radiosity.clear() == {"FINISHED"}
    assert scene_probes.STORE not in scene
    scene.radiosity.probes = "GRID"
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    assert len(scene_probes.stored(scene)[0]) == 64  # the panel's default grid, 4 x 4 x 4
    scene.radiosity.probes = "NONE"
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    assert scene_probes.STORE not in scene


def test_the_command_line_bakes_a_probe_grid_in_metres(tmp_path, capsys):
    path = cornell_blend(tmp_path)
    scene = bpy.context.scene
    scene.unit_settings.system, scene.unit_settings.scale_length = "METRIC", 0.5  # 1 BU = 0.5 m
    bpy.ops.wm.save_mainfile()
    out = str(tmp_path / "out.blend")
    code = cli.command(["bake", path, "-o", out, "--quality", "draft", "--json",
                     "--probe-grid", "0.05,0.05,0.05,0.25,0.25,0.25,2,1,2"])
    assert code == 0
    done = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert done["probes"] == 4
    bpy.ops.wm.open_mainfile(filepath=out, load_ui=False)
    x = scene_probes.stored(bpy.context.scene)[0]
    np.testing.assert_allclose(x, grid.box_points((0.1, 0.1, 0.1), (0.5, 0.5, 0.5), (2, 1, 2)), atol=1e-6)
    assert cli.command(["bake", path, "-o", out, "--probe-grid", "1,2,3", "--json"]) != 0
    assert "--probe-grid needs" in capsys.readouterr().out


def _square(name, centre, size, normal_towards):
    """A square mesh of side size at centre facing normal_towards (a unit axis)."""
    n = np.asarray(normal_towards, float)
    a = np.cross(n, [0.0, 0.0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    h = size / 2
    verts = [tuple(centre + h * (sa * a + sb * b)) for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts, [], [(0, 1, 2, 3)])
    ob = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def test_a_dynamic_object_is_left_out_of_the_bake_and_lit_by_the_probes_in_the_preview(tmp_path):
    cornell_blend(tmp_path)
    scene = bpy.context.scene
    s = scene.radiosity
    s.quality, s.probes = "draft", "GRID"
    s.probe_min, s.probe_max, s.probe_resolution = CENTRE - 0.1, CENTRE + 0.1, (2, 2, 2)
    prop = _square("Prop", CENTRE, 0.04, (0.0, -1.0, 0.0))
    mat = bpy.data.materials.new("prop")
    mat.use_nodes = True
    bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    bsdf.inputs["Base Color"].default_value = (0.5, 0.5, 0.5, 1.0)
    prop.data.materials.append(mat)
    prop.radiosity_dynamic = True
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    assert len(prop.data.color_attributes) == 0  # not baked
    x, c, inside, _ = scene_probes.stored(scene)
    # the probes do not see it: equal to a bake without the prop
    prop.hide_render = True
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    np.testing.assert_allclose(scene_probes.stored(scene)[1], c, rtol=1e-9, atol=1e-12)
    prop.hide_render = False
    # the preview, looking at the prop square on: albedo x the probes' light at its normal / pi
    cam_data = bpy.data.cameras.new("Front")
    cam_data.type, cam_data.ortho_scale = "ORTHO", 0.02
    cam = bpy.data.objects.new("Front", cam_data)
    scene.collection.objects.link(cam)
    cam.location = CENTRE + np.array([0.0, -0.2, 0.0])
    cam.rotation_euler = (np.pi / 2, 0.0, 0.0)  # looking along +y
    scene.camera = cam
    r = scene.render
    r.engine, r.resolution_x, r.resolution_y, r.resolution_percentage = "RADIOSITY_PREVIEW", 16, 16, 100
    r.image_settings.file_format, r.image_settings.color_depth = "OPEN_EXR", "32"
    r.filepath = str(tmp_path / "prop.exr")
    assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
    img = bpy.data.images.load(r.filepath)
    px = np.empty(16 * 16 * 4, np.float32)
    img.pixels.foreach_get(px)
    shown = px.reshape(16, 16, 4)[..., :3].reshape(-1, 3).mean(0)
    # at the grid's centre the eight probes weigh alike
    want = 0.5 * sh.irradiance(c.mean(0), [[0.0, -1.0, 0.0]])[0] / np.pi
    np.testing.assert_allclose(shown, want, rtol=0.02)


@pytest.mark.slow
@pytest.mark.cycles
@pytest.mark.skipif(LTS, reason="the Cycles comparison runs on Blender 5.0")
def test_probes_against_cycles_on_small_white_spheres():
    """Eight probes in the Cornell box (medium) against Cycles' DIFFUSE bake (direct +
    indirect, no colour: E/pi; 1024 samples) of a 5 mm matte sphere at each, per vertex:
    the sphere's mean within 5 % (measured at most 2.8 %); over the sphere's normals, the
    SH against Cycles' light projected on the same nine terms within 5 % RMS of the mean
    (measured 1.2 to 3.5 %); against Cycles' light itself no further from it than those
    nine terms can come (their fit leaves 8 to 10 % RMS: what L2 cannot hold) plus 3 %."""
    from tests.support.cycles_reference import converged_cycles
    bpy.ops.wm.open_mainfile(filepath=os.path.join(ROOT, "sample_blends", "cornell_box.blend"), load_ui=False)
    scene = bpy.context.scene
    s = scene.radiosity
    s.quality, s.probes = "medium", "GRID"
    s.probe_min, s.probe_max, s.probe_resolution = (0.1, 0.1, 0.1), (0.45, 0.45, 0.45), (2, 2, 2)
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    x, c, _, _ = scene_probes.stored(scene)
    mat = bpy.data.materials.new("probe_white")
    mat.use_nodes = True
    bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    bsdf.inputs["Base Color"].default_value = (0.8, 0.8, 0.8, 1.0)
    bsdf.inputs["Roughness"].default_value = 1.0
    spheres = []
    for p in x:
        bpy.ops.mesh.primitive_uv_sphere_add(radius=0.005, location=p, segments=24, ring_count=12)
        ob = bpy.context.object
        ob.data.materials.append(mat)
        ob.data.color_attributes.new("Cycles", "FLOAT_COLOR", "POINT")
        ob.data.attributes.active_color = ob.data.color_attributes["Cycles"]
        spheres.append(ob)
    for ob in scene.objects:
        ob.select_set(ob in spheres)
    bpy.context.view_layer.objects.active = spheres[0]
    converged_cycles(scene, 1024)
    bake = scene.render.bake
    bake.use_pass_direct = bake.use_pass_indirect = True
    bake.use_pass_color = False
    assert bpy.ops.object.bake(type="DIFFUSE", target="VERTEX_COLORS") == {"FINISHED"}
    for k, ob in enumerate(spheres):
        m = ob.data
        nv = len(m.vertices)
        ref = np.empty(nv * 4, np.float32)
        m.color_attributes["Cycles"].data.foreach_get("color", ref)
        ref = ref.reshape(-1, 4)[:, :3].astype(np.float64)
        normals = np.empty(nv * 3, np.float32)
        m.vertices.foreach_get("normal", normals)
        normals = normals.reshape(-1, 3).astype(np.float64)
        ours = sh.irradiance(c[k], normals) / np.pi
        mean = ref.mean(0)
        np.testing.assert_allclose(ours.mean(0), mean, rtol=0.05)
        area = np.zeros(nv)
        for poly in m.polygons:
            area[list(poly.vertices)] += poly.area / len(poly.vertices)
        w = np.sqrt(area / area.mean())[:, None]
        terms = sh.basis(normals) * sh.COSINE_LOBE / np.pi
        fit = terms @ np.linalg.lstsq(terms * w, ref * w, rcond=None)[0]
        to_fit, to_ref, floor = (np.sqrt(np.mean(((a - b) / mean) ** 2)) for a, b in
                                 ((ours, fit), (ours, ref), (fit, ref)))
        assert to_fit <= 0.05, (k, to_fit)
        assert to_ref <= floor + 0.03, (k, to_ref, floor)
