"""The extension in the real bpy 5.0.1 module: operators, CLI, write-back, agreement with Cycles."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CORNELL = os.path.join(ROOT, "sample_blends", "cornell_box.blend")
VREF = os.path.join(ROOT, "tests", "data", "cornell_box_vertex.npz")

bpy = pytest.importorskip("bpy")
sys.path.insert(0, os.path.join(ROOT, "addon"))
import standalone  # noqa: E402

from tests.support.agreement import baked_corners, corner_agreement, corner_rms, loop_colours  # noqa: E402

LTS = bpy.app.version < (5, 0, 0)
if LTS:
    # Blender 5.0 writes .blend files that 4.x cannot read: make the sample with this version
    import tempfile
    sys.path.insert(0, ROOT)
    from sample_blends import make_samples  # noqa: E402
    CORNELL = os.path.join(tempfile.mkdtemp(prefix="radiosity-lts-"), "cornell_box.blend")
    make_samples.cornell(CORNELL)

EXT = standalone.load_extension()
cli = sys.modules[standalone.MODULE + ".addon.cli"]
job_mod = sys.modules[standalone.MODULE + ".addon.job"]


def open_cornell():
    bpy.ops.wm.open_mainfile(filepath=CORNELL, load_ui=False)
    return bpy.context.scene


def mesh_state(ob):
    m = ob.data
    return (len(m.vertices), len(m.loops), sorted(a.name for a in m.attributes),
            m.color_attributes.active_color_name)


def test_loads_as_an_extension():
    assert EXT.__name__ == "bl_ext.radiosity_dev.radiosity_baker"
    import addon_utils
    enabled = {m.__name__ for m in addon_utils.modules() if addon_utils.check(m.__name__)[1]}
    assert "bl_ext.radiosity_dev.radiosity_baker" in enabled
    assert hasattr(bpy.ops.radiosity, "bake") and hasattr(bpy.ops.radiosity, "clear")
    s = bpy.context.scene.radiosity
    assert s.quality == "medium" and s.attribute_name == "Radiosity"


@pytest.mark.slow
def test_bake_writes_the_attribute_and_clear_removes_it():
    scene = open_cornell()
    before = {ob.name: mesh_state(ob) for ob in scene.objects if ob.type == "MESH"}
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    for ob in scene.objects:
        if ob.type != "MESH":
            continue
        attr = ob.data.color_attributes.get("Radiosity")
        assert attr is not None and attr.domain == "CORNER" and attr.data_type == "FLOAT_COLOR"
        assert ob.data.color_attributes.active_color_name == "Radiosity"
        assert len(ob.data.vertices) == before[ob.name][0] and len(ob.data.loops) == before[ob.name][1]
        assert np.all(np.isfinite(loop_colours(ob)))
    floor = loop_colours(scene.objects["floor"])
    assert floor.mean() > 0.01
    # baking again replaces the attribute cleanly
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    assert [a.name for a in scene.objects["floor"].data.color_attributes].count("Radiosity") == 1
    assert bpy.ops.radiosity.clear() == {"FINISHED"}
    for ob in scene.objects:
        if ob.type == "MESH":
            assert ob.data.color_attributes.get("Radiosity") is None


def test_settings_are_saved_in_the_blend(tmp_path):
    scene = open_cornell()
    scene.radiosity.quality = "draft"
    scene.radiosity.content = "LIGHT"
    scene.objects["tall_block"].radiosity_include = False
    path = str(tmp_path / "saved.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path, load_ui=False)
    scene = bpy.context.scene
    assert scene.radiosity.quality == "draft" and scene.radiosity.content == "LIGHT"
    assert scene.objects["tall_block"].radiosity_include is False


def test_excluded_object_gets_nothing_but_still_casts_shadow():
    scene = open_cornell()
    scene.radiosity.quality = "draft"
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    with_block = loop_colours(scene.objects["floor"]).mean()
    bpy.ops.radiosity.clear()
    scene.objects["tall_block"].radiosity_include = False
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    assert scene.objects["tall_block"].data.color_attributes.get("Radiosity") is None
    assert loop_colours(scene.objects["floor"]).mean() == pytest.approx(with_block, rel=0.03)
    scene.objects["tall_block"].hide_render = True  # hidden from render: gone, as in Cycles
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    assert loop_colours(scene.objects["floor"]).mean() > with_block * 1.02


def test_cancelled_bake_leaves_every_mesh_as_it_was():
    scene = open_cornell()
    before = {ob.name: mesh_state(ob) for ob in scene.objects if ob.type == "MESH"}
    job = job_mod.BakeJob(bpy.context, scene.radiosity)
    job.cancel()
    job.run()
    assert job.cancelled and job.result is None
    after = {ob.name: mesh_state(ob) for ob in scene.objects if ob.type == "MESH"}
    assert after == before


def test_shared_mesh_is_not_written_and_says_how():
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    bpy.ops.mesh.primitive_plane_add(size=4)
    plane = bpy.context.object
    twin = plane.copy()  # linked duplicate: same mesh
    twin.location.x = 5
    scene.collection.objects.link(twin)
    bpy.ops.object.light_add(type="POINT", location=(0, 0, 2))
    bpy.context.object.data.energy = 100
    with pytest.raises(ValueError, match="no mesh can receive"):
        job_mod.BakeJob(bpy.context, scene.radiosity)
    bpy.ops.mesh.primitive_plane_add(size=10, location=(0, 0, -1))
    j = job_mod.BakeJob(bpy.context, scene.radiosity)
    assert any("shared by 2 users" in text and "Make Single User" in text for _, text in j.messages)
    assert [t.object_name for t in j.data.targets] == [bpy.context.object.name]


def test_no_light_is_refused_with_a_message():
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.mesh.primitive_cube_add()
    bpy.context.scene.world = None
    # the core's warning as the scene is read, then the refusal
    with pytest.warns(Warning, match="no light"), pytest.raises(ValueError, match="no light"):
        job_mod.BakeJob(bpy.context, bpy.context.scene.radiosity)
    # an operator's ERROR report raises here
    with pytest.warns(Warning, match="no light"), pytest.raises(RuntimeError, match="no light"):
        bpy.ops.radiosity.bake()
    assert bpy.context.object.data.color_attributes.get("Radiosity") is None


def test_cli_bakes_a_saved_file(tmp_path, capsys):
    out = str(tmp_path / "baked.blend")
    assert cli.command(["bake", CORNELL, "-o", out, "--quality", "draft", "--json"]) == 0
    lines = [json.loads(l) for l in capsys.readouterr().out.splitlines() if l.startswith("{")]
    assert any("progress" in l for l in lines) and lines[-1]["done"] is True
    assert lines[-1]["patches"] > 0
    bpy.ops.wm.open_mainfile(filepath=out, load_ui=False)
    assert bpy.context.scene.objects["floor"].data.color_attributes.get("Radiosity") is not None


def test_cli_fails_cleanly(tmp_path, capsys):
    assert cli.command(["bake", str(tmp_path / "missing.blend"), "-o", str(tmp_path / "x.blend")]) == 1
    assert "does not exist" in capsys.readouterr().err
    assert cli.command(["bake", CORNELL, "-o", "/nonexistent-folder/x.blend"]) == 1
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.blend"
    bad.write_bytes(b"not a blend file")
    assert cli.command(["bake", str(bad), "-o", str(tmp_path / "y.blend")]) == 1
    assert "cannot read" in capsys.readouterr().err


@pytest.mark.slow
def test_console_script_runs_the_same_command(tmp_path):
    out = tmp_path / "baked.blend"
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    p = subprocess.run([sys.executable, os.path.join(ROOT, "addon", "standalone.py"), "bake", CORNELL,
                        "-o", str(out), "--quality", "draft"], capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert out.exists() and "wrote 8 mesh(es)" in p.stderr


# Measured at "medium" (docs/ACCURACY.md): a corner mean error of at most 2.5 % and every
# object within 2 % of Cycles on the three rooms.
AGREEMENT = {  # scene: (object mean bound, corner mean error bound); measured in comments
    "cornell_box": (0.02, 0.025),   # objects within 0.4 %, corners 1.29 % (LIGHT 1.41 %)
    "lamp_room": (0.02, 0.025),     # objects within 0.3 %, corners 0.80 %
    "window_room": (0.02, 0.025),   # objects within 0.2 %, corners 1.60 % (LIGHT 1.87 %)
    # the mirror and the glass left out; objects within 0.4 %, corners 2.08 % (LIGHT 2.61 %),
    # the reference's own noise (2.4 % RMS) included
    "cornell_spheres": (0.02, 0.03),
}


@pytest.mark.cycles
@pytest.mark.skipif(LTS, reason="the Cycles references are Blender 5.0's")
@pytest.mark.parametrize("name", sorted(AGREEMENT))
@pytest.mark.parametrize("content,key", [("COMBINED", "combined"), ("LIGHT", "diffuse")])
def test_sample_scenes_match_cycles_vertex_bakes(name, content, key):
    ratios, err = corner_agreement(name, content, key)
    bound, err_bound = AGREEMENT[name]
    bad = {k: v.round(3).tolist() for k, v in ratios.items() if np.any(np.abs(v - 1) > bound)}
    assert not bad, bad
    assert err <= err_bound, err


# RMS of the corners' relative error, the reference's noise taken out (the mean hides a few
# corners far off), Cornell box / lamp room / window room / cornell_spheres (its mirror and
# glass left out). At "draft" measured 7.1 / 2.9 / 7.0 / 6.5 %; the bound catches light
# samples tied to the gather rays' directions the same way on every side (the Cornell box's
# corners 29.6 %) and the spheres' caustics found by the cosine rays alone (28.6 %). At
# "medium" measured 1.62 / 1.04 / 1.65 / 1.80 %; the bound holds the near field of the
# crease corners' gather (core/radiosity/nearfield.py: the first three 2.77 / 1.29 / 2.19 %
# with one more ray from each close hit ending on a patch mean), the gather beside sides
# with close hits (1.88 / 1.01 / 1.85 % without), the cap on a corner's lone bright ray
# (the Cornell box at seed 2: 2.92 % without), the rays aimed at mirrors and glass (the
# spheres 4.71 % without) and the spheres' corners' extra rays (lens_corner_rays: 2.35 %
# without). At "high" 0.84 / 0.67 / 0.88 / 0.95 % (1024 rays a patch: 0.98 / 0.72 / 1.54 %
# for the first three; the spheres 3.10 % without the aimed rays, 1.31 % without the extra
# corner rays, 1.19 % with medium's 8 / 3 x of them)
CORNER_RMS = {"draft": {"cornell_box": 0.09, "lamp_room": 0.04, "window_room": 0.085, "cornell_spheres": 0.075},
              "medium": {"cornell_box": 0.02, "lamp_room": 0.0125, "window_room": 0.02, "cornell_spheres": 0.02},
              "high": {"cornell_box": 0.0095, "lamp_room": 0.0075, "window_room": 0.0095, "cornell_spheres": 0.011}}


@pytest.mark.cycles
@pytest.mark.skipif(LTS, reason="the Cycles references are Blender 5.0's")
@pytest.mark.parametrize("quality,name", [(q, n) for q in sorted(CORNER_RMS) for n in sorted(CORNER_RMS[q])])
def test_corners_have_no_far_outliers(name, quality):
    assert corner_rms(name, quality) <= CORNER_RMS[quality][name]


@pytest.mark.cycles
@pytest.mark.skipif(LTS, reason="the Cycles references are Blender 5.0's")
def test_caustic_under_the_glass_ball_is_as_bright_as_in_cycles():
    """The floor's brightest corner in Cycles is the glass ball's focus, lit by light the
    ball bends onto it: ours there within 5 % (measured 0.8 %; Cycles' own corners there
    differ by 2 %), and as far above the rest of the floor."""
    meshes, _ = baked_corners("cornell_spheres", "COMBINED", "combined", "medium")
    _, ours, cyc, _ = next(m for m in meshes if m[0] == "floor")
    lum_o, lum_c = ours.mean(1), cyc.mean(1)
    focus = np.argmax(lum_c)
    assert lum_c[focus] > 5 * np.median(lum_c)  # a caustic, not an ordinary bright corner
    assert lum_o[focus] == pytest.approx(lum_c[focus], rel=0.05)
    assert np.argmax(lum_o) in np.flatnonzero(lum_c >= 0.95 * lum_c[focus])


def plane_scene():
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.world = None
    scene.radiosity.quality = "draft"
    bpy.ops.object.light_add(type="POINT", location=(0, 0, 1))
    bpy.context.object.data.energy = 200
    return scene


def test_mirrored_object_is_lit_on_its_visible_side():
    plane_scene()
    bpy.ops.mesh.primitive_plane_add(size=2, location=(0, 0, 0))
    plain = bpy.context.object
    bpy.ops.mesh.primitive_plane_add(size=2, location=(0, 0, 0))
    mirrored = bpy.context.object
    mirrored.scale = (-1, 1, 1)  # negative scale flips the winding in world space
    mirrored.location.z = -0.001  # just under the other, facing up too (normals follow the mirror)
    plain.location.z = 0.0
    mirrored.radiosity_include = True
    plain.hide_render = True
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    lit = loop_colours(mirrored).mean()
    plain.hide_render, mirrored.hide_render = False, True
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    assert lit == pytest.approx(loop_colours(plain).mean(), rel=0.05) and lit > 0.01


def test_odd_meshes_bake_with_messages():
    scene = plane_scene()
    bpy.ops.mesh.primitive_plane_add(size=4)
    floor = bpy.context.object
    # a mesh with no faces, one with a zero-area face and a dangling edge, one with a shape key
    empty = bpy.data.meshes.new("points")
    empty.from_pydata([(0, 0, 0.5), (1, 0, 0.5)], [(0, 1)], [])
    scene.collection.objects.link(bpy.data.objects.new("points", empty))
    odd = bpy.data.meshes.new("odd")
    odd.from_pydata([(2, 2, 0.1), (3, 2, 0.1), (2.5, 2, 0.1), (2, 3, 0.1), (4, 4, 0.1)],
                    [(0, 4)], [(0, 1, 2), (0, 1, 3)])
    odd_ob = bpy.data.objects.new("odd", odd)
    scene.collection.objects.link(odd_ob)
    keyed = bpy.data.meshes.new("keyed")
    keyed.from_pydata([(-0.2, -0.2, 0.2), (0.2, -0.2, 0.2), (0.0, 0.2, 0.2)], [], [(0, 1, 2)])
    keyed_ob = bpy.data.objects.new("keyed", keyed)
    scene.collection.objects.link(keyed_ob)
    keyed_ob.shape_key_add(name="Basis")
    k = keyed_ob.shape_key_add(name="Up")
    for p in k.data:
        p.co.z = 0.6
    k.value = 1.0
    job = job_mod.BakeJob(bpy.context, scene.radiosity)
    texts = " | ".join(t for _, t in job.messages)
    assert "'points' has no faces" in texts and "shape keys" in texts
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    assert np.all(np.isfinite(loop_colours(odd_ob)))
    assert loop_colours(floor).mean() > 0
    # the shape key's shape is what was baked: with the key on, the triangle sits 0.4 m under
    # the lamp instead of 0.8 m, so it gets about three times the light
    up = loop_colours(keyed_ob).mean()
    k.value = 0.0
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    assert up > 2.0 * loop_colours(keyed_ob).mean()


def test_cli_refuses_a_bake_too_big_for_memory(tmp_path, capsys):
    out = tmp_path / "never.blend"
    assert cli.command(["bake", CORNELL, "-o", str(out), "--patch-size", "0.0002"]) == 1
    err = capsys.readouterr().err
    assert "needs about" in err and "GiB" in err
    assert not out.exists()


def _saved(tmp_path, name, **settings):
    """The Cornell box saved with settings of its own (as a user would have left them)."""
    bpy.ops.wm.open_mainfile(filepath=CORNELL, load_ui=False)
    for k, v in settings.items():
        setattr(bpy.context.scene.radiosity, k, v)
    path = str(tmp_path / name)
    bpy.ops.wm.save_as_mainfile(filepath=path)
    return path


def test_cli_content_and_reuse_uv_apply_to_the_files_own_target(tmp_path):
    src = _saved(tmp_path, "lm.blend", target="LIGHTMAP", lightmap_content="LIGHT", reuse_uv=True)
    out = str(tmp_path / "out.blend")
    assert cli.command(["bake", src, "-o", out, "--quality", "draft", "--resolution", "32",
                        "--content", "COMBINED", "--no-reuse-uv"]) == 0
    bpy.ops.wm.open_mainfile(filepath=out, load_ui=False)
    s = bpy.context.scene.radiosity
    assert (s.target, s.lightmap_content, s.reuse_uv) == ("LIGHTMAP", "COMBINED", False)


def test_cli_lightmap_too_big_is_one_line_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "never.blend"
    assert cli.command(["bake", CORNELL, "-o", str(out), "--target", "lightmap", "--texel-density", "200000"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("radiosity:") == 1 and "texels" in err
    assert not out.exists()


def test_cli_objects_bakes_and_writes_only_those(tmp_path, capsys):
    full, part = str(tmp_path / "full.blend"), str(tmp_path / "part.blend")
    assert cli.command(["bake", CORNELL, "-o", full, "--quality", "draft"]) == 0
    assert cli.command(["bake", CORNELL, "-o", part, "--quality", "draft", "--objects", "floor, ceiling"]) == 0
    bpy.ops.wm.open_mainfile(filepath=full, load_ui=False)
    want = {n: loop_colours(bpy.data.objects[n]) for n in ("floor", "ceiling")}
    bpy.ops.wm.open_mainfile(filepath=part, load_ui=False)
    for ob in bpy.context.scene.objects:
        if ob.type != "MESH":
            continue
        if ob.name in want:  # the rest still blocks and reflects: the same light as the full bake
            np.testing.assert_allclose(loop_colours(ob), want[ob.name], rtol=1e-6, atol=1e-9)
        else:
            assert ob.data.color_attributes.get("Radiosity") is None, ob.name
    capsys.readouterr()
    assert cli.command(["bake", CORNELL, "-o", part, "--objects", "floor,nothing_here"]) == 1
    assert "no object named 'nothing_here'" in capsys.readouterr().err


def test_cli_dry_run_estimates_and_bakes_nothing(tmp_path, capsys):
    out = tmp_path / "never.blend"
    assert cli.command(["bake", CORNELL, "-o", str(out), "--dry-run", "--json", "--target", "lightmap",
                        "--resolution", "64"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["dry_run"] and line["patches"] > 1000 and line["rays"] > line["patches"] * 100
    assert line["texels"] == int(0.8 * 64 * 64) and line["bytes"] > 0 and 0 < line["seconds"] < 600
    assert line["rays_per_second"] > 1e5
    assert not out.exists()
    # light probes count too
    assert cli.command(["bake", CORNELL, "-o", str(out), "--dry-run", "--json", "--probe-grid",
                        "0.1,0.1,0.1,0.4,0.4,0.4,2,2,2"]) == 0
    probed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert probed["probes"] == 8 and not out.exists()


def test_threads_follow_blender_unless_set(tmp_path):
    bpy.ops.wm.open_mainfile(filepath=CORNELL, load_ui=False)
    scene = bpy.context.scene
    s = scene.radiosity
    parallel = sys.modules[standalone.MODULE + ".core.common.parallel"]
    scene.render.threads_mode = "AUTO"
    assert s.threads == 0 and s.worker_threads() == parallel.machine_threads()
    scene.render.threads_mode, scene.render.threads = "FIXED", 1
    assert s.worker_threads() == 1 and s.core_settings()["threads"] == 1
    s.threads = 3
    assert s.worker_threads() == 3
    job = job_mod.BakeJob(bpy.context, s)
    assert job.core_kw["threads"] == 3


def test_the_bake_reads_the_scene_as_the_render_does():
    """Hidden in the viewport (eye or monitor) but renderable: baked, as Cycles bakes it;
    hidden from rendering: left out; modifiers at their render settings. The viewport's own
    settings are as they were afterwards."""
    bpy.ops.wm.open_mainfile(filepath=CORNELL, load_ui=False)
    floor, ceiling, tall = (bpy.data.objects[n] for n in ("floor", "ceiling", "tall_block"))
    floor.hide_set(True)
    ceiling.hide_viewport = True
    tall.hide_render = True
    sub = bpy.data.objects["short_block"].modifiers.new("sub", "SUBSURF")
    sub.levels, sub.render_levels, sub.show_viewport = 0, 1, False
    plain = job_mod.BakeJob(bpy.context, bpy.context.scene.radiosity)
    names = {t.object_name for t in plain.data.targets}
    assert {"floor", "ceiling"} <= names and "tall_block" not in names
    # the block subdivided as rendered: more triangles than its 12, and not written (its
    # topology is the modifier's)
    assert "short_block" not in names
    assert any("short_block" in t and "topology" in t for _, t in plain.messages)
    assert floor.hide_get() and ceiling.hide_viewport and not sub.show_viewport and sub.levels == 0
    sub.show_render = False
    job = job_mod.BakeJob(bpy.context, bpy.context.scene.radiosity)
    assert "short_block" in {t.object_name for t in job.data.targets}
    assert len(job.scene.triangles) < len(plain.scene.triangles)


def test_instances_and_curves_are_said_not_written():
    bpy.ops.wm.open_mainfile(filepath=CORNELL, load_ui=False)
    scene = bpy.context.scene
    coll = bpy.data.collections.new("props")
    coll.objects.link(bpy.data.objects["short_block"].copy())
    inst = bpy.data.objects.new("props_instance", None)
    inst.instance_type, inst.instance_collection = "COLLECTION", coll
    inst.location = (0.1, 0.1, 0.0)
    scene.collection.objects.link(inst)
    curve = bpy.data.curves.new("rail", "CURVE")
    curve.bevel_depth = 0.01
    spline = curve.splines.new("POLY")
    spline.points.add(1)
    spline.points[1].co = (0.3, 0.0, 0.3, 1.0)
    scene.collection.objects.link(bpy.data.objects.new("rail", curve))
    job = job_mod.BakeJob(bpy.context, scene.radiosity)
    texts = [t for _, t in job.messages]
    assert any("instance(s) of 'short_block" in t and "Make Instances Real" in t for t in texts), texts
    assert any("'rail' is a curve" in t and "convert it to a mesh" in t for t in texts), texts


def test_every_setting_and_operator_argument_says_what_it_does():
    settings = bpy.types.Scene.bl_rna.properties["radiosity"].fixed_type
    for rna in (settings, bpy.ops.radiosity.export_lightmaps.get_rna_type(), bpy.ops.radiosity.bake.get_rna_type()):
        for p in rna.properties:
            if p.identifier not in ("rna_type", "name"):
                assert p.description, (rna.identifier, p.identifier)
    for name in ("lightmap_resolution", "padding"):
        assert settings.properties[name].subtype == "PIXEL"
    bpy.ops.wm.open_mainfile(filepath=CORNELL, load_ui=False)
    scene = bpy.context.scene
    describe = bpy.types.RADIOSITY_OT_bake.description
    assert "colour attribute" in describe(bpy.context, None)
    scene.radiosity.target = "LIGHTMAP"
    assert "lightmaps" in describe(bpy.context, None)


def test_every_property_the_panels_draw_exists():
    """The panels cannot be drawn headless: what they would draw is checked by name instead,
    every `prop(owner, "name")` against the RNA of the settings and of objects."""
    import re
    source = open(os.path.join(ROOT, "addon", "panels.py")).read()
    owners = {"settings": bpy.types.Scene.bl_rna.properties["radiosity"].fixed_type,
              "s": bpy.types.Scene.bl_rna.properties["radiosity"].fixed_type,
              "context.scene.radiosity": bpy.types.Scene.bl_rna.properties["radiosity"].fixed_type,
              "ob": bpy.types.Object.bl_rna}
    found = re.findall(r"\.prop\(([\w.]+), \"(\w+)\"", source)
    assert len(found) > 30
    for owner, name in found:
        assert name in owners[owner].properties, (owner, name)
