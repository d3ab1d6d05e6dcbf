"""Settings saved in the .blend: scene.radiosity and Object.radiosity_include."""
import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

QUALITY_ITEMS = [
    ("draft", "Draft", "Fast preview: about 1500 patches"),
    ("medium", "Medium", "About 4000 patches, noise around 1-2 %"),
    ("high", "High", "About 16000 patches, more rays and light samples"),
]
CONTENT_ITEMS = [
    ("COMBINED", "Combined", "Outgoing light, as Cycles' Combined bake (emission + diffuse)"),
    ("LIGHT", "Light Only", "Incident light E/pi, as Cycles' Diffuse bake with Direct + Indirect and no Color"),
]


class RadiositySettings(bpy.types.PropertyGroup):
    quality: EnumProperty(name="Quality", items=QUALITY_ITEMS, default="medium")
    use_advanced: BoolProperty(name="Override Preset", default=False,
                               description="Use the advanced settings below instead of the preset's")
    patch_size: FloatProperty(name="Patch Size", default=0.0, min=0.0, soft_max=2.0, unit="LENGTH",
                              description="Largest patch edge; 0 picks it from the preset's patch count")
    rays_per_patch: IntProperty(name="Rays per Patch", default=768, min=8, max=65536)
    light_samples: IntProperty(name="Light Samples", default=64, min=1, max=65536)
    tolerance: FloatProperty(name="Tolerance", default=1e-4, min=1e-7, max=0.1, precision=6,
                             description="Relative change at which the solver stops")
    content: EnumProperty(name="Content", items=CONTENT_ITEMS, default="COMBINED")
    attribute_name: StringProperty(name="Attribute", default="Radiosity",
                                   description="Colour attribute (face corner, float) the bake writes")
    seed: IntProperty(name="Seed", default=0, min=0)

    def core_settings(self):
        """Keyword arguments for core.bake."""
        kw = dict(quality=self.quality, seed=self.seed)
        if self.use_advanced:
            kw.update(rays_per_patch=self.rays_per_patch, light_samples=self.light_samples,
                      tolerance=self.tolerance)
            if self.patch_size > 0:
                kw["patch_size"] = self.patch_size
        return kw


class RadiosityRuntime(bpy.types.PropertyGroup):
    """Live state of a running bake (on the window manager, so never saved)."""
    running: BoolProperty(default=False)
    progress: FloatProperty(default=0.0, min=0.0, max=1.0, subtype="FACTOR")
    stage: StringProperty(default="")


CLASSES = (RadiositySettings, RadiosityRuntime)


def register():
    for c in CLASSES:
        bpy.utils.register_class(c)
    bpy.types.Scene.radiosity = PointerProperty(type=RadiositySettings)
    bpy.types.WindowManager.radiosity_runtime = PointerProperty(type=RadiosityRuntime)
    bpy.types.Object.radiosity_include = BoolProperty(
        name="Include in Radiosity", default=True,
        description="Bake light into this object; when off it still blocks and reflects light")


def unregister():
    del bpy.types.Object.radiosity_include
    del bpy.types.WindowManager.radiosity_runtime
    del bpy.types.Scene.radiosity
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)
