"""Settings saved in the .blend: scene.radiosity, Object.radiosity_include,
Object.radiosity_dynamic and Object.radiosity_texel_scale.

Units: Blender stores lengths in Blender units (BU), like the geometry, and shows them as
BU x the scene's unit scale (scene.unit_settings.scale_length) in metres, so patch_size (a
LENGTH property) is in BU and goes to the core as it is. Blender has no unit for texels per
length, so texel_density is held in texels per metre, as its label says; the lightmap pass
applies it to the geometry in metres (BU x metres_per_unit). Padding is in texels and light
radii are the lights' own BU values: neither needs converting.
"""
import bpy
from bpy.props import (
    BoolProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    IntVectorProperty,
    PointerProperty,
    StringProperty,
)

QUALITY_ITEMS = [
    ("draft", "Draft", "Fast preview: about 1500 patches"),
    ("medium", "Medium", "About 4000 patches, noise around 1-2 %"),
    ("high", "High", "About 16000 patches, more rays and light samples"),
]
CONTENT_ITEMS = [
    ("COMBINED", "Combined", "Outgoing light, as Cycles' Combined bake (emission + diffuse)"),
    ("LIGHT", "Light Only", "Incident light E/pi, as Cycles' Diffuse bake with Direct + Indirect and no Color"),
]

TARGET_ITEMS = [
    ("ATTRIBUTE", "Colour Attribute", "Per-corner colours on each mesh (Solid view: Attribute colour)"),
    ("LIGHTMAP", "Lightmap", "Float images on a second UV map \"Lightmap\" made by xatlas, for game engines"),
]
SIZE_ITEMS = [
    ("DENSITY", "Texel Density", "Texels per metre (or automatic): the atlas grows with the scene"),
    ("RESOLUTION", "Resolution", "A fixed square image: the density is what fits"),
]
ATLAS_ITEMS = [
    ("SHARED", "One Atlas", "All objects packed into one image"),
    ("OBJECT", "Per Object", "One image per object"),
]
# the atlas an automatic texel density (texel_density 0) aims at, by quality
AUTO_SIDE = {"draft": 256, "medium": 512, "high": 1024}
EXR_ITEMS = [
    ("HALF", "Half Float", "16-bit floats, ZIP compressed: what engines load, a quarter of float32 or less"),
    ("FLOAT", "Full Float", "32-bit floats, ZIP compressed: the baked values exactly"),
]
PNG_ITEMS = [
    ("RGBM", "RGBM", "8-bit RGBM: colour x alpha x range, gamma 2.2 (the range goes into lightmaps.json)"),
    ("SRGB", "sRGB", "8-bit sRGB, tone-mapped by the exposure and clipped at 1"),
]

PROBE_ITEMS = [
    ("NONE", "Off", "No light probes"),
    ("VOLUMES", "Light Probe Volumes", "A probe at each grid point of every Light Probe Volume in the scene "
                                       "(its location, rotation, scale and resolution)"),
    ("GRID", "Grid", "A probe at each point of the grid set below"),
]


class RadiositySettings(bpy.types.PropertyGroup):
    quality: EnumProperty(name="Quality", items=QUALITY_ITEMS, default="medium",
                          description="How many patches, rays and light samples the bake takes")
    use_advanced: BoolProperty(name="Override Preset", default=False,
                               description="Use the advanced settings below instead of the preset's")
    patch_size: FloatProperty(name="Patch Size", default=0.0, min=0.0, unit="LENGTH",
                              description="Largest patch edge (in the scene's units, as shown); 0 picks it from the "
                                          "preset's patch count")
    rays_per_patch: IntProperty(name="Rays per Patch", default=768, min=8, max=65536,
                                description="Gather rays each patch side casts to find the patches it sees "
                                            "(its form factors); corners on creases cast the preset's multiple "
                                            "of it (2 x at Medium, 4 x at High)")
    light_samples: IntProperty(name="Light Samples", default=64, min=1, max=65536,
                               description="Shadow rays each patch side and corner casts towards the lights")
    tolerance: FloatProperty(name="Tolerance", default=1e-4, min=1e-7, max=0.1, precision=6,
                             description="Relative change at which the solver stops")
    content: EnumProperty(name="Content", items=CONTENT_ITEMS, default="COMBINED",
                          description="What the colour attribute holds")
    attribute_name: StringProperty(name="Attribute", default="Radiosity",
                                   description="Colour attribute (face corner, float) the bake writes")
    seed: IntProperty(name="Seed", default=0, min=0,
                      description="Sample pattern: the same seed gives the same bake")
    threads: IntProperty(name="Threads", default=0, min=0, max=1024,
                         description="Worker threads of the bake and the preview; 0: as Blender renders (the "
                                     "fixed count of Render > Performance > Threads, else every logical core)")
    refine_gaps: BoolProperty(name="Refine Gaps", default=True,
                              description="Split patches finer where surfaces face each other closer than a patch "
                                          "is wide (a lamp under a ceiling, a frame off a wall), so light trapped "
                                          "there stays there")
    target: EnumProperty(name="Target", items=TARGET_ITEMS, default="ATTRIBUTE",
                         description="Where the baked light goes")
    directional: EnumProperty(
        name="Directional", items=[("NONE", "Off", "Plain lightmaps"),
                                   ("SH", "L1", "Also the light's L1 term per texel (three more images, x y z), so "
                                                "that normal maps change the baked light in an engine"),
                                   ("DOMINANT", "Dominant Direction",
                                    "Also a dominant direction and a rebalancing factor per texel (one more "
                                    "image, the encoding Unity's directional lightmaps read)")],
        default="NONE", description="Directional lightmaps: how the light changes as a normal map tilts the normal")
    lightmap_content: EnumProperty(name="Content", items=CONTENT_ITEMS, default="LIGHT",
                                   description="Light only is what engines multiply by their albedo textures")
    lightmap_size: EnumProperty(name="Size", items=SIZE_ITEMS, default="DENSITY",
                                description="How the lightmap's size is chosen")
    texel_density: FloatProperty(name="Texels per Metre", default=0.0, min=0.0, soft_max=2048.0,
                                 description="Lightmap texels per metre of surface, the scene's unit scale applied; "
                                             "0 picks it from the surface area, for an atlas of about "
                                             + ", ".join(f"{s} x {s} ({q})" for q, s in AUTO_SIDE.items()))
    lightmap_resolution: IntProperty(name="Resolution", default=1024, min=16, max=16384, subtype="PIXEL",
                                     description="Width and height of each lightmap image")
    padding: IntProperty(name="Padding", default=2, min=0, max=64, subtype="PIXEL",
                         description="Texels between charts, filled from their edges so filtering does not bleed")
    atlas: EnumProperty(name="Atlas", items=ATLAS_ITEMS, default="SHARED",
                        description="One image for all objects, or one each")
    atlas_name: StringProperty(name="Atlas Name", default="Radiosity",
                               description="The shared image is called <name>_lightmap")
    reuse_uv: BoolProperty(name="Reuse Lightmap UVs", default=False,
                           description="Keep an existing \"Lightmap\" UV map instead of unwrapping anew")
    reunwrap_invalid: BoolProperty(name="Re-unwrap Invalid", default=True,
                                   description="When a reused \"Lightmap\" map overlaps or is degenerate, unwrap anew")
    live_relight: BoolProperty(name="Live Relight", default=False,
                               description="Relight the last bake a moment after a light, a material or the world "
                                           "changes (no rays: strengths, colours, emission, albedo)")
    keep_on_disk: BoolProperty(name="Keep on Disk", default=False,
                               description="Also write each bake's transport into the cache folder, so Relight "
                                           "works after Blender restarts and `radiosity relight` can use it")
    cache_folder: StringProperty(name="Cache Folder", default="//radiosity_cache", subtype="DIR_PATH",
                                 description="Where Keep on Disk writes (// is the .blend's folder)")
    exr_encoding: EnumProperty(name="EXR", items=EXR_ITEMS, default="HALF",
                               description="How Export Lightmaps stores the EXR")
    png_encoding: EnumProperty(name="PNG", items=PNG_ITEMS, default="RGBM",
                               description="How Export Lightmaps encodes the 8-bit PNG beside the EXR and HDR")
    png_exposure: FloatProperty(name="Exposure", default=1.0, min=1e-4, soft_max=100.0,
                                description="Scale before the sRGB tone map of the exported PNG")
    probes: EnumProperty(name="Light Probes", items=PROBE_ITEMS, default="NONE",
                         description="Also bake light probes (L2 spherical harmonics) for moving objects")
    probe_min: FloatVectorProperty(name="Grid Min", subtype="XYZ", unit="LENGTH", size=3, default=(-1.0, -1.0, 0.0),
                                   description="The probe grid's lowest corner")
    probe_max: FloatVectorProperty(name="Grid Max", subtype="XYZ", unit="LENGTH", size=3, default=(1.0, 1.0, 2.0),
                                   description="The probe grid's highest corner")
    probe_resolution: IntVectorProperty(name="Resolution", size=3, default=(4, 4, 4), min=1, max=128,
                                        description="Probes along x, y and z (each at the centre of its cell)")
    preview_samples: IntProperty(name="Samples", default=4, min=1, max=1024,
                                 description="Anti-aliasing samples per pixel of the Radiosity Preview (stratified)")
    preview_max_depth: IntProperty(name="Max Depth", default=8, min=0, max=64,
                                   description="Reflections and refractions followed after the first hit")
    preview_sharp_shadows: BoolProperty(name="Sharp Shadows", default=False,
                                        description="Sample the direct light per pixel with shadow rays instead of "
                                                    "taking it from the bake (slower; needs a bake of the indirect "
                                                    "light, made on the fly)")
    preview_light_samples: IntProperty(name="Light Samples", default=16, min=1, max=4096,
                                       description="Shadow rays per pixel sample with sharp shadows")

    def worker_threads(self):
        """The threads setting resolved: its own count, Blender's fixed render threads, or
        every logical core."""
        if self.threads > 0:
            return self.threads
        render = self.id_data.render
        if render.threads_mode == "FIXED":
            return max(1, render.threads)
        from ..core.common.parallel import machine_threads
        return machine_threads()

    def core_settings(self):
        """Keyword arguments for core.bake."""
        kw = dict(quality=self.quality, seed=self.seed, refine_gaps=self.refine_gaps, threads=self.worker_threads())
        if self.use_advanced:
            kw.update(rays_per_patch=self.rays_per_patch, light_samples=self.light_samples,
                      tolerance=self.tolerance)
            if self.patch_size > 0:
                kw["patch_size"] = self.patch_size
        return kw

    def lightmap_settings(self):
        """What the lightmap pass needs (plain values, safe to read from the worker).
        texels_per_metre is the user's density, 0 for automatic (about auto_side x auto_side
        texels; BakeJob works it out), None with a fixed resolution; the lightmap pass
        measures the geometry in metres, BU x metres_per_unit."""
        return dict(texels_per_metre=self.texel_density if self.lightmap_size == "DENSITY" else None,
                    auto_side=AUTO_SIDE[self.quality], metres_per_unit=metres_per_unit(self.id_data),
                    resolution=self.lightmap_resolution if self.lightmap_size == "RESOLUTION" else None,
                    padding=self.padding, per_object=self.atlas == "OBJECT",
                    atlas_name=self.atlas_name or "Radiosity", content=self.lightmap_content,
                    directional=self.directional != "NONE", encoding=self.directional,
                    reuse_uv=self.reuse_uv, reunwrap_invalid=self.reunwrap_invalid)


def metres_per_unit(scene):
    """Metres in one Blender unit: the unit scale, as Blender itself applies it (not with the
    unit system None, where the UI shows plain BU and ignores the scale)."""
    u = scene.unit_settings
    return 1.0 if u.system == "NONE" else float(u.scale_length)


class RadiosityRuntime(bpy.types.PropertyGroup):
    """Live state of a running bake (on the window manager, so never saved)."""
    running: BoolProperty(default=False)
    progress: FloatProperty(default=0.0, min=0.0, max=1.0, subtype="FACTOR")
    stage: StringProperty(default="")
    estimate: StringProperty(default="")  # the last Estimate's figures, for the panel
    estimate_scene: StringProperty(default="")  # ... and the scene it was made for
    live_status: StringProperty(default="")  # what Live Relight did last


CLASSES = (RadiositySettings, RadiosityRuntime)


def register():
    for c in CLASSES:
        bpy.utils.register_class(c)
    bpy.types.Scene.radiosity = PointerProperty(type=RadiositySettings)
    bpy.types.WindowManager.radiosity_runtime = PointerProperty(type=RadiosityRuntime)
    bpy.types.Object.radiosity_texel_scale = FloatProperty(
        name="Texel Density Scale", default=1.0, min=0.01, max=100.0, soft_min=0.1, soft_max=8.0,
        description="This object's lightmap texels per metre over the atlas's: 2 gives it twice the detail "
                    "(four times the texels), 0.5 half; unwrapped lightmaps only (reused UVs keep their size)")
    bpy.types.Object.radiosity_include = BoolProperty(
        name="Include in Radiosity", default=True,
        description="Bake light into this object; when off it still blocks and reflects light")
    bpy.types.Object.radiosity_dynamic = BoolProperty(
        name="Dynamic", default=False,
        description="A moving object: left out of the bake (it casts no baked shadow and reflects no baked "
                    "light) and lit by the light probes instead, in the preview as in an engine")


def unregister():
    del bpy.types.Object.radiosity_dynamic
    del bpy.types.Object.radiosity_include
    del bpy.types.Object.radiosity_texel_scale
    del bpy.types.WindowManager.radiosity_runtime
    del bpy.types.Scene.radiosity
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)
