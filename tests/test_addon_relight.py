"""Relight in the real bpy module: the panel's operator and `radiosity relight` against full
bakes of the changed scene, and the refusals when only a bake can follow a change."""
import json
import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

bpy = pytest.importorskip("bpy")
sys.path.insert(0, os.path.join(ROOT, "addon"))
import standalone  # noqa: E402

from tests.support.agreement import loop_colours  # noqa: E402
from tests.support.blends import cornell_blend  # noqa: E402

standalone.load_extension()
cli = sys.modules[standalone.MODULE + ".addon.cli"]
relight = sys.modules[standalone.MODULE + ".addon.relight"]


def _baked_cornell(tmp_path, lightmap=False):
    """The Cornell box opened and baked at draft (a 64 x 64 lightmap with lightmap); its scene."""
    cornell_blend(tmp_path)
    s = bpy.context.scene.radiosity
    s.quality = "draft"
    if lightmap:
        s.target, s.lightmap_size, s.lightmap_resolution = "LIGHTMAP", "RESOLUTION", 64
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    return bpy.context.scene


def _colours(scene, name="Radiosity"):
    return {ob.name: loop_colours(ob, name) for ob in scene.objects if ob.type == "MESH"}


def _change_light_and_colours():
    """What an artist changes between bakes: the lamp twice as bright, a wall recoloured."""
    lamp = bpy.data.materials["light"].node_tree.nodes["Emission"]
    lamp.inputs["Strength"].default_value *= 2.0
    wall = bpy.data.materials["red"].node_tree.nodes["Principled BSDF"]
    wall.inputs["Base Color"].default_value = (0.2, 0.3, 0.7, 1.0)


def _assert_same(got, want, rtol=1e-4):
    for name, w in want.items():
        scale = max(float(np.abs(w).max()), 1e-12)
        assert np.abs(got[name] - w).max() <= rtol * scale, name


def test_relight_equals_a_bake_of_the_changed_scene_and_casts_no_ray(tmp_path):
    cornell_blend(tmp_path)
    assert bpy.ops.radiosity.relight.poll() is False  # nothing baked yet
    scene = _baked_cornell(tmp_path)
    before = _colours(scene)
    _change_light_and_colours()
    assert bpy.ops.radiosity.relight() == {"FINISHED"}
    relit = _colours(scene)
    assert relight.kept(scene).result.stats["rays"] == 0
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    _assert_same(relit, _colours(scene))
    # the lamp doubled: everything lit by it is brighter, and the recoloured wall bluer
    assert relit["floor"].mean() > 1.5 * before["floor"].mean()
    new, old = relit["red_wall"].mean(0), before["red_wall"].mean(0)
    assert new[2] / new[0] > 5 * old[2] / old[0]


def test_relight_refuses_moved_geometry_and_leaves_the_scene_as_it_was(tmp_path):
    scene = _baked_cornell(tmp_path)
    baked = _colours(scene)
    scene.objects["tall_block"].location.x += 0.05
    _change_light_and_colours()
    run = relight.Relight(bpy.context, relight.kept(scene))
    assert any("geometry" in r for r in run.reasons)
    with pytest.raises(RuntimeError, match="geometry"):
        bpy.ops.radiosity.relight()
    _assert_same(_colours(scene), baked, rtol=0)


def test_relit_lightmap_equals_a_bake_of_the_changed_scene(tmp_path):
    _baked_cornell(tmp_path, lightmap=True)
    image = next(im for im in bpy.data.images if im.get("radiosity_lightmap"))
    first = np.array(image.pixels[:]).copy()
    _change_light_and_colours()
    assert bpy.ops.radiosity.relight() == {"FINISHED"}
    relit = np.array(image.pixels[:]).copy()
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    image = next(im for im in bpy.data.images if im.get("radiosity_lightmap"))
    want = np.array(image.pixels[:])
    assert np.abs(relit - want).max() <= 1e-4 * np.abs(want).max()
    assert relit.reshape(-1, 4)[:, :3].mean() > 1.5 * first.reshape(-1, 4)[:, :3].mean()


def test_cli_relights_from_its_cache_and_refuses_a_scene_that_moved(tmp_path, capsys):
    src = cornell_blend(tmp_path)
    cache = tmp_path / "cache"
    baked = str(tmp_path / "baked.blend")
    assert cli.command(["bake", src, "-o", baked, "--quality", "draft", "--cache", str(cache)]) == 0
    assert len(os.listdir(cache)) == 1
    # an artist's change in another session, saved
    bpy.ops.wm.open_mainfile(filepath=baked, load_ui=False)
    relight.forget()
    _change_light_and_colours()
    changed = str(tmp_path / "changed.blend")
    bpy.ops.wm.save_as_mainfile(filepath=changed)
    relit = str(tmp_path / "relit.blend")
    capsys.readouterr()
    assert cli.command(["relight", changed, "-o", relit, "--cache", str(cache), "--json"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["done"] and line["rays"] == 0 and len(line["meshes"]) == 8
    full = str(tmp_path / "full.blend")
    assert cli.command(["bake", changed, "-o", full, "--quality", "draft"]) == 0
    bpy.ops.wm.open_mainfile(filepath=full, load_ui=False)
    want = _colours(bpy.context.scene)
    bpy.ops.wm.open_mainfile(filepath=relit, load_ui=False)
    _assert_same(_colours(bpy.context.scene), want)
    # a moved block: refused with the reason, nothing written
    bpy.context.scene.objects["short_block"].location.y += 0.1
    moved = str(tmp_path / "moved.blend")
    bpy.ops.wm.save_as_mainfile(filepath=moved)
    out = tmp_path / "never.blend"
    capsys.readouterr()
    assert cli.command(["relight", moved, "-o", str(out), "--cache", str(cache)]) == 1
    assert "geometry" in capsys.readouterr().err and not out.exists()
    # no cache there at all
    assert cli.command(["relight", moved, "-o", str(out), "--cache", str(tmp_path / "empty")]) == 1
    assert "no stored transport" in capsys.readouterr().err and not out.exists()


def test_bake_selected_reuses_a_fitting_transport_and_writes_only_the_selection(tmp_path):
    scene = _baked_cornell(tmp_path)
    first = _colours(scene)
    _change_light_and_colours()
    for ob in scene.objects:
        ob.select_set(ob.name in ("floor", "red_wall"))
    kept = relight.kept(scene)
    assert bpy.ops.radiosity.bake(selected_only=True) == {"FINISHED"}
    assert relight.kept(scene) is kept and kept.result.stats["rays"] == 0  # reused: nothing traced
    selected = _colours(scene)
    for name in first:
        if name not in ("floor", "red_wall"):
            np.testing.assert_array_equal(selected[name], first[name])
    assert bpy.ops.radiosity.bake() == {"FINISHED"}  # the whole changed scene, for reference
    full = _colours(scene)
    _assert_same({n: selected[n] for n in ("floor", "red_wall")}, {n: full[n] for n in ("floor", "red_wall")})
    # moved geometry: the selection is traced anew, and still only it is written
    scene.objects["tall_block"].location.x += 0.05
    for ob in scene.objects:
        ob.select_set(ob.name == "floor")
    assert bpy.ops.radiosity.bake(selected_only=True) == {"FINISHED"}
    after = _colours(scene)
    assert not np.allclose(after["floor"], full["floor"])
    np.testing.assert_array_equal(after["back_wall"], full["back_wall"])


def test_cli_relights_a_lightmap_bake_from_its_cache(tmp_path, capsys):
    src = cornell_blend(tmp_path)
    cache = tmp_path / "cache"
    baked = str(tmp_path / "baked.blend")
    args = ["--quality", "draft", "--target", "lightmap", "--resolution", "64"]
    assert cli.command(["bake", src, "-o", baked, "--cache", str(cache)] + args) == 0
    bpy.ops.wm.open_mainfile(filepath=baked, load_ui=False)
    relight.forget()
    bpy.data.materials["light"].node_tree.nodes["Emission"].inputs["Strength"].default_value *= 2.0
    changed = str(tmp_path / "changed.blend")
    bpy.ops.wm.save_as_mainfile(filepath=changed)
    relit = str(tmp_path / "relit.blend")
    capsys.readouterr()
    assert cli.command(["relight", changed, "-o", relit, "--cache", str(cache), "--json"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["rays"] == 0
    full = str(tmp_path / "full.blend")
    assert cli.command(["bake", changed, "-o", full] + args) == 0

    def pixels(path):
        bpy.ops.wm.open_mainfile(filepath=path, load_ui=False)
        image = next(im for im in bpy.data.images if im.get("radiosity_lightmap"))
        return np.array(image.pixels[:])

    want, got = pixels(full), pixels(relit)
    assert np.abs(got - want).max() <= 1e-4 * np.abs(want).max()
    # the Lightmap UVs edited since: refused
    floor = bpy.context.scene.objects["floor"].data
    floor.uv_layers["Lightmap"].data[0].uv = (0.5, 0.5)
    edited = str(tmp_path / "edited.blend")
    bpy.ops.wm.save_as_mainfile(filepath=edited)
    capsys.readouterr()
    assert cli.command(["relight", edited, "-o", str(tmp_path / "never.blend"), "--cache", str(cache)]) == 1
    assert "Lightmap UV" in capsys.readouterr().err


def test_live_relight_follows_a_light_change_and_ignores_its_own_writes(tmp_path):
    live = sys.modules[standalone.MODULE + ".addon.live"]
    scene = _baked_cornell(tmp_path)
    before = _colours(scene)
    scene.radiosity.live_relight = True
    if bpy.app.timers.is_registered(live.tick):
        bpy.app.timers.unregister(live.tick)
    bpy.context.view_layer.update()
    assert not bpy.app.timers.is_registered(live.tick)  # a settings change is no light change
    bpy.data.materials["light"].node_tree.nodes["Emission"].inputs["Strength"].default_value *= 2.0
    bpy.context.view_layer.update()
    # the change scheduled one relight (timers do not run in background mode: run it here)
    assert bpy.app.timers.is_registered(live.tick)
    bpy.app.timers.unregister(live.tick)
    live.tick()
    after = _colours(scene)
    np.testing.assert_allclose(after["floor"], 2 * before["floor"], rtol=1e-4)
    assert bpy.context.window_manager.radiosity_runtime.live_status.startswith("Live: relit")
    bpy.context.view_layer.update()  # the relight's own writes
    assert not bpy.app.timers.is_registered(live.tick)
    scene.objects["tall_block"].location.x += 0.05
    bpy.data.materials["light"].node_tree.nodes["Emission"].inputs["Strength"].default_value *= 2.0
    bpy.context.view_layer.update()
    bpy.app.timers.unregister(live.tick)
    live.tick()
    assert "geometry" in bpy.context.window_manager.radiosity_runtime.live_status
    np.testing.assert_array_equal(_colours(scene)["floor"], after["floor"])


def test_cli_bake_of_some_objects_reuses_a_fitting_cache(tmp_path, capsys):
    src = cornell_blend(tmp_path)
    cache = tmp_path / "cache"
    baked = str(tmp_path / "baked.blend")
    assert cli.command(["bake", src, "-o", baked, "--quality", "draft", "--cache", str(cache)]) == 0
    bpy.ops.wm.open_mainfile(filepath=baked, load_ui=False)
    first = _colours(bpy.context.scene)
    _change_light_and_colours()
    changed = str(tmp_path / "changed.blend")
    bpy.ops.wm.save_as_mainfile(filepath=changed)
    part = str(tmp_path / "part.blend")
    capsys.readouterr()
    assert cli.command(["bake", changed, "-o", part, "--quality", "draft", "--objects", "floor",
                        "--cache", str(cache), "--json"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["reused"] and line["rays"] == 0 and line["meshes"] == ["floor"]
    full = str(tmp_path / "full.blend")
    assert cli.command(["bake", changed, "-o", full, "--quality", "draft"]) == 0
    bpy.ops.wm.open_mainfile(filepath=full, load_ui=False)
    want = _colours(bpy.context.scene)
    bpy.ops.wm.open_mainfile(filepath=part, load_ui=False)
    got = _colours(bpy.context.scene)
    _assert_same({"floor": got["floor"]}, {"floor": want["floor"]})
    np.testing.assert_array_equal(got["back_wall"], first["back_wall"])
    # other settings than the cached bake's: traced anew, and said
    capsys.readouterr()
    assert cli.command(["bake", changed, "-o", part, "--quality", "medium", "--objects", "floor",
                        "--cache", str(cache)]) == 0
    assert "tracing anew" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("name", ["cornell_box", "lamp_room", "window_room"])
def test_the_estimate_is_within_a_factor_of_two_of_the_bake(tmp_path, name):
    # the estimate's own ray-rate measurement and the bake run back to back in this process:
    # a busy machine slows both alike
    job_mod = sys.modules[standalone.MODULE + ".addon.job"]
    from sample_blends import make_samples
    path = str(tmp_path / f"{name}.blend")
    {"cornell_box": make_samples.cornell, "lamp_room": make_samples.lamp_room,
     "window_room": make_samples.window_room}[name](path)
    bpy.ops.wm.open_mainfile(filepath=path, load_ui=False)
    job = job_mod.BakeJob(bpy.context, bpy.context.scene.radiosity)
    predicted = job.estimate()["seconds"]
    job.run()
    measured = job.result.stats["seconds"]
    assert 0.5 <= predicted / measured <= 2.0, (predicted, measured)


def test_live_relight_of_a_lightmap_settles_after_its_own_writes(tmp_path):
    live = sys.modules[standalone.MODULE + ".addon.live"]
    s = _baked_cornell(tmp_path, lightmap=True).radiosity
    image = next(im for im in bpy.data.images if im.get("radiosity_lightmap"))
    first = np.array(image.pixels[:])
    s.live_relight = True
    bpy.data.materials["light"].node_tree.nodes["Emission"].inputs["Strength"].default_value *= 2.0
    writes = 0
    for _ in range(4):  # the relight's writes hook materials: updates that must die out
        bpy.context.view_layer.update()
        if not bpy.app.timers.is_registered(live.tick):
            break
        bpy.app.timers.unregister(live.tick)
        before = np.array(image.pixels[:])
        live.tick()
        writes += not np.array_equal(before, np.array(image.pixels[:]))
    assert not bpy.app.timers.is_registered(live.tick) and writes == 1
    np.testing.assert_allclose(np.array(image.pixels[:]).reshape(-1, 4)[:, :3].mean(),
                               2 * first.reshape(-1, 4)[:, :3].mean(), rtol=1e-3)
