"""Our colour-attribute bake of a sample .blend against its Cycles reference in tests/data.
Needs bpy with the extension enabled (standalone.load_extension()); used by the tests and by
bench/agreement.py, which prints the figures the README quotes."""
import os

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def loop_colours(ob, name="Radiosity"):
    a = ob.data.color_attributes[name]
    px = np.empty(len(ob.data.loops) * 4, np.float32)
    a.data.foreach_get("color", px)
    return px.reshape(-1, 4)[:, :3].astype(np.float64)


def corner_agreement(name, content, key):
    """Bake sample_blends/<name>.blend at medium and compare every mesh's corners with the
    Cycles bake in tests/data: (per-object mean ratios, mean relative error over corners).
    Corners darker than 2 % of the scene's mean reference are left out of the relative error
    (they sit under the blocks, where any absolute error is a large relative one)."""
    import bpy
    ref = np.load(os.path.join(ROOT, "tests", "data", f"{name}_vertex.npz"))
    bpy.ops.wm.open_mainfile(filepath=os.path.join(ROOT, "sample_blends", f"{name}.blend"), load_ui=False)
    scene = bpy.context.scene
    scene.radiosity.content = content
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    meshes = [ob for ob in scene.objects if ob.type == "MESH" and ob.name != "light"]
    allref = np.concatenate([ref[f"{key}/{ob.name}"] for ob in meshes])
    dark = 0.02 * allref.mean()
    errs, ratios = [], {}
    for ob in meshes:
        ours, cyc = loop_colours(ob), ref[f"{key}/{ob.name}"]
        lit = cyc.mean(1) > dark
        errs.append((np.abs(ours - cyc)[lit] / cyc[lit]).mean(1))
        ratios[ob.name] = ours.mean(0) / cyc.mean(0)
    return ratios, float(np.concatenate(errs).mean())
