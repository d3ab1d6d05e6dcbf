"""Render Properties > Render Engine > Radiosity Preview: F12, bpy.ops.render.render and the
`radiosity render` command all come through here."""
import bpy
import numpy as np

from .. import core
from . import preview_scene

PASSES = (("Diffuse", "diffuse"), ("Specular", "specular"))
LAST = {}  # the last render's stats or error, for the command line


def preview_settings(settings, samples=None):
    return core.PreviewSettings(samples=samples or settings.preview_samples, max_depth=settings.preview_max_depth,
                                sharp_shadows=settings.preview_sharp_shadows,
                                light_samples=settings.preview_light_samples, threads=settings.worker_threads())


def _rgba(img):
    h, w = img.shape[:2]
    out = np.ones((h * w, 4), np.float32)
    out[:, :3] = img.reshape(-1, 3)
    return out


class RadiosityPreviewEngine(bpy.types.RenderEngine):
    bl_idname = "RADIOSITY_PREVIEW"
    bl_label = "Radiosity Preview"
    bl_use_preview = False
    bl_use_postprocess = True
    # materials are Blender's own shader nodes, as for Cycles and EEVEE; the viewport's
    # Material Preview and Rendered shading are EEVEE's (which shows the lightmap hooks)
    bl_use_shading_nodes_custom = False
    bl_use_eevee_viewport = True

    def render(self, depsgraph):
        scene = depsgraph.scene
        settings = scene.radiosity
        cam = self.camera_override or scene.camera
        def baking(fraction, stage):  # a bake made on the fly: Esc (test_break) stops it too
            self.update_stats("", f"Radiosity Preview: baking ({stage})")
            self.update_progress(0.5 * fraction)

        try:
            self.update_stats("", "Radiosity Preview: reading the scene")
            inp = preview_scene.read(depsgraph, cam, settings.preview_sharp_shadows, baking, self.test_break)
        except ValueError as e:
            LAST["error"] = str(e)
            self.report({"ERROR"}, str(e))
            return
        except core.Cancelled:
            return
        for level, text in inp.notes:
            self.report({level}, text)
        caster = core.common.rays.RayCaster(inp.scene)  # one BVH for the check and the render
        inside = core.preview.tracer.enclosure(inp.scene, inp.camera.position, caster=caster)
        if inside is not None:
            self.report({"WARNING"}, f"the camera is inside a closed mesh ({inside:.0%} of the rays from it hit "
                                     "inner faces): the picture shows that mesh's inside")
        x0, y0, x1, y1 = inp.region
        self.update_stats("", "Radiosity Preview: tracing")

        def progress(fraction, stage):
            self.update_progress(fraction)

        try:
            img = core.render_preview(inp.scene, inp.camera, inp.surfaces, inp.light, preview_settings(settings),
                                      inp.region, settings.seed, progress, self.test_break, caster)
        except core.Cancelled:
            return
        for name, _ in PASSES:
            self.add_pass(name, 3, "RGB")
        # with a render border the result is the border's rectangle, and its (0, 0) is the
        # border's corner, not the image's
        result = self.begin_result(0, 0, x1 - x0, y1 - y0)
        if result is None:
            self.report({"ERROR"}, "Blender gave no render result to write into")
            return
        layer = result.layers[0]
        layer.passes["Combined"].rect.foreach_set(_rgba(img.combined).reshape(-1))
        for name, attr in PASSES:
            p = layer.passes.find(name)
            if p >= 0:
                data = getattr(img, attr)
                layer.passes[p].rect.foreach_set(data.reshape(-1).astype(np.float32))
        self.end_result(result)
        s = img.stats
        LAST["stats"] = s
        self.update_stats("", f"Radiosity Preview: {s['rays']:,} rays in {s['seconds']:.2f} s, "
                              f"{s['rays_per_second'] / 1e6:.2f} M rays/s")

    def update_render_passes(self, scene=None, renderlayer=None):
        self.register_pass(scene, renderlayer, "Combined", 4, "RGBA", "COLOR")
        for name, _ in PASSES:
            self.register_pass(scene, renderlayer, name, 3, "RGB", "COLOR")


def _compatible_panels():
    """Built-in panels shown for EEVEE (output format, dimensions, camera, materials...),
    which a custom engine must opt into."""
    for panel in bpy.types.Panel.__subclasses__():
        engines = getattr(panel, "COMPAT_ENGINES", None)
        if engines is not None and ("BLENDER_EEVEE" in engines or "BLENDER_EEVEE_NEXT" in engines):
            yield panel


def register():
    bpy.utils.register_class(RadiosityPreviewEngine)
    for panel in _compatible_panels():
        panel.COMPAT_ENGINES.add(RadiosityPreviewEngine.bl_idname)


def unregister():
    for panel in _compatible_panels():
        panel.COMPAT_ENGINES.discard(RadiosityPreviewEngine.bl_idname)
    bpy.utils.unregister_class(RadiosityPreviewEngine)
