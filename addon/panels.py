"""Render Properties > Radiosity, and Object Properties > Radiosity."""
import bpy

from .properties import AUTO_SIDE


class RENDER_PT_radiosity(bpy.types.Panel):
    bl_label = "Radiosity"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        settings = context.scene.radiosity
        rt = context.window_manager.radiosity_runtime
        layout.prop(settings, "quality")
        layout.prop(settings, "target")
        if settings.target == "LIGHTMAP":
            layout.prop(settings, "lightmap_content")
            layout.prop(settings, "directional")
            layout.prop(settings, "lightmap_size")
            if settings.lightmap_size == "DENSITY":
                layout.prop(settings, "texel_density")
                if settings.texel_density == 0:
                    side = AUTO_SIDE[settings.quality]
                    layout.label(text=f"Automatic: about {side} x {side} texels for the scene", icon="INFO")
            else:
                layout.prop(settings, "lightmap_resolution")
            layout.prop(settings, "padding")
            layout.prop(settings, "atlas")
            if settings.atlas == "SHARED":
                layout.prop(settings, "atlas_name")
            row = layout.row(heading="UVs")
            row.prop(settings, "reuse_uv")
            sub = row.row()
            sub.active = settings.reuse_uv
            sub.prop(settings, "reunwrap_invalid", text="Re-unwrap Invalid")
        else:
            layout.prop(settings, "content")
        layout.prop(settings, "probes")
        if settings.probes == "GRID":
            col = layout.column(align=True)
            col.prop(settings, "probe_min")
            col.prop(settings, "probe_max")
            col.prop(settings, "probe_resolution")
        elif settings.probes == "VOLUMES":
            n = sum(1 for ob in context.scene.objects if ob.type == "LIGHT_PROBE" and ob.data.type == "VOLUME")
            layout.label(text=f"{n} Light Probe Volume(s) in the scene" if n else
                         "No Light Probe Volume: Add > Light Probe > Volume", icon="INFO" if n else "ERROR")
        if rt.running:
            row = layout.row(align=True)
            row.progress(factor=rt.progress, text=f"{rt.stage} {100 * rt.progress:.0f} %")
            row.operator("radiosity.cancel", text="", icon="CANCEL")
        else:
            row = layout.row(align=True)
            row.operator("radiosity.bake", icon="LIGHT_SUN")
            row.operator("radiosity.bake", text="Selected", icon="RESTRICT_SELECT_OFF").selected_only = True
            row.operator("radiosity.relight", icon="LIGHT")
            row.operator("radiosity.clear", icon="X")
            row = layout.row(align=True)
            row.prop(settings, "live_relight", toggle=True, icon="LIGHT")
            row.operator("radiosity.estimate", icon="TIME")
            if settings.live_relight and rt.live_status:
                layout.label(text=rt.live_status)
            if rt.estimate and rt.estimate_scene == context.scene.name:
                layout.label(text=rt.estimate, icon="INFO")
            if settings.target == "LIGHTMAP" or settings.probes != "NONE":
                col = layout.column(align=True)
                col.prop(settings, "exr_encoding")
                col.prop(settings, "png_encoding")
                if settings.png_encoding == "SRGB":
                    col.prop(settings, "png_exposure")
                col.operator("radiosity.export_lightmaps", icon="EXPORT")


class RENDER_PT_radiosity_advanced(bpy.types.Panel):
    bl_label = "Advanced"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"
    bl_parent_id = "RENDER_PT_radiosity"
    bl_options = {"DEFAULT_CLOSED"}

    def draw_header(self, context):
        self.layout.prop(context.scene.radiosity, "use_advanced", text="")

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        s = context.scene.radiosity
        col = layout.column()
        col.active = s.use_advanced
        col.prop(s, "patch_size")
        col.prop(s, "rays_per_patch")
        col.prop(s, "light_samples")
        col.prop(s, "tolerance")
        layout.prop(s, "threads")
        layout.prop(s, "refine_gaps")
        layout.prop(s, "attribute_name")
        layout.prop(s, "seed")
        layout.prop(s, "keep_on_disk")
        row = layout.row()
        row.active = s.keep_on_disk
        row.prop(s, "cache_folder")


class RENDER_PT_radiosity_preview(bpy.types.Panel):
    bl_label = "Radiosity Preview"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"

    @classmethod
    def poll(cls, context):
        return context.engine == "RADIOSITY_PREVIEW"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        s = context.scene.radiosity
        layout.prop(s, "preview_samples")
        layout.prop(s, "preview_max_depth")
        layout.prop(s, "preview_sharp_shadows")
        row = layout.row()
        row.active = s.preview_sharp_shadows
        row.prop(s, "preview_light_samples")


class OBJECT_PT_radiosity(bpy.types.Panel):
    bl_label = "Radiosity"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "object"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        return context.object is not None and context.object.type in {"MESH", "CURVE", "FONT", "SURFACE", "META"}

    def draw(self, context):
        ob = context.object
        if ob.type == "MESH":
            self.layout.use_property_split = True
            self.layout.prop(ob, "radiosity_dynamic")
            col = self.layout.column()
            col.active = not ob.radiosity_dynamic
            col.prop(ob, "radiosity_include")
            col.prop(ob, "radiosity_texel_scale")
        else:
            # the bake writes colour attributes and lightmaps to meshes only
            col = self.layout.column(align=True)
            col.label(text=f"A {ob.type.lower()} lights the scene and casts shadows,", icon="INFO")
            col.label(text="but gets no baked light: convert it to a mesh to bake it")


# registered in this order, so the preview's panel sits below the bake's
CLASSES = (RENDER_PT_radiosity, RENDER_PT_radiosity_advanced, RENDER_PT_radiosity_preview, OBJECT_PT_radiosity)


def register():
    for c in CLASSES:
        bpy.utils.register_class(c)


def unregister():
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)
