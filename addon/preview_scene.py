"""The scene -> what the ray-traced preview needs: the camera, the surfaces, and the diffuse
light the last bake left (colour attributes or lightmaps), with a draft bake made on the fly
for whatever has none. Reads bpy on the main thread; what it returns is NumPy and core only."""
import json

import bpy
import numpy as np

from .. import core
from . import probes as scene_probes
from .extract import extract
from .lightmap.write import MARK
from .materials import image_pixels
from .writeback import CONTENT_KEY

# the last on-the-fly bake, keyed by what it depends on, so re-rendering an unchanged
# scene does not bake again (held in memory only, never in the .blend)
_cache = {}


class PreviewInput:
    """scene (core.Scene), camera (core.Camera), surfaces, light (core.BakedLight),
    region (x0, y0, x1, y1), notes [(level, text)]."""


def render_size(scene):
    r = scene.render
    return (max(1, int(r.resolution_x * r.resolution_percentage / 100)),
            max(1, int(r.resolution_y * r.resolution_percentage / 100)))


def camera_of(scene, cam_ob, width, height):
    if cam_ob is None:
        raise ValueError("the scene has no camera: add one (Add > Camera) and make it the scene's camera "
                         "(Scene Properties > Camera)")
    data = cam_ob.data
    if cam_ob.type != "CAMERA":
        raise ValueError(f"the scene's camera '{cam_ob.name}' is not a camera object")
    if data.type == "PANO":
        raise ValueError(f"camera '{cam_ob.name}' is panoramic: the preview renders perspective and "
                         "orthographic cameras only")
    r = scene.render
    return core.Camera(np.array(cam_ob.matrix_world, np.float64), width, height,
                       projection="ORTHO" if data.type == "ORTHO" else "PERSP", lens=data.lens,
                       sensor_width=data.sensor_width, sensor_height=data.sensor_height,
                       sensor_fit=data.sensor_fit, shift_x=data.shift_x, shift_y=data.shift_y,
                       ortho_scale=data.ortho_scale, clip_start=data.clip_start, clip_end=data.clip_end,
                       pixel_aspect=r.pixel_aspect_y / r.pixel_aspect_x)


def border_region(scene, width, height):
    r = scene.render
    if not r.use_border:
        return 0, 0, width, height
    x0, x1 = int(round(r.border_min_x * width)), int(round(r.border_max_x * width))
    y0, y1 = int(round(r.border_min_y * height)), int(round(r.border_max_y * height))
    if x1 <= x0 or y1 <= y0:
        raise ValueError("the render border is empty: widen it or turn it off (Output Properties > Format)")
    return x0, y0, x1, y1


def _attribute_corners(mesh, name, loops, fallback_content):
    attr = mesh.color_attributes.get(name)
    if attr is None or attr.domain != "CORNER" or len(attr.data) != len(mesh.loops):
        return None
    col = np.empty(len(mesh.loops) * 4, np.float32)
    attr.data.foreach_get("color", col)
    contents = mesh.get(CONTENT_KEY)
    content = contents.get(name, fallback_content) if contents is not None else fallback_content
    return col.reshape(-1, 4)[:, :3].astype(np.float64)[loops], content == "LIGHT"


def _lightmap_of(ob, t):
    name = ob.get(MARK)
    image = bpy.data.images.get(name) if isinstance(name, str) else None
    if image is None or not image.get(MARK) or t.lightmap_uv is None:
        return None
    info = json.loads(image.get("radiosity_info", "{}"))
    return image, t.lightmap_uv[t.loops], info.get("content", "LIGHT") == "LIGHT"


def _bake(data, quality, seed, notes, why, progress=None, cancel=None):
    cscene = core.Scene(data.vertices, data.triangles, data.albedo, data.emission, data.lights, data.sky,
                        data.textures, transparent=data.transparent, corner_normals=data.corner_normals)
    key = (cscene.vertices.tobytes(), cscene.triangles.tobytes(), data.corner_normals.tobytes(),
           cscene.albedo.tobytes(), cscene.emission.tobytes(), data.transparent.tobytes(), repr(cscene.lights),
           tuple(cscene.sky), quality, seed)
    digest = hash(key)
    if digest in _cache:
        return _cache[digest]
    notes.append(("INFO", f"{why}: a {quality} bake was made for this render (bake the scene to keep it)"))
    result = core.bake(cscene, quality=quality, seed=seed, progress=progress, cancel=cancel)
    _cache.clear()
    _cache[digest] = result
    return result


def read(depsgraph, cam_ob, sharp_shadows=False, progress=None, cancel=None):
    """Everything the preview of this depsgraph needs, as a PreviewInput. The objects are
    read from the depsgraph's own evaluated copies, which the render owns, not from the
    originals the user may be editing meanwhile (render() runs on the render job's thread).
    progress(fraction, stage) and cancel() serve a bake made on the fly, which raises
    core.Cancelled when cancel() turns true."""
    scene = depsgraph.scene
    width, height = render_size(scene)
    out = PreviewInput()
    out.camera = camera_of(scene, cam_ob.evaluated_get(depsgraph) if cam_ob is not None else None, width, height)
    out.region = border_region(scene, width, height)
    data = extract(depsgraph, dynamic=True)
    out.notes = [m for m in data.messages if m[0] == "WARNING"]
    probes = scene_probes.stored(depsgraph.scene)
    probes = None if probes is None else probes[:3]
    probe_lit = data.dynamic if probes is not None else None
    if probes is None and data.dynamic.any():
        out.notes.append(("WARNING", "dynamic objects are lit by a bake made on the fly: bake with Light Probes "
                                     "on to light them as an engine would"))
    cs = core.Scene(data.vertices, data.triangles, data.albedo, data.emission, data.lights, data.sky,
                    data.textures)
    out.scene = cs
    s = data.surface
    out.surfaces = core.Surfaces(len(cs.triangles), base=s[:, :3], metallic=s[:, 3], roughness=s[:, 4],
                                 transmission=s[:, 5], ior=s[:, 6], specular=s[:, 7],
                                 shading_normals=data.corner_normals)
    settings = scene.radiosity
    T = len(cs.triangles)
    if sharp_shadows:
        # the direct light is sampled per pixel; the indirect part has to come from a bake
        result = _bake(data, settings.quality, settings.seed, out.notes, "sharp shadows need the indirect light apart",
                       progress, cancel)
        out.light = core.BakedLight.from_result(result, probes, probe_lit)
        return out
    corners = np.zeros((T, 3, 3))
    irradiance = np.zeros(T, bool)
    have = np.zeros(T, bool) if probe_lit is None else probe_lit.copy()
    lightmaps, images = [], {}
    prefer_lightmap = settings.target == "LIGHTMAP"
    name = settings.attribute_name or "Radiosity"
    for t in data.targets:
        ob = depsgraph.objects.get(t.object_name)
        if ob is None:
            continue
        rows = np.arange(t.first, t.first + t.count)
        lm = _lightmap_of(ob, t)
        at = _attribute_corners(ob.data, name, t.loops, settings.content)
        if lm is not None and (prefer_lightmap or at is None):
            image, uv, is_irr = lm
            if image.name not in images:
                images[image.name] = image_pixels(image)[0].astype(np.float32)
            lightmaps.append((images[image.name], rows, uv, is_irr))
            have[rows] = True
        elif at is not None:
            corners[rows], irradiance[rows] = at[0], at[1]
            have[rows] = True
    back = np.zeros((T, 3))
    if not have.all():
        missing = int((~have).sum())
        why = ("nothing is baked yet" if not have.any()
               else f"{missing} of {T} triangles have no baked light (objects added since the bake, or instances)")
        result = _bake(data, "draft", settings.seed, out.notes, why, progress, cancel)
        corners[~have], irradiance[~have] = result.corner_radiance[~have], False
        back = result.triangle_radiance_back
    # baked attributes hold the front side only; a back face seen shows its front's light
    back[have] = corners[have].mean(1)
    out.light = core.BakedLight(corners, back, irradiance, lightmaps, probes=probes, probe_lit=probe_lit)
    return out
