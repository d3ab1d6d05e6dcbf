"""Our colour-attribute bake of a sample .blend against its Cycles reference in tests/data.
Needs bpy with the extension enabled (standalone.load_extension()); used by the tests and by
bench/agreement.py, which prints the figures docs/ACCURACY.md quotes."""
import os

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # the repository

# objects left out of the colour-attribute error: surfaces whose look is view-dependent (a
# mirror, a glass ball), which a radiosity bake does not claim to give; their COMBINED bake
# in Cycles is what the bake's view from the normal reflects
NOT_DIFFUSE = {"cornell_spheres": ("mirror_sphere", "glass_sphere")}


def compared(scene, name):
    """Whether object `name` of sample scene `scene` counts in the colour-attribute error
    (not the light, nor a view-dependent surface: NOT_DIFFUSE)."""
    return name != "light" and name not in NOT_DIFFUSE.get(scene, ())


def loop_colours(ob, name="Radiosity"):
    a = ob.data.color_attributes[name]
    px = np.empty(len(ob.data.loops) * 4, np.float32)
    a.data.foreach_get("color", px)
    return px.reshape(-1, 4)[:, :3].astype(np.float64)


def reference_corners(ref, key, obj):
    """One mesh's corners in a vertex reference (an opened tests/data/<scene>_vertex.npz):
    (reference, its own noise per value). With a second seed's bake (<key>_b/), the
    reference is the two bakes' mean and its noise (a - b) / 2 (a mean of two independent
    bakes has half the variance of one); otherwise the one bake and zero."""
    a = ref[f"{key}/{obj}"]
    if f"{key}_b/{obj}" not in ref.files:
        return a, np.zeros_like(a)
    b = ref[f"{key}_b/{obj}"]
    return 0.5 * (a + b), 0.5 * (a - b)


def relative_rms(ours, ref, noise=None):
    """RMS relative error over the values (n, 3) whose reference is above 2 % of its mean;
    noise (same shape: the reference's own, per value) is taken out of the mean square."""
    lum = ref.mean(-1)
    lit = lum > 0.02 * lum.mean()
    r = np.maximum(ref[lit], 1e-12)
    e2 = (((ours[lit] - ref[lit]) / r) ** 2).mean()
    if noise is not None:
        e2 -= ((noise[lit] / r) ** 2).mean()
    return float(np.sqrt(max(e2, 0.0)))


def baked_corners(name, content, key, quality=None, settings=None):
    """Bake sample_blends/<name>.blend at medium (the file's setting; or `quality`; settings:
    more scene.radiosity properties by name): per mesh (name, our corners, the Cycles
    reference in tests/data, its noise: reference_corners) of the objects that count
    (compared), and the level below which a corner counts as dark (2 % of the scene's mean
    reference: corners under the blocks, where any absolute error is a large relative one)."""
    import bpy
    ref = np.load(os.path.join(ROOT, "tests", "data", f"{name}_vertex.npz"))
    bpy.ops.wm.open_mainfile(filepath=os.path.join(ROOT, "sample_blends", f"{name}.blend"), load_ui=False)
    scene = bpy.context.scene
    scene.radiosity.content = content
    if quality is not None:
        scene.radiosity.quality = quality
    for prop, value in (settings or {}).items():
        setattr(scene.radiosity, prop, value)
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    meshes = [(ob.name, loop_colours(ob), *reference_corners(ref, key, ob.name))
              for ob in scene.objects if ob.type == "MESH" and compared(name, ob.name)]
    dark = 0.02 * np.concatenate([m[2] for m in meshes]).mean()
    return meshes, dark


def corner_agreement(name, content, key, quality=None):
    """baked_corners compared: (per-object mean ratios, mean relative error over the lit
    corners)."""
    meshes, dark = baked_corners(name, content, key, quality)
    errs = []
    for _, ours, cyc, _ in meshes:
        lit = cyc.mean(1) > dark
        errs.append((np.abs(ours - cyc)[lit] / cyc[lit]).mean(1))
    ratios = {n: ours.mean(0) / cyc.mean(0) for n, ours, cyc, _ in meshes}
    return ratios, float(np.concatenate(errs).mean())


def corner_rms(name, quality):
    """RMS of the lit corners' relative COMBINED error, the reference's noise taken out:
    unlike corner_agreement's mean, it is led by the worst corners (a few far off)."""
    meshes, _ = baked_corners(name, "COMBINED", "combined", quality)
    return relative_rms(*(np.concatenate([m[i] for m in meshes]) for i in (1, 2, 3)))


def lightmap_agreement(quality="medium", scene="cornell_box", settings=None):
    """Bake a sample scene's lightmap (light only; the Cornell box by default) onto the UVs
    stored with its Cycles reference (tests/data/cornell_lightmap.npz, or
    <scene>_lightmap.npz) and compare texel by texel where Cycles
    wrote a value. The reference is the mean of two independent Cycles bakes a and b; its
    own noise, ((a - b) / 2)^2 per texel, is taken out of the mean squared error, so what is
    left estimates our error against the converged limit. Texels darker than 2 % of the
    reference's mean are left out; settings: more scene.radiosity properties by name.
    Returns dict(rms, raw_rms, reference_noise, texels, ours (H, W, 3), reference (H, W, 3),
    compared (H, W))."""
    import bpy
    name = "cornell_lightmap.npz" if scene == "cornell_box" else f"{scene}_lightmap.npz"
    ref = np.load(os.path.join(ROOT, "tests", "data", name))
    size = int(ref["size"])
    bpy.ops.wm.open_mainfile(filepath=os.path.join(ROOT, "sample_blends", f"{scene}.blend"), load_ui=False)
    for key in ref.files:
        if key.startswith("uv/"):
            mesh = bpy.data.objects[key[3:]].data
            layer = mesh.uv_layers.get("Lightmap") or mesh.uv_layers.new(name="Lightmap")
            layer.uv.foreach_set("vector", ref[key].astype(np.float32).reshape(-1))
    s = bpy.context.scene.radiosity
    s.target, s.lightmap_size, s.lightmap_resolution, s.quality = "LIGHTMAP", "RESOLUTION", size, quality
    s.lightmap_content, s.reuse_uv, s.reunwrap_invalid = "LIGHT", True, False
    for prop, value in (settings or {}).items():
        setattr(s, prop, value)
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    image = bpy.data.images["Radiosity_lightmap"]
    px = np.empty(size * size * 4, np.float32)
    image.pixels.foreach_get(px)
    ours = px.reshape(size, size, 4)[..., :3].astype(np.float64)
    # our valid texels: alpha 1 where the texel was sampled on the surface (not inside a solid)
    return dict(lightmap_rms(ref, ours, px.reshape(size, size, 4)[..., 3] > 0.5), ours=ours)


def lightmap_rms(ref, ours, valid=None):
    """RMS relative error of a lightmap ours (H, W, 3) against the lightmap reference (an
    npz with image_a, image_b), the reference's own noise taken out (see lightmap_agreement),
    over texels both bakes sampled (valid: ours, (H, W); None = all)."""
    a, b = ref["image_a"].astype(np.float64), ref["image_b"].astype(np.float64)
    cyc = 0.5 * (a[..., :3] + b[..., :3])
    written = (a[..., 3] > 0) & (b[..., 3] > 0)
    if valid is not None:
        written &= valid
    lit = written & (cyc.mean(-1) > 0.02 * cyc[written].mean())
    r = np.maximum(cyc[lit], 1e-12)
    err2 = ((ours[lit] - cyc[lit]) / r) ** 2
    noise2 = ((a[lit, :3] - b[lit, :3]) / (2 * r)) ** 2
    return dict(rms=float(np.sqrt(max(err2.mean() - noise2.mean(), 0.0))), raw_rms=float(np.sqrt(err2.mean())),
                reference_noise=float(np.sqrt(noise2.mean())), texels=int(lit.sum()), reference=cyc, compared=lit)
