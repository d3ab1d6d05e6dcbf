"""Converged Cycles references for triangle scenes, through the bpy module.

Patch means come from an image bake: every patch gets its own square cell in a UV atlas,
mapped affinely, so the texels inside a cell are evenly spread over the patch and their
mean is the patch's mean radiance. Settings as docs/ACCURACY.md describes (bounces 128, no
clamp, no light threshold, no denoising, a black world unless a sky is asked for), and
transparent bounces 128 so that rays pass through light objects instead of ending on them.
"""
import numpy as np


def converged_cycles(scene, samples):
    c = scene.cycles
    scene.render.engine = "CYCLES"
    c.device = "CPU"
    c.samples = samples
    c.use_denoising = False
    c.use_adaptive_sampling = False
    c.max_bounces = c.diffuse_bounces = 128
    c.glossy_bounces = c.transmission_bounces = c.volume_bounces = 0
    # Cycles counts every hit on a light object (a point or spot light's sphere, an area
    # light's quad) as a transparent bounce and ends the path once transparent_max_bounces is
    # reached: at 0 each light becomes an opaque black card to indirect rays, and the lamp
    # room came out 1.3-2.3 % dark on every object. Lights let light through (docs/ACCURACY.md).
    c.transparent_max_bounces = 128
    c.sample_clamp_direct = c.sample_clamp_indirect = 0.0
    c.light_sampling_threshold = 0.0
    c.caustics_reflective = c.caustics_refractive = False
    # Filter Glossy blurs mirrors and glass seen after a diffuse bounce, and the light it
    # spreads is partly lost: at its default of 1 cornell_spheres' floor came out 13-15 %
    # darker than with it off, the walls 3-5 %, while the light with it off matches ours
    c.blur_glossy = 0.0
    scene.render.threads_mode = "FIXED"
    scene.render.threads = 2


# sample scenes with mirrors or glass: their bake references follow light through them (the
# true light on the diffuse surfaces around them, caustics included), as the camera renders do
SPECULAR_SCENES = {"cornell_spheres": 32}


def specular_paths(scene, bounces):
    """Glossy and transmission bounces, caustics on: light through and off mirrors and glass."""
    c = scene.cycles
    c.glossy_bounces = c.transmission_bounces = bounces
    c.caustics_reflective = c.caustics_refractive = bounces > 0


def _specular_bounces(blend_path, given):
    import os
    return SPECULAR_SCENES.get(os.path.splitext(os.path.basename(blend_path))[0], 0) if given is None else given


def make_world(bpy, sky):
    world = bpy.data.worlds.new("World")
    world.use_nodes = True
    bg = world.node_tree.nodes.get("Background")
    bg.inputs["Color"].default_value = (*[float(x) for x in sky], 1.0)
    bg.inputs["Strength"].default_value = 1.0
    return world


def material(bpy, name, albedo, emission):
    m = bpy.data.materials.new(name)
    m.use_nodes = True
    nt = m.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    diff = nt.nodes.new("ShaderNodeBsdfDiffuse")
    diff.inputs["Color"].default_value = (*albedo, 1.0)
    diff.inputs["Roughness"].default_value = 0.0
    strength = float(max(emission))
    if strength > 0:
        em = nt.nodes.new("ShaderNodeEmission")
        em.inputs["Color"].default_value = (*[e / strength for e in emission], 1.0)
        em.inputs["Strength"].default_value = strength
        add = nt.nodes.new("ShaderNodeAddShader")
        nt.links.new(diff.outputs[0], add.inputs[0])
        nt.links.new(em.outputs[0], add.inputs[1])
        nt.links.new(add.outputs[0], out.inputs["Surface"])
    else:
        nt.links.new(diff.outputs[0], out.inputs["Surface"])
    return m


def patch_reference(corners, albedo, emission, lights_fn=None, sky=(0, 0, 0), samples=1024,
                    cell=8, bake_type="COMBINED"):
    """Mean Cycles bake value over each patch (front side). corners (P,3,3); albedo and
    emission (P,3). lights_fn(bpy, scene) may add light objects. Returns (P, 3)."""
    import bpy
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    converged_cycles(scene, samples)
    scene.world = make_world(bpy, sky)
    P = len(corners)
    grid = int(np.ceil(np.sqrt(P)))
    res = grid * cell
    mesh = bpy.data.meshes.new("ref")
    mesh.from_pydata(corners.reshape(-1, 3).tolist(), [], np.arange(3 * P).reshape(P, 3).tolist())
    uv = mesh.uv_layers.new(name="UVMap")
    cx, cy = (np.arange(P) % grid) * cell, (np.arange(P) // grid) * cell
    m, L = 0.5, cell - 1.5
    loc = np.stack([np.stack([cx + m, cy + m], 1), np.stack([cx + m + L, cy + m], 1),
                    np.stack([cx + m, cy + m + L], 1)], 1) / res
    uv.data.foreach_set("uv", loc.reshape(-1).astype(np.float32))
    # one material per distinct (albedo, emission)
    key = np.concatenate([albedo, emission], 1)
    ukey, inv = np.unique(np.round(key, 9), axis=0, return_inverse=True)
    image = bpy.data.images.new("bake", res, res, float_buffer=True, alpha=False)
    for k, row in enumerate(ukey):
        mat = material(bpy, f"m{k}", tuple(row[:3]), tuple(row[3:]))
        tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
        tex.image = image
        mat.node_tree.nodes.active = tex
        mesh.materials.append(mat)
    mesh.polygons.foreach_set("material_index", inv.reshape(-1).astype(np.int32))
    mesh.update()
    ob = bpy.data.objects.new("ref", mesh)
    scene.collection.objects.link(ob)
    if lights_fn is not None:
        lights_fn(bpy, scene)
    bpy.context.view_layer.objects.active = ob
    ob.select_set(True)
    scene.render.bake.margin = 0
    if bake_type == "DIFFUSE":
        scene.render.bake.use_pass_direct = scene.render.bake.use_pass_indirect = True
        scene.render.bake.use_pass_color = False
    bpy.ops.object.bake(type=bake_type, target="IMAGE_TEXTURES", use_clear=True, margin=0)
    px = np.empty(res * res * 4, np.float32)
    image.pixels.foreach_get(px)
    px = px.reshape(res, res, 4)[..., :3]  # rows from the bottom, like UV v
    # texel centres strictly inside each cell's triangle
    i = np.arange(cell) + 0.5
    X, Y = np.meshgrid(i, i)
    a, b = (X - m) / L, (Y - m) / L
    d = 0.6 / L
    inside = (a > d) & (b > d) & (a + b < 1 - d)
    xs, ys = (X[inside] - 0.5).astype(int), (Y[inside] - 0.5).astype(int)
    return px[cy[:, None] + ys[None, :], cx[:, None] + xs[None, :]].mean(1)


def vertex_bake(blend_path, samples, bake_type="COMBINED", specular_bounces=None, seed=0):
    """Cycles' bake to colour attributes for every mesh of a .blend: {object: (loops, 3)}.
    COMBINED gives outgoing radiance; DIFFUSE (direct + indirect, no colour) gives E/pi.
    specular_bounces: None = SPECULAR_SCENES' count for this .blend (0 for diffuse scenes).
    The references use seed 0; a bake measured against one needs another seed, or its
    samples are the reference's first ones."""
    import bpy
    bpy.ops.wm.open_mainfile(filepath=blend_path, load_ui=False)
    scene = bpy.context.scene
    converged_cycles(scene, samples)
    specular_paths(scene, _specular_bounces(blend_path, specular_bounces))
    scene.cycles.seed = seed
    meshes = [ob for ob in scene.objects if ob.type == "MESH" and not ob.hide_render]
    for ob in scene.objects:
        ob.select_set(ob in meshes)
    bpy.context.view_layer.objects.active = meshes[0]
    for ob in meshes:
        attr = ob.data.color_attributes.new("CyclesRef", "FLOAT_COLOR", "CORNER")
        ob.data.color_attributes.active_color = attr
    bake = scene.render.bake
    if bake_type == "DIFFUSE":
        bake.use_pass_direct = bake.use_pass_indirect = True
        bake.use_pass_color = False
    bpy.ops.object.bake(type=bake_type, target="VERTEX_COLORS")
    out = {}
    for ob in meshes:
        px = np.empty(len(ob.data.loops) * 4, np.float32)
        ob.data.color_attributes["CyclesRef"].data.foreach_get("color", px)
        out[ob.name] = px.reshape(-1, 4)[:, :3].astype(np.float64)
    return out


def lightmap_bake(blend_path, loop_uvs, size, samples, margin=0, seed=0, specular_bounces=None):
    """Cycles' DIFFUSE bake (direct + indirect, no colour: E/pi) into one size x size float
    image, through a "Lightmap" UV map set from loop_uvs {object: (loops, 2)}. Returns the
    (size, size, 4) pixels, row 0 at the bottom; alpha 0 where Cycles wrote nothing.
    specular_bounces as in vertex_bake."""
    import bpy
    bpy.ops.wm.open_mainfile(filepath=blend_path, load_ui=False)
    scene = bpy.context.scene
    converged_cycles(scene, samples)
    specular_paths(scene, _specular_bounces(blend_path, specular_bounces))
    scene.cycles.seed = seed
    image = bpy.data.images.new("CyclesLightmap", size, size, alpha=True, float_buffer=True)
    image.generated_color = (0, 0, 0, 0)
    meshes = [bpy.data.objects[name] for name in loop_uvs]
    for ob in scene.objects:
        ob.select_set(ob in meshes)
    bpy.context.view_layer.objects.active = meshes[0]
    for ob in meshes:
        layer = ob.data.uv_layers.get("Lightmap") or ob.data.uv_layers.new(name="Lightmap")
        layer.uv.foreach_set("vector", np.asarray(loop_uvs[ob.name], np.float32).reshape(-1))
        ob.data.uv_layers.active = layer
        for slot in ob.material_slots:
            nt = slot.material.node_tree
            node = nt.nodes.get("CyclesLightmap") or nt.nodes.new("ShaderNodeTexImage")
            node.name = "CyclesLightmap"
            node.image = image
            nt.nodes.active = node
    bake = scene.render.bake
    bake.use_pass_direct = bake.use_pass_indirect = True
    bake.use_pass_color = False
    bake.margin = margin
    bake.use_clear = True
    bpy.ops.object.bake(type="DIFFUSE", target="IMAGE_TEXTURES", uv_layer="Lightmap", margin=margin)
    px = np.empty(size * size * 4, np.float32)
    image.pixels.foreach_get(px)
    return px.reshape(size, size, 4)


def camera_render(blend_path, samples, width, height, seed=0, specular_bounces=32):
    """A Cycles render from the scene's camera, linear float (height, width, 3), row 0 at the
    bottom. Settings as converged_cycles, with glossy and transmission bounces for mirrors
    and glass, caustics left on (they are what Cycles' picture has), and a 1-pixel box filter
    so that each pixel is its own square's mean, as the preview's."""
    import os
    import tempfile

    import bpy
    bpy.ops.wm.open_mainfile(filepath=blend_path, load_ui=False)
    scene = bpy.context.scene
    converged_cycles(scene, samples)
    specular_paths(scene, specular_bounces)
    c = scene.cycles
    c.seed = seed
    c.pixel_filter_type = "BOX"
    c.filter_width = 1.0
    r = scene.render
    r.resolution_x, r.resolution_y, r.resolution_percentage = width, height, 100
    r.use_border = False
    r.image_settings.file_format = "OPEN_EXR"
    r.image_settings.color_depth = "32"
    scene.view_settings.view_transform = "Standard"
    path = os.path.join(tempfile.mkdtemp(prefix="cycles-render-"), "render.exr")
    r.filepath = path
    bpy.ops.render.render(write_still=True)
    image = bpy.data.images.load(path)
    px = np.empty(width * height * 4, np.float32)
    image.pixels.foreach_get(px)
    bpy.data.images.remove(image)
    os.remove(path)
    return px.reshape(height, width, 4)[..., :3].copy()


def extension_uvs(blend, size):
    """The "Lightmap" UVs the extension makes for a shared size x size atlas: {object: (loops, 2)}."""
    import os
    import sys

    import bpy
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
                                    "addon"))
    import standalone
    standalone.load_extension()
    bpy.ops.wm.open_mainfile(filepath=blend, load_ui=False)
    s = bpy.context.scene.radiosity
    s.target, s.lightmap_size, s.lightmap_resolution, s.quality = "LIGHTMAP", "RESOLUTION", size, "draft"
    assert bpy.ops.radiosity.bake() == {"FINISHED"}
    uvs = {}
    for ob in bpy.context.scene.objects:
        if ob.type == "MESH" and ob.data.uv_layers.get("Lightmap") is not None:
            uv = np.empty(len(ob.data.loops) * 2, np.float32)
            ob.data.uv_layers["Lightmap"].uv.foreach_get("vector", uv)
            uvs[ob.name] = uv.reshape(-1, 2)
    return uvs
