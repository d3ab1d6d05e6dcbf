"""The scene as a glTF binary for web engines, by Blender's own exporter, with the lightmaps
attached through MOZ_lightmap (the convention three.js loaders and Hubs read).

The exporter writes every UV map in order (TEXCOORD_n = the n-th map) but knows nothing of
lightmaps, and the material hook would hide the user's BSDF from it. So the hooks come off
for the export and go back on after, and the .glb is then post-processed (core.formats.glb): the
lightmap PNG goes into its binary chunk, each material gets the extension, and a mesh whose
only UV map is the lightmap gets it as TEXCOORD_1 as well. A mesh with two maps of its own
before the lightmap keeps them: its lightmap is on the set after them, and its materials say so.
"""
import math

import bpy

from ...core.formats import glb
from ..extract import LIGHTMAP_UV
from .write import MARK, hook_material, unhook_material


def uv_channel(ob):
    """The TEXCOORD set the lightmap is on in the exported .glb."""
    index = [l.name for l in ob.data.uv_layers].index(LIGHTMAP_UV)
    return 1 if index <= 1 else index


def write_glb(context, path, maps, pngs, l1_pngs=None, dominant_pngs=None):
    """maps: [(image, info)]; pngs: {image name: (png bytes, scale)}; l1_pngs: {image name:
    (x, y, z png bytes, range)} of L1 lightmaps and dominant_pngs: {image name: png bytes}
    of dominant-direction ones, in the glTF's frame. Writes path."""
    images = {image.name: (image, info) for image, info in maps}
    lit = [ob for ob in context.scene.objects if ob.type == "MESH" and ob.get(MARK) in images]
    hooked = {}
    for ob in lit:
        for slot in ob.material_slots:
            m = slot.material
            if m is not None and m.name not in hooked and unhook_material(m):
                hooked[m.name] = ob[MARK]
    try:
        result = bpy.ops.export_scene.gltf(filepath=path, export_format="GLB", use_selection=False,
                                           export_texcoords=True, export_normals=True, export_cameras=True,
                                           export_materials="EXPORT", export_apply=True)
        if "FINISHED" not in result:
            raise OSError(f"Blender's glTF exporter failed on {path}")
    finally:
        for name, image_name in hooked.items():
            image, info = images[image_name]
            hook_material(bpy.data.materials[name], image, info.get("content", "LIGHT"))
    gltf, binary = glb.read_glb(path)
    first_only = {ob.data.name for ob in lit if [l.name for l in ob.data.uv_layers].index(LIGHTMAP_UV) == 0}
    for mesh in gltf.get("meshes", []):
        if mesh.get("name") in first_only:
            for prim in mesh.get("primitives", []):
                attrs = prim.get("attributes", {})
                if "TEXCOORD_0" in attrs and "TEXCOORD_1" not in attrs:
                    attrs["TEXCOORD_1"] = attrs["TEXCOORD_0"]
    material_png, intensity, channel = {}, {}, {}
    names = {m.get("name") for m in gltf.get("materials", [])}
    for ob in lit:
        png, scale = pngs[ob[MARK]]
        for slot in ob.material_slots:
            m = slot.material
            if m is not None and m.name in names and m.name not in material_png:
                material_png[m.name] = png
                channel[m.name] = uv_channel(ob)
                # three.js and Hubs read a lightmap as irradiance E (and divide by pi for a
                # Lambertian surface): our texels hold E / pi, so the factor carries pi
                intensity[m.name] = scale * math.pi
    if material_png:
        glb.add_moz_lightmap(glb.glb_bytes(gltf, binary), path, material_png, intensity, tex_coord=channel)
    for extra, add in ((l1_pngs, glb.add_l1_lightmap), (dominant_pngs, glb.add_dominant_lightmap)):
        per_material = {}
        for ob in lit:
            if ob[MARK] in (extra or {}):
                for slot in ob.material_slots:
                    m = slot.material
                    if m is not None and m.name in material_png and m.name not in per_material:
                        per_material[m.name] = extra[ob[MARK]]
        if per_material:
            add(path, path, per_material, tex_coord=channel)
    return sorted(material_png)
