"""Lightmaps into the .blend (main thread only): the "Lightmap" UV maps, the float images,
and a removable hook in each material so that EEVEE shows the baked light (through an
output of its own targeted at EEVEE: Cycles and exporters keep the user's shading).

Everything made here carries the custom property MARK, so Clear removes exactly that: the
hooks (restoring the links they replaced), the node groups, the images and the UV maps it
made, and nothing else.
"""
import json

import bpy
import numpy as np

from ..extract import LIGHTMAP_UV

MARK = "radiosity_lightmap"
DIRECTIONAL = "radiosity_directional_of"  # on a directional lightmap's extra images: its lightmap's name
L1_AXES = "xyz"
DOMINANT = "dominant"  # the radiosity_axis of a dominant-direction image
HOOK_NAME = "Radiosity Lightmap"
OUTPUT_NAME = "Radiosity Lightmap Output"  # the EEVEE output the hook feeds


def foreign_uv_maps(objects):
    """Objects whose mesh has a "Lightmap" UV map that this extension did not make."""
    return [ob.name for ob in objects if ob.type == "MESH" and ob.data.uv_layers.get(LIGHTMAP_UV) is not None
            and not ob.data.get(MARK)]


def write_uv(mesh, loop_uv):
    layer = mesh.uv_layers.get(LIGHTMAP_UV)
    if layer is None:
        active = mesh.uv_layers.active_index
        layer = mesh.uv_layers.new(name=LIGHTMAP_UV, do_init=False)
        mesh[MARK] = True  # the map is ours: Clear removes it
        if active >= 0:
            mesh.uv_layers.active_index = active
    layer.uv.foreach_set("vector", np.asarray(loop_uv, np.float32).reshape(-1))
    mesh.update()


def write_image(name, rgb, info, valid=None):
    """A linear float image holding rgb (H, W, 3), packed into the .blend; alpha is 1 on the
    texels sampled on the surface and 0 on those filled from their neighbours (padding,
    texels inside solids), so a viewer can tell them apart. Given four channels, the fourth
    is the alpha."""
    h, w = rgb.shape[:2]
    image = bpy.data.images.get(name)
    if image is not None and image.get(MARK) and tuple(image.size) == (w, h) and image.is_float:
        pass  # baked again at the same size: refill it, the hooks keep pointing at it
    else:
        if image is not None and image.get(MARK):
            bpy.data.images.remove(image)
        image = bpy.data.images.new(name, w, h, alpha=False, float_buffer=True)
        image[MARK] = True
    image.colorspace_settings.name = "Linear Rec.709"
    rgba = np.ones((h, w, 4), np.float32)
    rgba[..., :3] = rgb[..., :3]
    if rgb.shape[-1] == 4:
        rgba[..., 3] = rgb[..., 3]
    elif valid is not None:
        rgba[..., 3] = valid
    image.pixels.foreach_set(rgba.reshape(-1))
    image.file_format = "OPEN_EXR"
    image.pack()
    image.use_fake_user = True  # kept on save even where no material shows it
    image["radiosity_info"] = json.dumps(info)
    return image


def _socket(sockets, identifier):
    return next(s for s in sockets if s.identifier == identifier)


def _hook_group(image, content):
    name = f"{HOOK_NAME}: {image.name}"
    group = bpy.data.node_groups.get(name)
    if group is not None and group.get(MARK) == content:
        group.nodes["Lightmap Image"].image = image
        return group
    if group is not None:
        bpy.data.node_groups.remove(group)
    group = bpy.data.node_groups.new(name, "ShaderNodeTree")
    group[MARK] = content
    group.interface.new_socket("Base Color", in_out="INPUT", socket_type="NodeSocketColor")
    group.interface.new_socket("Surface", in_out="OUTPUT", socket_type="NodeSocketShader")
    nodes, links = group.nodes, group.links
    gin, gout = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")
    uv = nodes.new("ShaderNodeUVMap")
    uv.uv_map = LIGHTMAP_UV
    tex = nodes.new("ShaderNodeTexImage")
    tex.name = "Lightmap Image"
    tex.image = image
    tex.interpolation = "Linear"
    tex.extension = "EXTEND"
    links.new(uv.outputs["UV"], tex.inputs["Vector"])
    emit = nodes.new("ShaderNodeEmission")
    if content == "LIGHT":
        # light only: the engine's albedo times the baked incident light
        mul = nodes.new("ShaderNodeMix")
        mul.data_type = "RGBA"
        mul.blend_type = "MULTIPLY"
        _socket(mul.inputs, "Factor_Float").default_value = 1.0
        links.new(gin.outputs["Base Color"], _socket(mul.inputs, "A_Color"))
        links.new(tex.outputs["Color"], _socket(mul.inputs, "B_Color"))
        links.new(_socket(mul.outputs, "Result_Color"), emit.inputs["Color"])
    else:
        links.new(tex.outputs["Color"], emit.inputs["Color"])
    links.new(emit.outputs["Emission"], gout.inputs["Surface"])
    return group


def _user_output(tree):
    """The material output EEVEE would use, among the user's (ours left out): one targeted at
    EEVEE, else one for all renderers; the active one first, as Blender picks them."""
    outs = [n for n in tree.nodes if n.type == "OUTPUT_MATERIAL" and not n.get(MARK)]
    for target in ("EEVEE", "ALL"):
        found = [n for n in outs if n.target == target]
        if found:
            return next((n for n in found if n.is_active_output), found[0])
    return None


def _base_colour_socket(node):
    if node is None:
        return None
    for name in ("Base Color", "Color"):
        s = node.inputs.get(name)
        if s is not None and s.type == "RGBA":
            return s
    return None


def hook_material(mat, image, content):
    """Show the lightmap in EEVEE through a hook in the material; returns False when the
    material has no node tree or output to hook into. Where the material's output serves
    all renderers, the hook feeds an output of its own targeted at EEVEE, so Cycles, the
    glTF exporter and other engines keep the user's shading (normal maps, specular); only a
    material with an EEVEE output of the user's own has that output's surface rerouted."""
    if mat is None or mat.node_tree is None or mat.library is not None:
        return False
    tree = mat.node_tree
    user = _user_output(tree)
    if user is None:
        return False
    surface = user.inputs["Surface"]
    if surface.is_linked and surface.links[0].from_node.type == "EMISSION":
        return False  # a lamp's material shows its own emission, not the light falling on it
    group = _hook_group(image, content)
    hook = tree.nodes.get(HOOK_NAME)
    if hook is not None and hook.type == "GROUP" and MARK in hook:
        hook.node_tree = group
        return True
    hook = tree.nodes.new("ShaderNodeGroup")
    hook.name = hook.label = HOOK_NAME
    hook.location = (user.location[0], user.location[1] + 220)
    src = surface.links[0].from_socket if surface.is_linked else None
    # the shader the hook stands in for: its base colour feeds the hook, and readers of the
    # material (materials.surface_shader) look through the hook at it
    hook[MARK] = json.dumps([src.node.name, src.identifier] if src is not None else None)
    hook.node_tree = group
    if src is not None:
        base = _base_colour_socket(src.node)
        if base is not None and base.is_linked:
            tree.links.new(base.links[0].from_socket, hook.inputs["Base Color"])
        elif base is not None:
            hook.inputs["Base Color"].default_value = base.default_value
    else:
        hook.inputs["Base Color"].default_value = (*mat.diffuse_color[:3], 1.0)
    if user.target == "EEVEE":
        tree.links.new(hook.outputs["Surface"], surface)
        return True
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    out.name = out.label = OUTPUT_NAME
    out.target = "EEVEE"
    out[MARK] = True
    out.location = (user.location[0], user.location[1] + 440)
    tree.links.new(hook.outputs["Surface"], out.inputs["Surface"])
    user.is_active_output = True  # the user's output stays the one exporters read
    return True


def unhook_material(mat):
    """Remove the hook (and its EEVEE output, or put back the link it replaced); True when
    there was one."""
    if mat is None or mat.node_tree is None or mat.library is not None:
        return False
    tree = mat.node_tree
    hook = tree.nodes.get(HOOK_NAME)
    if hook is None or MARK not in hook:
        return False
    was = json.loads(hook[MARK])
    own = [n for n in tree.nodes if n.type == "OUTPUT_MATERIAL" and n.get(MARK)]
    tree.nodes.remove(hook)
    if own:
        for n in own:
            tree.nodes.remove(n)
        return True
    out = _user_output(tree)
    if was is not None and out is not None:
        node = tree.nodes.get(was[0])
        sock = next((s for s in node.outputs if s.identifier == was[1]), None) if node is not None else None
        if sock is not None:
            tree.links.new(sock, out.inputs["Surface"])
    return True


def clear_lightmaps(objects):
    """Remove the hooks, node groups, images and UV maps this extension made for objects (the
    current scene's), and nothing another scene's baked objects still use: a material they
    share keeps its hook, an image they show stays. Returns counts."""
    objects = [ob for ob in objects if ob.type == "MESH"]
    names = {ob.name for ob in objects}
    others = [ob for ob in bpy.data.objects if ob.name not in names and ob.get(MARK)]
    kept_images = {ob[MARK] for ob in others}
    kept_materials = {s.material.name for ob in others for s in ob.material_slots if s.material is not None}
    counts = dict(hooks=0, images=0, uv_maps=0)
    materials = {s.material.name: s.material for ob in objects for s in ob.material_slots if s.material is not None}
    for name, mat in materials.items():
        if name not in kept_materials:
            counts["hooks"] += unhook_material(mat)
    for ob in objects:
        if ob.get(MARK):
            del ob[MARK]
        if ob.data.library is not None or not ob.data.get(MARK):
            continue
        layer = ob.data.uv_layers.get(LIGHTMAP_UV)
        if layer is not None:
            ob.data.uv_layers.remove(layer)
            counts["uv_maps"] += 1
        del ob.data[MARK]
    counts["images"] = remove_unused(kept_images)
    return counts


def remove_unused(keep=()):
    """Remove this extension's images no object shows any more (baked over with another atlas
    name or mode, or cleared) but those named in keep, with their L1 images, and its node
    groups no material uses; returns the number of images removed."""
    shown = {ob[MARK] for ob in bpy.data.objects if ob.get(MARK)} | set(keep)
    unused = [i for i in bpy.data.images if i.get(MARK) and i.name not in shown and i.get(DIRECTIONAL) not in shown]
    for group in [g for g in bpy.data.node_groups if g.get(MARK)]:
        image = group.nodes.get("Lightmap Image")
        if group.users == 0 or (image is not None and image.image in unused):
            bpy.data.node_groups.remove(group)
    for image in unused:
        bpy.data.images.remove(image)
    return len(unused)


def _directional_images(base):
    return {i.get("radiosity_axis"): i for i in bpy.data.images if i.get(MARK) and i.get(DIRECTIONAL) == base}


def l1_images(base):
    """The L1 images (x, y, z) of lightmap image `base` an L1 bake wrote, in order."""
    found = _directional_images(base)
    return [found[a] for a in L1_AXES if a in found]


def dominant_image(base):
    """The dominant-direction image of lightmap image `base`, or None."""
    return _directional_images(base).get(DOMINANT)


def write_directional(base, l1, info, valid=None, encoding="SH", l0=None, normals=None):
    """The directional images of lightmap `base` from l1 (H, W, 3 channels, 3 axes): for
    encoding SH one float image per axis holding its RGB; for DOMINANT one RGBA image, the
    dominant direction and rebalancing factor (core.lightmap.directional.dominant) of l1
    with the lightmap l0 (H, W, 3) and the normals (H, W, 3) it belongs to. An earlier
    bake's that this one does not make again are removed (all of them, with l1 None)."""
    keep = set() if l1 is None else set(L1_AXES) if encoding == "SH" else {DOMINANT}
    for axis, image in _directional_images(base).items():
        if axis not in keep:
            bpy.data.images.remove(image)
    if l1 is None:
        return []
    if encoding == "DOMINANT":
        from ...core.lightmap.directional import dominant
        image = write_image(f"{base}_dir", dominant(l0, l1, normals), dict(info, directional_of=base, axis=DOMINANT))
        image[DIRECTIONAL], image["radiosity_axis"] = base, DOMINANT
        return [image]
    out = []
    for k, axis in enumerate(L1_AXES):
        image = write_image(f"{base}_L1{axis}", l1[..., k], dict(info, directional_of=base, axis=axis), valid)
        image[DIRECTIONAL], image["radiosity_axis"] = base, axis
        out.append(image)
    return out


def write_atlas(atlas, targets, pixels, info, valid=None, hooked=None, messages=None):
    """UV maps, the image and the hooks of one baked atlas; returns the objects written.
    hooked: {material: image} of this bake so far, to say when a material shared by objects
    of different atlases can show only one of them."""
    written = []
    live = []
    for k in atlas.targets:
        t = targets[k]
        ob = bpy.data.objects.get(t.object_name)
        if ob is None or ob.type != "MESH" or ob.data.name != t.mesh_name or len(ob.data.loops) != t.n_loops:
            continue  # deleted or edited while the bake ran
        live.append((k, ob))
    if not live:
        return written
    image = write_image(atlas.image_name, pixels, info, valid)
    for k, ob in live:
        if not atlas.reused:
            write_uv(ob.data, atlas.loop_uv[k])
        ob[MARK] = image.name
        if messages is not None and not any(slot.material is not None for slot in ob.material_slots):
            messages.append(("WARNING", f"'{ob.name}' has no material: its lightmap is written, but EEVEE shows "
                                        "it through a material's hook; add a material and bake again to see it"))
        for slot in ob.material_slots:
            m = slot.material
            if hooked is not None and m is not None:
                if hooked.get(m.name, image.name) != image.name and messages is not None:
                    messages.append(("WARNING", f"material '{m.name}' is shared by objects in different lightmaps "
                                                f"({hooked[m.name]}, {image.name}): its preview shows {image.name} "
                                                "only; give each object its own material or use one atlas"))
                hooked[m.name] = image.name
            hook_material(m, image, info["content"])
        written.append(ob.name)
    return written
