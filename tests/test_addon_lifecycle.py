"""The extension around a running bake, in the real bpy module: a file change while the worker
runs, Edit Mode, Repeat Last."""
import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

bpy = pytest.importorskip("bpy")
sys.path.insert(0, os.path.join(ROOT, "addon"))
import standalone  # noqa: E402

from tests.support.blends import cornell_blend  # noqa: E402

standalone.load_extension()
operators = sys.modules[standalone.MODULE + ".addon.operators"]
job_mod = sys.modules[standalone.MODULE + ".addon.job"]


def _start(quality="high"):
    """A bake on its worker thread, begun as the operator's invoke() begins it."""
    bpy.context.scene.radiosity.quality = quality
    job = job_mod.BakeJob(bpy.context, bpy.context.scene.radiosity)
    operators.begin_threaded(bpy.context, job)
    assert bpy.context.window_manager.radiosity_runtime.running
    return job


@pytest.mark.parametrize("load_ui", [False, True])
def test_opening_a_file_cancels_the_running_bake_and_resets_its_state(tmp_path, load_ui):
    path = cornell_blend(tmp_path)
    job = _start()
    assert not job.done
    bpy.ops.wm.open_mainfile(filepath=path, load_ui=load_ui)
    assert job.done and job.cancelled and job.result is None
    rt = bpy.context.window_manager.radiosity_runtime
    assert not rt.running and rt.stage == ""
    # nothing was written, and Bake is offered again
    for ob in bpy.context.scene.objects:
        if ob.type == "MESH":
            assert "Radiosity" not in ob.data.attributes
    assert bpy.ops.radiosity.bake.poll()


def test_a_new_file_cancels_the_running_bake(tmp_path):
    cornell_blend(tmp_path)
    job = _start()
    bpy.ops.wm.read_homefile(use_empty=True)
    assert job.done and job.cancelled
    assert not bpy.context.window_manager.radiosity_runtime.running


def test_a_bake_and_a_clear_in_edit_mode_write_the_mesh_and_return_to_it(tmp_path):
    cornell_blend(tmp_path)
    scene = bpy.context.scene
    scene.radiosity.quality = "draft"
    ob = next(o for o in scene.objects if o.type == "MESH")
    bpy.context.view_layer.objects.active = ob
    ob.select_set(True)
    bpy.ops.object.mode_set(mode="EDIT")
    assert bpy.context.mode == "EDIT_MESH"
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    assert bpy.context.mode == "EDIT_MESH"
    bpy.ops.object.mode_set(mode="OBJECT")
    attr = ob.data.attributes["Radiosity"]
    assert len(attr.data) == len(ob.data.loops)
    values = np.empty(len(ob.data.loops) * 4, np.float32)
    attr.data.foreach_get("color", values)
    assert values.reshape(-1, 4)[:, :3].max() > 0
    bpy.ops.object.mode_set(mode="EDIT")
    assert bpy.ops.radiosity.clear() == {"FINISHED"}
    assert bpy.context.mode == "EDIT_MESH"
    bpy.ops.object.mode_set(mode="OBJECT")
    assert "Radiosity" not in ob.data.attributes


def test_the_bake_is_not_offered_to_repeat_last():
    """Repeat Last and Adjust Last Operation re-run the last registered operator through
    execute(): a whole bake with no progress and no cancel. The bake is not registered (so
    neither offers it) and stays undoable. Headless bpy keeps no operator history, so the
    declaration is what can be checked here; README says what a window shows."""
    options = bpy.types.RADIOSITY_OT_bake.bl_options
    assert "REGISTER" not in options and "UNDO" in options


def _finish_threaded(job):
    assert job.join(120)
    operators.end_threaded(bpy.context.window_manager)
    assert job.error is None and not job.cancelled
    return job.finish()


def test_a_mesh_edited_while_the_bake_runs_is_not_written_and_the_rest_is_warned(tmp_path):
    cornell_blend(tmp_path)
    meshes = [ob for ob in bpy.context.scene.objects if ob.type == "MESH"]
    job = _start("draft")
    moved = meshes[0]
    moved.data.vertices[0].co.z += 0.05  # the user keeps modelling meanwhile
    written = _finish_threaded(job)
    assert moved.name not in written
    assert "Radiosity" not in moved.data.attributes
    assert set(written) == {ob.name for ob in meshes[1:]}
    texts = [t for _, t in job.messages]
    assert any(moved.name in t and "not written" in t for t in texts)
    assert any("the scene changed while the bake ran" in t for t in texts)


def test_a_light_changed_while_the_bake_runs_is_said(tmp_path):
    cornell_blend(tmp_path)
    job = _start("draft")
    for mat in bpy.data.materials:  # the Cornell lamp is an emissive material
        for node in mat.node_tree.nodes if mat.node_tree else ():
            if node.type == "EMISSION" or "Emission Strength" in node.inputs:
                socket = node.inputs["Strength"] if node.type == "EMISSION" else node.inputs["Emission Strength"]
                socket.default_value *= 2.0
    written = _finish_threaded(job)
    assert written
    assert any("the scene changed while the bake ran" in t for _, t in job.messages)


def test_an_untouched_scene_is_written_without_a_word(tmp_path):
    cornell_blend(tmp_path)
    job = _start("draft")
    written = _finish_threaded(job)
    assert len(written) == sum(ob.type == "MESH" for ob in bpy.context.scene.objects)
    assert not any("while the bake ran" in t for _, t in job.messages)


def test_a_lightmap_bake_writes_nothing_when_a_mesh_changed_meanwhile(tmp_path):
    """Its meshes share the atlas: one stale chart would leave the image half wrong."""
    cornell_blend(tmp_path)
    s = bpy.context.scene.radiosity
    s.target, s.lightmap_size, s.lightmap_resolution = "LIGHTMAP", "RESOLUTION", 64
    meshes = [ob for ob in bpy.context.scene.objects if ob.type == "MESH"]
    images = set(bpy.data.images.keys())
    job = _start("draft")
    meshes[0].data.vertices[0].co.z += 0.05
    assert _finish_threaded(job) == []
    assert set(bpy.data.images.keys()) == images
    assert all("Lightmap" not in ob.data.uv_layers for ob in meshes)
    assert any(kind == "ERROR" and "no lightmap written" in t and meshes[0].name in t for kind, t in job.messages)
