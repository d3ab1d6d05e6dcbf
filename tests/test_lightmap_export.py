"""Lightmaps through the extension in the real bpy module: bake, clear, reuse, CLI, export
(files read back by Blender's own image loader and glTF importer), a real web client
(three.js in headless Chromium), and agreement with a Cycles bake of the same atlas."""
import json
import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
bpy = pytest.importorskip("bpy")
sys.path[:0] = [os.path.join(ROOT, "addon"), os.path.join(ROOT, "tests", "web")]
import standalone  # noqa: E402

LTS = bpy.app.version < (5, 0, 0)
if LTS:
    import tempfile
    sys.path.insert(0, ROOT)
    from sample_blends import make_samples  # noqa: E402
    _lts = tempfile.mkdtemp(prefix="radiosity-lts-")
    CORNELL, LAMP = os.path.join(_lts, "cornell_box.blend"), os.path.join(_lts, "lamp_room.blend")
    make_samples.cornell(CORNELL)
    make_samples.lamp_room(LAMP)
else:
    CORNELL = os.path.join(ROOT, "sample_blends", "cornell_box.blend")
    LAMP = os.path.join(ROOT, "sample_blends", "lamp_room.blend")

EXT = standalone.load_extension()
cli = sys.modules[standalone.MODULE + ".addon.cli"]
job_mod = sys.modules[standalone.MODULE + ".addon.job"]
from core.formats import glb, images  # noqa: E402  (the same modules the extension bundles)


def open_blend(path, resolution=128, quality="draft"):
    bpy.ops.wm.open_mainfile(filepath=path, load_ui=False)
    s = bpy.context.scene.radiosity
    s.target, s.lightmap_size, s.lightmap_resolution, s.quality = "LIGHTMAP", "RESOLUTION", resolution, quality
    return bpy.context.scene


def meshes(scene):
    return [ob for ob in scene.objects if ob.type == "MESH"]


def uv_of(mesh, name):
    uv = np.empty(len(mesh.loops) * 2, np.float32)
    mesh.uv_layers[name].uv.foreach_get("vector", uv)
    return uv.reshape(-1, 2)


def tree_state(mat):
    nt = mat.node_tree
    return (sorted(n.name for n in nt.nodes),
            sorted((k.from_node.name, k.from_socket.identifier, k.to_node.name, k.to_socket.identifier)
                   for k in nt.links))


def image_pixels(image):
    w, h = image.size
    px = np.empty(w * h * 4, np.float32)
    image.pixels.foreach_get(px)
    return px.reshape(h, w, 4)


@pytest.mark.slow
def test_bake_makes_uvs_image_and_hooks_and_clear_takes_exactly_them_away():
    scene = open_blend(LAMP)
    obs = meshes(scene)
    user_uv = {ob.name: [(l.name, uv_of(ob.data, l.name)) for l in ob.data.uv_layers] for ob in obs}
    trees = {m.name: tree_state(m) for m in bpy.data.materials if m.node_tree}
    images = set(bpy.data.images.keys())
    groups = set(bpy.data.node_groups.keys())
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    image = bpy.data.images["Radiosity_lightmap"]
    assert image.is_float and tuple(image.size) == (128, 128) and image.packed_file is not None
    px = image_pixels(image)
    assert np.all(np.isfinite(px)) and px[..., :3].max() > 0
    for ob in obs:
        names = [l.name for l in ob.data.uv_layers]
        assert names[-1] == "Lightmap"
        # the user's own maps: same names, same coordinates, still the active one
        for name, uv in user_uv[ob.name]:
            np.testing.assert_array_equal(uv_of(ob.data, name), uv)
        if user_uv[ob.name]:
            assert ob.data.uv_layers.active.name == user_uv[ob.name][0][0]
        lm = uv_of(ob.data, "Lightmap")
        assert lm.min() >= 0 and lm.max() <= 1
        for slot in ob.material_slots:
            tree = slot.material.node_tree
            hook = tree.nodes.get("Radiosity Lightmap")
            assert hook is not None and hook.node_tree.nodes["Lightmap Image"].image == image
            # EEVEE shows the hook through an output of its own; Cycles and exporters keep the
            # user's output, active and linked as it was
            eevee, cycles = tree.get_output_node("EEVEE"), tree.get_output_node("CYCLES")
            assert eevee.inputs["Surface"].links[0].from_node == hook
            assert cycles != eevee and cycles.is_active_output and not eevee.is_active_output
            assert cycles.inputs["Surface"].links[0].from_node != hook
    # baking again reuses what it made, and sees the scene as before through its hooks (the
    # floor's checker texture too): the same seed gives the same lightmap
    first = image_pixels(image).copy()
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    np.testing.assert_allclose(image_pixels(bpy.data.images["Radiosity_lightmap"]), first, rtol=1e-5, atol=1e-7)
    assert [l.name for l in obs[0].data.uv_layers].count("Lightmap") == 1
    assert sum(1 for i in bpy.data.images if i.name.startswith("Radiosity_lightmap")) == 1
    assert bpy.ops.radiosity.clear() == {"FINISHED"}
    for ob in obs:
        assert [l.name for l in ob.data.uv_layers] == [n for n, _ in user_uv[ob.name]]
    assert {m.name: tree_state(m) for m in bpy.data.materials if m.node_tree} == trees
    assert set(bpy.data.images.keys()) == images and set(bpy.data.node_groups.keys()) == groups


def test_a_bake_with_another_atlas_replaces_the_last_ones_images():
    """One image per object, then one shared atlas: the per-object images go (Export and
    lightmaps.json would find them otherwise), and so do their hook groups."""
    import importlib
    export = importlib.import_module(standalone.MODULE + ".addon.lightmap.export")
    scene = open_blend(CORNELL, resolution=32)
    scene.radiosity.atlas = "OBJECT"
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    per_object = {f"{ob.name}_lightmap" for ob in meshes(scene)}
    assert per_object <= set(bpy.data.images.keys())
    scene.radiosity.atlas = "SHARED"
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    assert not per_object & set(bpy.data.images.keys())
    assert [image.name for image, _ in export.baked_lightmaps()] == ["Radiosity_lightmap"]
    assert {ob.get("radiosity_lightmap") for ob in meshes(scene)} == {"Radiosity_lightmap"}
    groups = [g for g in bpy.data.node_groups if g.get("radiosity_lightmap")]
    assert groups and all(g.users > 0 for g in groups)


def test_clear_takes_away_only_the_current_scenes_lightmaps():
    """A file with two scenes (a full copy: objects and materials of its own), both baked:
    Clear in one leaves the other's images, UV maps and hooks."""
    first = open_blend(LAMP, resolution=32)
    bpy.ops.scene.new(type="FULL_COPY")
    second = bpy.context.scene
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    with bpy.context.temp_override(scene=first, view_layer=first.view_layers[0]):
        assert bpy.ops.radiosity.bake() == {"FINISHED"}
        # the second scene shows Radiosity_lightmap: the first's atlas is named after it
        first_image = f"{first.name}_Radiosity_lightmap"
        assert {ob.get("radiosity_lightmap") for ob in meshes(first)} == {first_image}
        assert bpy.ops.radiosity.clear() == {"FINISHED"}
    assert first_image not in bpy.data.images
    assert all("Lightmap" not in ob.data.uv_layers for ob in meshes(first))
    assert "Radiosity_lightmap" in bpy.data.images
    for ob in meshes(second):
        assert "Lightmap" in ob.data.uv_layers and ob.get("radiosity_lightmap") == "Radiosity_lightmap"
        for slot in ob.material_slots:
            assert slot.material.node_tree.nodes.get("Radiosity Lightmap") is not None


@pytest.mark.slow
def test_one_image_per_object_and_the_settings_saved(tmp_path):
    scene = open_blend(CORNELL, resolution=64)
    scene.radiosity.atlas = "OBJECT"
    job = job_mod.BakeJob(bpy.context, scene.radiosity)
    job.run()
    job.finish()
    # the Cornell walls share the white material: said, since one preview can show one image
    assert any("shared by objects in different lightmaps" in text for _, text in job.messages)
    for ob in meshes(scene):
        image = bpy.data.images[f"{ob.name}_lightmap"]
        assert tuple(image.size) == (64, 64)
        assert json.loads(image["radiosity_info"])["objects"] == [ob.name]
    path = str(tmp_path / "saved.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path, load_ui=False)
    s = bpy.context.scene.radiosity
    assert (s.target, s.atlas, s.lightmap_resolution) == ("LIGHTMAP", "OBJECT", 64)
    floor = bpy.data.images["floor_lightmap"]
    assert image_pixels(floor)[..., :3].max() > 0  # the packed float image survived the save


def _texels_per_metre(ob, side):
    """An object's lightmap density: its Lightmap UV area in texels over its world area."""
    m = ob.data
    m.calc_loop_triangles()
    loops = np.array([lt.loops[:] for lt in m.loop_triangles])
    verts = np.array([lt.vertices[:] for lt in m.loop_triangles])
    uv = uv_of(m, "Lightmap")[loops] * side
    e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    uv_area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()
    M = np.array(ob.matrix_world)
    p = np.array([v.co[:] for v in m.vertices]) @ M[:3, :3].T + M[:3, 3]
    p = p[verts]
    world = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum()
    return np.sqrt(uv_area / world)


def test_an_objects_texel_scale_sets_its_density_and_is_recorded(tmp_path):
    scene = open_blend(CORNELL)
    s = scene.radiosity
    s.lightmap_size, s.texel_density = "DENSITY", 40.0
    scene.objects["tall_block"].radiosity_texel_scale = 2.0
    scene.objects["floor"].radiosity_texel_scale = 0.5
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    image = next(im for im in bpy.data.images if im.get("radiosity_lightmap"))
    side = image.size[0]
    density = {n: _texels_per_metre(scene.objects[n], side) for n in ("tall_block", "floor", "back_wall")}
    assert density["back_wall"] == pytest.approx(40.0, rel=0.1)
    assert density["tall_block"] == pytest.approx(80.0, rel=0.1)
    assert density["floor"] == pytest.approx(20.0, rel=0.1)
    folder = tmp_path / "set"
    assert bpy.ops.radiosity.export_lightmaps(directory=str(folder)) == {"FINISHED"}
    manifest = json.loads((folder / "lightmaps.json").read_text())
    tall = manifest["objects"]["tall_block"]
    assert tall["texel_scale"] == 2.0 and tall["texels_per_metre"] == pytest.approx(2 * 40.0, rel=0.1)
    assert manifest["objects"]["back_wall"]["texel_scale"] == 1.0
    # one image per object: each at its own scaled density (images of a hundred texels or
    # more, where a texel's rounding is below the 10 %)
    s.atlas, s.texel_density = "OBJECT", 200.0
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    for name, want in (("tall_block", 400.0), ("floor", 100.0), ("back_wall", 200.0)):
        side = bpy.data.images[f"{name}_lightmap"].size[0]
        assert _texels_per_metre(scene.objects[name], side) == pytest.approx(want, rel=0.1), name


def test_cancelled_lightmap_bake_changes_nothing():
    scene = open_blend(CORNELL, resolution=256)
    before = {ob.name: [l.name for l in ob.data.uv_layers] for ob in meshes(scene)}
    trees = {m.name: tree_state(m) for m in bpy.data.materials if m.node_tree}
    job = job_mod.BakeJob(bpy.context, scene.radiosity)
    stages = []

    def progress(fraction, stage):
        stages.append(stage)
        if stage.startswith("lightmap"):
            job.cancel()  # cancel in the middle of the lightmap pass

    job._progress = progress
    job.run()
    assert job.cancelled and any(s.startswith("lightmap") for s in stages)
    assert {ob.name: [l.name for l in ob.data.uv_layers] for ob in meshes(scene)} == before
    assert {m.name: tree_state(m) for m in bpy.data.materials if m.node_tree} == trees
    assert not any(i.get("radiosity_lightmap") for i in bpy.data.images)


@pytest.mark.slow
def test_a_foreign_lightmap_map_is_kept_and_a_bad_one_reunwrapped_on_request():
    scene = open_blend(CORNELL)
    floor = scene.objects["floor"].data
    layer = floor.uv_layers.new(name="Lightmap")
    bad = np.zeros((len(floor.loops), 2), np.float32)  # every face folded onto one point
    for ob in meshes(scene):
        l = ob.data.uv_layers.get("Lightmap") or ob.data.uv_layers.new(name="Lightmap")
        l.uv.foreach_set("vector", bad[:len(ob.data.loops)].reshape(-1) if ob.data == floor else
                         np.zeros(len(ob.data.loops) * 2, np.float32))
    # not asked to reuse: refused before any work, the user's map untouched
    with pytest.raises(RuntimeError, match="did not make"):
        bpy.ops.radiosity.bake()
    np.testing.assert_array_equal(uv_of(floor, "Lightmap"), bad)
    scene.radiosity.reuse_uv = True
    scene.radiosity.reunwrap_invalid = False
    job = job_mod.BakeJob(bpy.context, scene.radiosity)
    job.run()
    assert job.error is None
    assert any("no UV area" in text for _, text in job.messages)
    scene.radiosity.reunwrap_invalid = True
    job = job_mod.BakeJob(bpy.context, scene.radiosity)
    job.run()
    job.finish()
    assert any("unwrapped anew" in text for _, text in job.messages)
    assert uv_of(floor, "Lightmap").max() > 0  # re-unwrapped into the user's map, as asked
    assert layer.name == "Lightmap"


def test_requests_beyond_the_limits_are_refused_before_any_work(tmp_path, capsys):
    scene = open_blend(CORNELL)
    scene.radiosity.lightmap_size = "DENSITY"
    scene.radiosity.texel_density = 50000
    with pytest.raises(RuntimeError, match="16384"):
        bpy.ops.radiosity.bake()
    assert not any(i.get("radiosity_lightmap") for i in bpy.data.images)
    out = tmp_path / "x.blend"
    assert cli.command(["bake", CORNELL, "-o", str(out), "--target", "lightmap", "--resolution", "20000"]) == 1
    assert "16384" in capsys.readouterr().err and not out.exists()


def test_objects_with_no_faces_are_skipped():
    scene = open_blend(CORNELL, resolution=64)
    empty = bpy.data.meshes.new("nothing")
    empty.from_pydata([(0, 0, 0), (1, 0, 0)], [(0, 1)], [])
    scene.collection.objects.link(bpy.data.objects.new("edges_only", empty))
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    assert empty.uv_layers.get("Lightmap") is None
    assert scene.objects["floor"].data.uv_layers.get("Lightmap") is not None


def _bake_and_export(tmp, blend):
    baked = str(tmp / "baked.blend")
    assert cli.command(["bake", blend, "-o", baked, "--quality", "draft", "--target", "lightmap",
                        "--resolution", "256"]) == 0
    folder = tmp / "out"
    assert cli.command(["export", baked, "--dir", str(folder)]) == 0
    return folder, baked


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """The lamp room (a textured floor with its own UV map) baked by the CLI, then exported
    by the CLI: (folder, baked .blend)."""
    return _bake_and_export(tmp_path_factory.mktemp("export"), LAMP)


@pytest.fixture(scope="module")
def exported_cornell(tmp_path_factory):
    """The Cornell box, whose meshes have no UV map but the lightmap's."""
    return _bake_and_export(tmp_path_factory.mktemp("export_cornell"), CORNELL)


@pytest.mark.slow
def test_export_writes_the_whole_set(exported):
    folder, _ = exported
    names = sorted(os.listdir(folder))
    assert names == ["Radiosity_lightmap.exr", "Radiosity_lightmap.hdr", "Radiosity_lightmap.png",
                     "lightmaps.json", "scene.glb"]
    manifest = json.load(open(folder / "lightmaps.json"))
    assert manifest["objects"]["floor"]["image"] == "Radiosity_lightmap"
    assert all(o["uv_channel"] == 1 for o in manifest["objects"].values())
    entry = manifest["lightmaps"][0]
    assert entry["encoding"]["png"] == "RGBM" and entry["encoding"]["rgbm_range"] > 0


def test_exported_images_read_back_in_blender(exported):
    folder, baked = exported
    bpy.ops.wm.open_mainfile(filepath=baked, load_ui=False)
    ours = image_pixels(bpy.data.images["Radiosity_lightmap"])[..., :3]
    exr = bpy.data.images.load(str(folder / "Radiosity_lightmap.exr"))
    # half floats: 11 significant bits
    np.testing.assert_allclose(image_pixels(exr)[..., :3], ours, rtol=2 ** -11, atol=1e-7)
    assert json.load(open(folder / "lightmaps.json"))["lightmaps"][0]["exr"] == dict(pixel_type="half",
                                                                                  compression="zip")
    hdr = bpy.data.images.load(str(folder / "Radiosity_lightmap.hdr"))
    lit = ours.mean(-1) > 0.05 * ours.mean()
    np.testing.assert_allclose(image_pixels(hdr)[..., :3][lit], ours[lit], rtol=0.02)
    manifest = json.load(open(folder / "lightmaps.json"))
    rng = manifest["lightmaps"][0]["encoding"]["rgbm_range"]
    png = bpy.data.images.load(str(folder / "Radiosity_lightmap.png"))
    png.colorspace_settings.name = "Non-Color"
    px8 = np.round(image_pixels(png) * 255).astype(np.uint8)
    decoded = images.from_rgbm(px8, rng)
    bright = ours.mean(-1) > 0.2 * ours.mean()
    assert np.median(np.abs(decoded[bright] - ours[bright]) / ours[bright]) < 0.02


def test_export_into_an_unwritable_folder_writes_nothing(exported, tmp_path, capsys):
    _, baked = exported
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    assert cli.command(["export", baked, "--dir", str(blocker / "out")]) == 1
    assert "cannot make the export folder" in capsys.readouterr().err
    assert sorted(os.listdir(tmp_path)) == ["a_file"]


def test_export_failing_midway_leaves_no_files(exported, tmp_path, monkeypatch):
    _, baked = exported
    bpy.ops.wm.open_mainfile(filepath=baked, load_ui=False)
    export = sys.modules[standalone.MODULE + ".addon.lightmap.export"]

    def broken(*args, **kw):
        raise OSError("disk full")

    monkeypatch.setattr(export.gltf, "write_glb", broken)
    target = tmp_path / "half"
    with pytest.raises(OSError, match="disk full"):
        export.export_lightmaps(bpy.context, str(target))
    assert os.listdir(target) == []


def test_export_with_the_gltf_add_on_off_says_so_and_writes_nothing(exported, tmp_path):
    import addon_utils
    _, baked = exported
    bpy.ops.wm.open_mainfile(filepath=baked, load_ui=False)
    addon_utils.disable("io_scene_gltf2")
    try:
        target = tmp_path / "out"
        with pytest.raises(RuntimeError, match="glTF 2.0 format"):
            bpy.ops.radiosity.export_lightmaps(directory=str(target))
        assert not target.exists()
    finally:
        addon_utils.enable("io_scene_gltf2")


def test_glb_reimports_with_both_uv_maps(exported):
    folder, baked = exported
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=str(folder / "scene.glb"))
    floor = next(ob for ob in bpy.context.scene.objects if ob.type == "MESH" and ob.name.startswith("floor"))
    assert len(floor.data.uv_layers) == 2  # the user's map and the lightmap (glTF keeps no names)
    bpy.ops.wm.open_mainfile(filepath=baked, load_ui=False)
    orig = bpy.data.objects["floor"].data
    ref_user, ref_lm = uv_of(orig, orig.uv_layers[0].name), uv_of(orig, "Lightmap")
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=str(folder / "scene.glb"))
    floor = next(ob for ob in bpy.context.scene.objects if ob.type == "MESH" and ob.name.startswith("floor"))
    got = [uv_of(floor.data, l.name) for l in floor.data.uv_layers]
    # the importer may reorder and weld loops: compare the sets of UV pairs
    for ref, back in zip((ref_user, ref_lm), got):
        a = np.unique(np.round(ref, 4), axis=0)
        b = np.unique(np.round(back, 4), axis=0)
        assert a.shape == b.shape and np.allclose(a, b, atol=2e-4)



@pytest.mark.browser
@pytest.mark.skipif(LTS, reason="one browser run is enough")
def test_three_js_reads_the_exported_exr_back(exported_cornell, tmp_path):
    """three's EXRLoader in headless Chromium decodes the exported half-float ZIP EXR, and a
    full-float one, to our values: the sums over every texel and the values at a few."""
    from render_glb import render
    folder, baked = exported_cornell
    bpy.ops.wm.open_mainfile(filepath=baked, load_ui=False)
    ours = image_pixels(bpy.data.images["Radiosity_lightmap"])[..., :3].astype(np.float32)  # row 0 at the bottom
    images.write_exr(str(folder / "float.exr"), ours, half=False)
    h, w = ours.shape[:2]
    probe = [(3, 5), (w // 2, h // 3), (w - 7, h - 2)]
    query = {"probe": ";".join(f"{x},{y}" for x, y in probe)}
    for name, want in (("Radiosity_lightmap.exr", ours.astype(np.float16).astype(np.float32)),
                       ("float.exr", ours)):
        info = render(str(folder / "scene.glb"), str(tmp_path / "shot.png"), 320, 240, query={**query, "exr": name})
        exr = info["exr"]
        assert (exr["width"], exr["height"]) == (w, h) and exr["type"] == "Float32Array"
        np.testing.assert_allclose(exr["sums"][:3], want.reshape(-1, 3).astype(np.float64).sum(0), rtol=1e-6)
        for (x, y), got in zip(probe, exr["probes"]):
            np.testing.assert_allclose(got, want[y, x], rtol=1e-6, atol=1e-9)
    assert (folder / "Radiosity_lightmap.exr").stat().st_size < 0.5 * (folder / "float.exr").stat().st_size


@pytest.mark.browser
@pytest.mark.skipif(LTS, reason="one browser run is enough")
def test_three_js_shows_the_floor_as_our_bake_says(exported_cornell, tmp_path):
    """The exported .glb in three.js (GLTFLoader + a MOZ_lightmap plugin of ours, lightmap on
    UV set 1, three's own meaning of a lightmap: irradiance) in headless Chromium: the floor's
    mean colour on screen is within 10 % of what our bake gives at the same floor points."""
    from render_glb import render, srgb_to_linear
    folder, baked = exported_cornell
    shot, ids = tmp_path / "shot.png", tmp_path / "ids.png"
    info = render(str(folder / "scene.glb"), str(shot), 640, 480, query={"mode": "original", "pi": "0"})
    assert info["camera"] == "gltf" and info["lightmaps"], info
    info_uv = render(str(folder / "scene.glb"), str(ids), 640, 480, query={"mode": "uv1"})
    number = 1 + info_uv["meshes"].index("floor")
    px = images.read_png(str(shot))[..., :3].astype(np.float64)
    uvpx = images.read_png(str(ids)).astype(np.float64)
    floor = uvpx[..., 2] == number
    assert floor.sum() > 5000
    screen = srgb_to_linear(px[floor]).mean(0)
    # what our bake says at those points: the floor's albedo x the lightmap there
    bpy.ops.wm.open_mainfile(filepath=baked, load_ui=False)
    image = image_pixels(bpy.data.images["Radiosity_lightmap"])[..., :3]
    h, w = image.shape[:2]
    u = uvpx[floor, 0] / 255.0
    v = 1.0 - uvpx[floor, 1] / 255.0  # glTF stores v flipped
    light = image[np.clip((v * h).astype(int), 0, h - 1), np.clip((u * w).astype(int), 0, w - 1)]
    mat = bpy.data.objects["floor"].material_slots[0].material
    bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    albedo = np.array(bsdf.inputs["Base Color"].default_value[:3])
    ours = (light * albedo).mean(0)
    assert ours.min() > 0.02
    np.testing.assert_allclose(screen, ours, rtol=0.10)


@pytest.mark.slow
def test_overlapping_reused_uvs_are_warned_about_and_reunwrapped_on_request():
    scene = open_blend(CORNELL, resolution=64)
    for ob in meshes(scene):  # every object's UVs on top of each other: a valid chart each
        layer = ob.data.uv_layers.new(name="Lightmap")
        corners = np.array([[0.1, 0.1], [0.9, 0.1], [0.9, 0.9], [0.1, 0.9]], np.float32)
        uv = np.array([corners[i % 4] for i in range(len(ob.data.loops))], np.float32)
        layer.uv.foreach_set("vector", uv.reshape(-1))
    s = scene.radiosity
    s.reuse_uv, s.reunwrap_invalid = True, False
    job = job_mod.BakeJob(bpy.context, s)
    job.run()
    assert job.error is None
    assert any("overlap" in text and "baked as they are" in text for _, text in job.messages)
    s.reunwrap_invalid = True
    job = job_mod.BakeJob(bpy.context, s)
    job.run()
    assert job.error is None, repr(job.error)
    assert any("overlap" in text and "unwrapped anew" in text for _, text in job.messages)
    assert not job.lightmaps[0].texels.shared.any()


@pytest.mark.cycles
@pytest.mark.skipif(LTS, reason="the Cycles reference is Blender 5.0's")
def test_cornell_lightmap_against_cycles():
    """The Cornell box lightmap (light only) on the reference's own UVs against two Cycles
    8192-sample DIFFUSE bakes of that atlas (tests/data/cornell_lightmap.npz), their noise
    taken out: RMS relative error at most 2.5 % at "medium" (measured 2.15 %; 2.29 % without
    the near field of the texels' gather, core/radiosity/nearfield.py) and 2 % at "high"
    (1.68 %)."""
    from tests.support.agreement import lightmap_agreement
    for quality, bound in (("medium", 0.025), ("high", 0.02)):
        r = lightmap_agreement(quality)
        assert r["texels"] > 30000 and r["reference_noise"] < 0.015
        assert r["rms"] <= bound, (quality, r["rms"])
        # the light's overall level agrees closely: the mean over all compared texels
        ours, ref = r["ours"][r["compared"]], r["reference"][r["compared"]]
        np.testing.assert_allclose(ours.mean(0), ref.mean(0), rtol=0.01)


@pytest.mark.slow
def test_a_mesh_with_two_maps_of_its_own_points_at_its_lightmap_set(tmp_path):
    open_blend(LAMP, resolution=128)
    floor = bpy.data.objects["floor"].data
    second = floor.uv_layers.new(name="Detail")  # a second map of the user's own, before the lightmap
    uv = uv_of(floor, floor.uv_layers[0].name) * 3.0
    second.uv.foreach_set("vector", uv.reshape(-1))
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    assert [l.name for l in floor.uv_layers] == [floor.uv_layers[0].name, "Detail", "Lightmap"]
    assert bpy.ops.radiosity.export_lightmaps(directory=str(tmp_path)) == {"FINISHED"}
    gltf, binary = glb.read_glb(str(tmp_path / "scene.glb"))
    mesh = next(m for m in gltf["meshes"] if m["name"] == floor.name)
    prim = mesh["primitives"][0]
    ext = gltf["materials"][prim["material"]]["extensions"]["MOZ_lightmap"]
    assert ext["texCoord"] == 2 and "TEXCOORD_2" in prim["attributes"]
    # and that set holds the lightmap's coordinates (glTF's v runs down)
    acc = gltf["accessors"][prim["attributes"]["TEXCOORD_2"]]
    view = gltf["bufferViews"][acc["bufferView"]]
    assert acc["componentType"] == 5126 and acc["type"] == "VEC2"  # float pairs
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    st = np.frombuffer(binary, np.float32, 2 * acc["count"], start).reshape(-1, 2)
    lm = uv_of(floor, "Lightmap")
    flipped = np.stack([lm[:, 0], 1 - lm[:, 1]], 1)
    a, b = np.unique(np.round(flipped, 4), axis=0), np.unique(np.round(st, 4), axis=0)
    assert a.shape == b.shape and np.allclose(a, b, atol=2e-4)


def test_a_directional_bake_writes_exports_and_clears_its_l1_images(tmp_path):
    scene = open_blend(CORNELL, resolution=64)
    scene.radiosity.directional = "SH"
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    base = bpy.data.images["Radiosity_lightmap"]
    l1 = [bpy.data.images.get(f"Radiosity_lightmap_L1{a}") for a in "xyz"]
    assert all(im is not None and tuple(im.size) == tuple(base.size) for im in l1)
    px = np.stack([image_pixels(im)[..., :3] for im in l1], -1)  # (H, W, channel, axis)
    assert np.isfinite(px).all() and np.abs(px).max() > 0
    folder = tmp_path / "set"
    assert bpy.ops.radiosity.export_lightmaps(directory=str(folder)) == {"FINISHED"}
    manifest = json.loads((folder / "lightmaps.json").read_text())
    assert [e["image"] for e in manifest["lightmaps"]] == ["Radiosity_lightmap"]  # the L1 images go with it
    d = manifest["lightmaps"][0]["directional"]
    assert d["encoding"] == "L1" and d["space"] == "world" and set(d["files"]) == {"x", "y", "z"}
    l0 = image_pixels(base)[..., :3]
    for k, axis in enumerate("xyz"):
        back = bpy.data.images.load(str(folder / d["files"][axis]["exr"]))
        np.testing.assert_allclose(image_pixels(back)[..., :3], px[..., k], rtol=2 ** -10, atol=1e-6)
        png = images.read_png(str(folder / d["files"][axis]["png"]))[..., :3] / 255.0
        lit = l0 > 0.05 * l0.max()
        ratio = np.clip(px[..., k] / np.maximum(l0, 1e-12), -2, 2)
        np.testing.assert_allclose(((png - 0.5) * 4)[lit], ratio[lit], atol=4 / 255)
    # the .glb names them in each lightmapped material, in glTF's Y-up frame: (x, z, -y) of ours
    gltf, binary = glb.read_glb(str(folder / "scene.glb"))
    assert glb.L1_EXTENSION in gltf["extensionsUsed"]
    floor_mat = next(m for m in gltf["materials"] if glb.L1_EXTENSION in m.get("extensions", {}))
    ext = floor_mat["extensions"][glb.L1_EXTENSION]
    assert ext["range"] == 2.0 and ext["x"]["texCoord"] == floor_mat["extensions"]["MOZ_lightmap"]["texCoord"]

    def texture_pixels(index):
        view = gltf["bufferViews"][gltf["images"][gltf["textures"][index]["source"]]["bufferView"]]
        data = binary[view.get("byteOffset", 0):view.get("byteOffset", 0) + view["byteLength"]]
        return images.png_decode(bytes(data))[..., :3].astype(int)

    def file_pixels(axis):
        return images.read_png(str(folder / d["files"][axis]["png"]))[..., :3].astype(int)
    assert np.array_equal(texture_pixels(ext["x"]["index"]), file_pixels("x"))
    assert np.array_equal(texture_pixels(ext["y"]["index"]), file_pixels("z"))
    assert np.abs(texture_pixels(ext["z"]["index"]) + file_pixels("y") - 255).max() <= 1  # minus: mirrored
    # baked again without it: the L1 images go; and Clear takes everything
    scene.radiosity.directional = "NONE"
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    assert not any(bpy.data.images.get(f"Radiosity_lightmap_L1{a}") for a in "xyz")
    scene.radiosity.directional = "SH"
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    assert bpy.ops.radiosity.clear() == {"FINISHED"}
    assert not any(im.get("radiosity_lightmap") for im in bpy.data.images)


def test_a_dominant_direction_bake_writes_its_image_and_exports_it(tmp_path):
    from core.lightmap.directional import dominant_light
    scene = open_blend(CORNELL, resolution=64)
    scene.radiosity.directional = "SH"
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    l0 = image_pixels(bpy.data.images["Radiosity_lightmap"])[..., :3]
    l1 = np.stack([image_pixels(bpy.data.images[f"Radiosity_lightmap_L1{a}"])[..., :3] for a in "xyz"], -1)
    scene.radiosity.directional = "DOMINANT"
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    assert not any(bpy.data.images.get(f"Radiosity_lightmap_L1{a}") for a in "xyz")  # one encoding at a time
    image = bpy.data.images["Radiosity_lightmap_dir"]
    enc = image_pixels(image)
    u = enc[..., :3] - 0.5
    ok = bpy_valid(bpy.data.images["Radiosity_lightmap"])
    ok &= l0.max(-1) > 0.2 * np.median(l0.max(-1)[ok])
    np.testing.assert_allclose(np.linalg.norm(u[ok], axis=-1), 0.5, rtol=1e-4)
    # the floor (normal +z): at its own normal the lightmap; tilted, the L1 bake's light to first order
    floor = ok & (np.abs(u[..., 2] - (enc[..., 3] - 0.5)) < 1e-4)  # n . u = w - 1/2 where n = +z
    assert floor.sum() > 100
    same = dominant_light(l0[floor], enc[floor], np.broadcast_to([0.0, 0.0, 1.0], (floor.sum(), 3)))
    np.testing.assert_allclose(same, l0[floor], rtol=1e-4)
    t = np.radians(8.0)
    n2 = np.array([np.sin(t), 0.0, np.cos(t)])
    tilted = dominant_light(l0[floor], enc[floor], np.broadcast_to(n2, (floor.sum(), 3)))
    first_order = l0[floor] * n2[2] + l1[floor] @ n2
    assert np.median(np.abs(tilted / first_order - 1)) < 0.02
    folder = tmp_path / "set"
    assert bpy.ops.radiosity.export_lightmaps(directory=str(folder)) == {"FINISHED"}
    manifest = json.loads((folder / "lightmaps.json").read_text())
    assert [e["image"] for e in manifest["lightmaps"]] == ["Radiosity_lightmap"]
    d = manifest["lightmaps"][0]["directional"]
    assert d["encoding"] == "dominant" and d["space"] == "world"
    back = bpy.data.images.load(str(folder / d["files"]["dominant"]["exr"]))
    np.testing.assert_allclose(image_pixels(back), enc, rtol=2 ** -10, atol=1e-6)
    png = images.read_png(str(folder / d["files"]["dominant"]["png"])).astype(int)
    assert png.shape[-1] == 4 and np.abs(png - np.round(255 * np.clip(enc, 0, 1))).max() <= 1
    gltf, binary = glb.read_glb(str(folder / "scene.glb"))
    assert glb.DOMINANT_EXTENSION in gltf["extensionsUsed"] and glb.L1_EXTENSION not in gltf["extensionsUsed"]
    mat = next(m for m in gltf["materials"] if glb.DOMINANT_EXTENSION in m.get("extensions", {}))
    view = gltf["bufferViews"][gltf["images"][gltf["textures"][mat["extensions"][glb.DOMINANT_EXTENSION]["index"]]
                                              ["source"]]["bufferView"]]
    px = images.png_decode(bytes(binary[view["byteOffset"]:view["byteOffset"] + view["byteLength"]])).astype(int)
    # glTF's (x, y, z) = our (x, z, -y); the alpha as it is
    assert np.abs(px[..., 0] - png[..., 0]).max() <= 1 and np.abs(px[..., 1] - png[..., 2]).max() <= 1
    assert np.abs(px[..., 2] + png[..., 1] - 255).max() <= 1 and np.abs(px[..., 3] - png[..., 3]).max() <= 1
    assert bpy.ops.radiosity.clear() == {"FINISHED"}
    assert bpy.data.images.get("Radiosity_lightmap_dir") is None


@pytest.mark.slow
@pytest.mark.cycles
@pytest.mark.skipif(LTS, reason="one Cycles run is enough")
@pytest.mark.parametrize("tilt", [25.0, -35.0])
def test_directional_lightmap_against_cycles_with_a_tilted_normal(tilt):
    """The Cornell floor's directional lightmap (light only, medium) evaluated at a normal
    tilted towards one side wall, against Cycles' DIFFUSE bake of the floor with that normal
    (a constant world-space normal into the BSDF of a copy of its material, so the other
    walls are left as they are): within 5 % RMS over 4 x 4-texel blocks (which average out
    Cycles' own noise; measured 1.6 % at 25 degrees, 2.7 % at -35), each channel's mean
    within 5 % (measured at most 3.4 %: light from near the horizon, which the tilt cuts off
    in part, is what L1 cannot tell)."""
    from tests.support.cycles_reference import converged_cycles
    size, samples = 128, 512
    scene = open_blend(CORNELL, resolution=size, quality="medium")
    scene.radiosity.lightmap_content, scene.radiosity.directional = "LIGHT", "SH"
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    floor = scene.objects["floor"]
    l0 = image_pixels(bpy.data.images["Radiosity_lightmap"])[..., :3]
    l1 = np.stack([image_pixels(bpy.data.images[f"Radiosity_lightmap_L1{a}"])[..., :3] for a in "xyz"], -1)
    t = np.radians(tilt)
    n2 = np.array([np.sin(t), 0.0, np.cos(t)])  # the floor's normal is +z
    ours = l0 * n2[2] + l1 @ n2
    # the floor's texels in the atlas: those its own Lightmap UVs cover
    floor.data.calc_loop_triangles()
    uv = uv_of(floor.data, "Lightmap")
    tris = uv[np.array([lt.loops[:] for lt in floor.data.loop_triangles])] * size
    from core.lightmap.texels import Texels
    tex = Texels(tris / size, np.zeros(len(tris), np.int64), size, size)
    mine = np.zeros((size, size), bool)
    mine.reshape(-1)[tex.pixel] = True
    # Cycles: the floor alone, with its normal tilted
    converged_cycles(scene, samples)
    mat = floor.material_slots[0].material.copy()
    floor.material_slots[0].material = mat
    nt = mat.node_tree
    bsdf = next(n for n in nt.nodes if n.type == "BSDF_PRINCIPLED")
    normal = nt.nodes.new("ShaderNodeCombineXYZ")  # a world-space shading normal, the same everywhere
    for i in range(3):
        normal.inputs[i].default_value = float(n2[i])
    nt.links.new(normal.outputs[0], bsdf.inputs["Normal"])
    image = bpy.data.images.new("CyclesTilted", size, size, alpha=True, float_buffer=True)
    image.generated_color = (0, 0, 0, 0)
    node = nt.nodes.new("ShaderNodeTexImage")
    node.image = image
    nt.nodes.active = node
    for ob in scene.objects:
        ob.select_set(ob == floor)
    bpy.context.view_layer.objects.active = floor
    floor.data.uv_layers.active = floor.data.uv_layers["Lightmap"]
    bake = scene.render.bake
    bake.use_pass_direct = bake.use_pass_indirect = True
    bake.use_pass_color = False
    bpy.ops.object.bake(type="DIFFUSE", target="IMAGE_TEXTURES", uv_layer="Lightmap", margin=0)
    ref = image_pixels(image)
    ok = mine & (ref[..., 3] > 0) & bpy_valid(bpy.data.images["Radiosity_lightmap"])
    b = 4
    blocks = (np.arange(size) // b)[:, None] * (size // b) + (np.arange(size) // b)[None, :]
    k = blocks[ok]
    full = np.bincount(k, minlength=(size // b) ** 2) == b * b  # whole blocks only
    def block_mean(img):
        return np.stack([np.bincount(k, weights=img[ok][:, c], minlength=(size // b) ** 2) for c in range(3)], 1) \
            / np.maximum(np.bincount(k, minlength=(size // b) ** 2), 1)[:, None]
    o, r = block_mean(ours)[full], block_mean(ref[..., :3])[full]
    assert len(o) > 50
    rms = np.sqrt(np.mean(((o - r) / r.mean(0)) ** 2))
    assert rms <= 0.05, rms
    np.testing.assert_allclose(ours[ok].mean(0), ref[ok][:, :3].mean(0), rtol=0.05)


def bpy_valid(image):
    """(H, W) bool: the texels a baked lightmap sampled on the surface (alpha 1)."""
    return image_pixels(image)[..., 3] > 0.5
