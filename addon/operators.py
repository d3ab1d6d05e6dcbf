"""Bake, Cancel, Clear and Export Lightmaps. The bake's execute() is the complete synchronous
path (background mode, scripts); its invoke() runs the core in a worker thread with progress
in the panel and the status bar, and Esc to cancel. A file opened or made new, or the window
closed, while the worker runs cancels it (load_pre, and the modal operator's cancel()).
Meshes in Edit Mode are taken out of it for the read and the write, and put back."""
import contextlib
import os
import time

import bpy
from bpy.app.handlers import persistent

from . import probes as scene_probes
from . import relight
from .job import BakeJob, eta_text
from .lightmap.write import MARK, clear_lightmaps
from .properties import EXR_ITEMS, PNG_ITEMS
from .writeback import clear_attribute


def _report_messages(op, messages):
    for level, text in messages:
        op.report({level if level in {"INFO", "WARNING", "ERROR"} else "INFO"}, text)


def _has_meshes(context):
    return any(ob.type == "MESH" for ob in context.scene.objects)


# the bake whose worker thread is running, if any (one at a time: the bake's poll refuses a second)
_running = {"job": None}
STOP_WAIT = 10.0  # seconds a file change waits for a cancelled worker to stop


def begin_threaded(context, job):
    """Start job on its worker thread and mark it running (the panel, poll, the handlers)."""
    context.window_manager.radiosity_cancel = False
    rt = context.window_manager.radiosity_runtime
    rt.running, rt.progress, rt.stage = True, 0.0, "starting"
    _running["job"] = job
    job.start()


def _clear_status():
    """The running bake's status text off every workspace (the user may have switched)."""
    for ws in bpy.data.workspaces:
        ws.status_text_set(None)


def end_threaded(wm):
    """Forget the running bake and reset what showed it."""
    _running["job"] = None
    if wm is not None:
        rt = wm.radiosity_runtime
        rt.running, rt.progress, rt.stage = False, 0.0, ""
    _clear_status()


def stop_running_bake(wm=None):
    """Cancel the threaded bake, if one runs, wait for its worker, and reset the state; what
    it baked is dropped (nothing was written yet). Whether a bake was stopped."""
    job = _running["job"]
    if job is None:
        return False
    job.cancel()
    job.join(STOP_WAIT)
    end_threaded(wm)
    return True


@persistent
def _on_load_pre(*_args):
    # the modal handler goes with the old file: the worker must not outlive it
    stop_running_bake(bpy.context.window_manager)
    relight.forget()  # the kept bakes belong to the old file's scenes


@persistent
def _on_load_post(*_args):
    # with Load UI off the window manager is kept, and with it the flags of a bake the file
    # change stopped
    if _running["job"] is None and bpy.context.window_manager is not None:
        end_threaded(bpy.context.window_manager)


@contextlib.contextmanager
def object_mode(context):
    """Meshes in Edit Mode out of it for the duration (their attribute and UV data are empty
    while they are in it, and the edits are not in the mesh yet), then back in."""
    edit = context.mode == "EDIT_MESH" and context.view_layer.objects.active is not None
    if edit:
        bpy.ops.object.mode_set(mode="OBJECT")
    try:
        yield
    finally:
        if edit:
            bpy.ops.object.mode_set(mode="EDIT")


class RADIOSITY_OT_bake(bpy.types.Operator):
    """Bake diffuse global illumination into every included mesh, as a colour attribute or lightmaps"""
    bl_idname = "radiosity.bake"
    bl_label = "Bake Radiosity"
    # undoable, but not registered: Repeat Last and Adjust Last Operation would re-run it
    # through execute(), a whole bake with no progress and no cancel
    bl_options = {"UNDO"}

    _job = None
    _timer = None

    selected_only: bpy.props.BoolProperty(
        name="Selected Only", default=False, options={"SKIP_SAVE"},
        description="Bake and write only the selected meshes; the rest still blocks and reflects light")

    @classmethod
    def description(cls, context, properties):
        if properties is not None and properties.selected_only:
            return ("Bake only the selected meshes (the rest still blocks and reflects light); with the last "
                    "bake's transport still fitting the scene, its light is re-solved with no new rays")
        if context.scene.radiosity.target == "LIGHTMAP":
            return ("Bake diffuse global illumination into lightmaps: float images on a \"Lightmap\" UV map "
                    "of every included mesh, shown in EEVEE")
        return "Bake diffuse global illumination into a colour attribute on every included mesh"

    @classmethod
    def poll(cls, context):
        if context.window_manager.radiosity_runtime.running:
            cls.poll_message_set("A radiosity bake is already running")
            return False
        if not _has_meshes(context):
            cls.poll_message_set("The scene has no mesh to bake")
            return False
        return True

    def _selection(self, context):
        """The selected meshes' names (None: the whole scene); raises ValueError on none."""
        if not self.selected_only:
            return None
        names = [ob.name for ob in context.selected_objects if ob.type == "MESH"]
        if not names:
            raise ValueError("select the meshes to bake (Selected Only bakes the selected meshes)")
        return names

    def _reuse(self, context, only):
        """Bake Selected from the last bake's transport when it still fits the scene and the
        settings: re-solved with no ray and written to the selection only. Whether it did."""
        job = relight.kept(context.scene)
        if only is None or job is None or relight.unfit_settings(job, context.scene.radiosity, only) is not None:
            return False
        with object_mode(context):
            run = relight.Relight(context, job)
            if run.reasons:
                self.report({"INFO"}, "Radiosity: the last bake's transport no longer fits (" + "; ".join(run.reasons)
                                      + "): tracing anew")
                return False
            run.run()
            written = run.finish(only=set(only))
        _report_messages(self, run.job.messages)
        self.report({"INFO"}, f"Radiosity: reused the last bake's transport ({run.result.stats['patches']} patches, "
                              f"no ray traced); wrote '{job.attribute_name}' on {len(written)} selected mesh(es)")
        return True

    def _prepare(self, context):
        try:
            only = self._selection(context)
            if self._reuse(context, only):
                return "REUSED"
            with object_mode(context):
                job = BakeJob(context, context.scene.radiosity, only=only)
        except ValueError as exc:
            self.report({"ERROR"}, f"Radiosity: {exc}")
            return None
        _report_messages(self, job.messages)
        job.reported = len(job.messages)
        return job

    def _complete(self, context, job):
        if job.cancelled:
            self.report({"WARNING"}, "Radiosity bake cancelled: nothing was changed")
            return {"CANCELLED"}
        if job.error is not None:
            self.report({"ERROR"}, f"Radiosity bake failed: {job.error}")
            return {"CANCELLED"}
        with object_mode(context):
            written = job.finish()
        _report_messages(self, job.messages[job.reported:])
        for w in job.result.stats.get("warnings", []):
            self.report({"WARNING"}, w)
        what = "lightmaps" if job.target == "LIGHTMAP" else f"'{job.attribute_name}'"
        self.report({"INFO"}, f"{job.summary()}; wrote {what} on {len(written)} mesh(es)")
        keep_for_relight(self, context, job)
        return {"FINISHED"}

    def execute(self, context):
        job = self._prepare(context)
        if job is None:
            return {"CANCELLED"}
        if job == "REUSED":
            return {"FINISHED"}
        job.run()
        return self._complete(context, job)

    def invoke(self, context, event):
        if bpy.app.background:
            return self.execute(context)
        job = self._prepare(context)
        if job is None:
            return {"CANCELLED"}
        if job == "REUSED":
            return {"FINISHED"}
        self._job = job
        begin_threaded(context, job)
        wm = context.window_manager
        # no progress_begin: it would take the mouse cursor for the whole bake, while the
        # user keeps working; the panel and the status text show the progress
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _end(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        end_threaded(wm)
        for area in context.screen.areas if context.screen else ():
            area.tag_redraw()

    def cancel(self, context):
        # Blender drops the modal handler (the window closes, a file is opened): stop the
        # worker with it
        if self._job is not None:
            self._job.cancel()
            self._job.join(STOP_WAIT)
        self._end(context)

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC" or context.window_manager.radiosity_cancel:
            job.cancel()
        if event.type == "ESC":
            return {"RUNNING_MODAL"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}  # the rest of Blender stays usable while the bake runs
        rt = context.window_manager.radiosity_runtime
        left = eta_text(job.seconds_left())
        rt.progress, rt.stage = job.progress, f"{job.stage}, {left}" if left else job.stage
        if context.workspace is not None:
            context.workspace.status_text_set(f"Radiosity: {rt.stage} {100 * job.progress:.0f} %  "
                                              "(Esc anywhere cancels it)")
        for area in context.screen.areas if context.screen else ():
            if area.type == "PROPERTIES":
                area.tag_redraw()
        if not job.done:
            return {"RUNNING_MODAL"}
        self._end(context)
        return self._complete(context, job)


def keep_for_relight(op, context, job):
    """Keep the finished job for Relight, and with Keep on Disk its transport in the cache
    folder (a failure there is reported; the bake itself stands)."""
    relight.keep(job, context.scene)
    s = context.scene.radiosity
    if not s.keep_on_disk:
        return
    try:
        path, size = relight.save(job, relight.resolve_cache_folder(s.cache_folder), context.scene)
    except (ValueError, OSError) as exc:
        op.report({"WARNING"}, f"Radiosity: the transport was not kept on disk: {exc}")
        return
    op.report({"INFO"}, f"Kept the transport for Relight in {path} ({size / 2**20:.1f} MiB)")


def relight_source(context):
    """The kept job to relight the scene from (memory, else the cache on disk), or None;
    and the reason when there is none."""
    job = relight.kept(context.scene)
    if job is not None:
        return job, None
    s = context.scene.radiosity
    if s.keep_on_disk:
        try:
            path = relight.cache_path(relight.resolve_cache_folder(s.cache_folder), context.scene)
        except ValueError as exc:
            return None, str(exc)
        if os.path.isfile(path):
            return path, None
    return None, "Bake first: Relight re-solves the last bake of this scene with new light values"


class RADIOSITY_OT_relight(bpy.types.Operator):
    """Re-solve the last bake with the lights', emission's and colours' new values and rewrite
    it, casting no ray (moved geometry or lights need a bake)"""
    bl_idname = "radiosity.relight"
    bl_label = "Relight"
    bl_options = {"UNDO"}

    @classmethod
    def poll(cls, context):
        if context.window_manager.radiosity_runtime.running:
            cls.poll_message_set("A radiosity bake is running")
            return False
        # runs at every redraw: a dictionary look-up, or one file test with Keep on Disk
        source, why = relight_source(context)
        if source is None:
            cls.poll_message_set(why)
            return False
        return True

    def execute(self, context):
        t0 = time.perf_counter()
        source, why = relight_source(context)
        if source is None:
            self.report({"ERROR"}, f"Radiosity: {why}")
            return {"CANCELLED"}
        try:
            with object_mode(context):
                job = source if not isinstance(source, str) else relight.job_from_cache(context, source)
                run = relight.Relight(context, job)
                if run.reasons:
                    self.report({"ERROR"}, "Radiosity: cannot relight, " + "; ".join(run.reasons)
                                + " since the bake: press Bake Radiosity instead")
                    return {"CANCELLED"}
                run.run()
                written = run.finish()
        except ValueError as exc:
            self.report({"ERROR"}, f"Radiosity: {exc}")
            return {"CANCELLED"}
        _report_messages(self, run.job.messages)
        relight.keep(run.job, context.scene)
        self.report({"INFO"}, f"{run.summary(time.perf_counter() - t0)} on {len(written)} mesh(es)")
        return {"FINISHED"}


# (scene name, triangles, threads) -> rays per second measured there: the calibration is
# made once per scene shape while Blender runs
RATES = {}


class RADIOSITY_OT_estimate(bpy.types.Operator):
    """What a bake with these settings will take: patches, rays, texels, memory and time (from
    a short measurement of this machine's ray rate on the scene); bakes nothing"""
    bl_idname = "radiosity.estimate"
    bl_label = "Estimate"

    @classmethod
    def poll(cls, context):
        return RADIOSITY_OT_bake.poll(context)

    def execute(self, context):
        try:
            with object_mode(context):
                job = BakeJob(context, context.scene.radiosity)
        except ValueError as exc:
            self.report({"ERROR"}, f"Radiosity: {exc}")
            return {"CANCELLED"}
        key = (context.scene.name, len(job.scene.triangles), job.core_kw["threads"])
        e = job.estimate(rate=RATES.get(key))
        RATES[key] = e["rays_per_second"]
        texels = f", {e['texels']:,} texels" if e["texels"] else ""
        text = (f"{e['patches']:,} patches, {e['rays'] / 1e6:.1f} M rays{texels}, about "
                f"{e['bytes'] / 2**30:.2f} GiB, about {eta_text(e['seconds']).replace(' left', '')}")
        rt = context.window_manager.radiosity_runtime
        rt.estimate, rt.estimate_scene = text, context.scene.name
        self.report({"INFO"}, f"Radiosity estimate: {text}")
        return {"FINISHED"}


class RADIOSITY_OT_cancel(bpy.types.Operator):
    """Stop the running radiosity bake; the scene is left as it was"""
    bl_idname = "radiosity.cancel"
    bl_label = "Cancel Radiosity Bake"

    @classmethod
    def poll(cls, context):
        return context.window_manager.radiosity_runtime.running

    def execute(self, context):
        context.window_manager.radiosity_cancel = True
        return {"FINISHED"}


class RADIOSITY_OT_clear(bpy.types.Operator):
    """Remove what Radiosity Baker wrote: the colour attribute, the lightmap images, UV maps
    and material hooks it made, and the light probes"""
    bl_idname = "radiosity.clear"
    bl_label = "Clear Radiosity"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return not context.window_manager.radiosity_runtime.running and _has_meshes(context)

    def execute(self, context):
        name = context.scene.radiosity.attribute_name or "Radiosity"
        with object_mode(context):
            cleared = clear_attribute(context.scene.objects, name)
            counts = clear_lightmaps(context.scene.objects)
        relight.forget(context.scene)  # nothing baked is left to relight
        text = f"Removed '{name}' from {len(cleared)} mesh(es)"
        if scene_probes.clear(context.scene):
            text += "; the light probes"
        if any(counts.values()):
            text += (f"; {counts['images']} lightmap image(s), {counts['uv_maps']} Lightmap UV map(s) and "
                     f"{counts['hooks']} material hook(s)")
        self.report({"INFO"}, text)
        return {"FINISHED"}


class RADIOSITY_OT_export_lightmaps(bpy.types.Operator):
    """Write the baked lightmaps (EXR, HDR, PNG), lightmaps.json, the light probes
    (probes.json, probes.bin) and a glTF binary of the scene with the lightmaps attached
    (MOZ_lightmap, UV set 1) into a folder"""
    bl_idname = "radiosity.export_lightmaps"
    bl_label = "Export Lightmaps"

    directory: bpy.props.StringProperty(name="Folder", subtype="DIR_PATH",
                                        description="Folder the images, lightmaps.json and the .glb go into")
    png_encoding: bpy.props.EnumProperty(name="PNG", items=PNG_ITEMS, default="RGBM",
                                         description="How the 8-bit PNG beside the EXR and HDR is encoded")
    exr_encoding: bpy.props.EnumProperty(name="EXR", items=EXR_ITEMS, default="HALF",
                                         description="Half floats (engines) or full floats, ZIP compressed")
    exposure: bpy.props.FloatProperty(name="Exposure", default=1.0, min=1e-4, soft_max=100.0,
                                      description="Scale before the sRGB tone map of the PNG")

    @classmethod
    def poll(cls, context):
        # runs at every redraw: a look at the images' marks, nothing parsed
        if not any(image.get(MARK) for image in bpy.data.images) and scene_probes.STORE not in context.scene:
            cls.poll_message_set("Bake with Target = Lightmap, or with Light Probes, first")
            return False
        return not context.window_manager.radiosity_runtime.running

    def invoke(self, context, event):
        s = context.scene.radiosity
        self.png_encoding, self.exposure, self.exr_encoding = s.png_encoding, s.png_exposure, s.exr_encoding
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        from .lightmap.export import export_lightmaps
        if not self.directory:
            self.report({"ERROR"}, "Radiosity: choose a folder to export the lightmaps into")
            return {"CANCELLED"}
        try:
            report = export_lightmaps(context, self.directory, self.png_encoding, self.exposure, self.exr_encoding)
        except (ValueError, OSError) as exc:
            self.report({"ERROR"}, f"Radiosity: {exc}")
            return {"CANCELLED"}

        self.report({"INFO"}, f"Wrote {len(report['files'])} files for {len(report['objects'])} object(s) "
                              f"to {report['directory']}")
        return {"FINISHED"}


CLASSES = (RADIOSITY_OT_bake, RADIOSITY_OT_relight, RADIOSITY_OT_estimate, RADIOSITY_OT_cancel, RADIOSITY_OT_clear,
           RADIOSITY_OT_export_lightmaps)


HANDLERS = ((bpy.app.handlers.load_pre, _on_load_pre), (bpy.app.handlers.load_post, _on_load_post))


def register():
    bpy.types.WindowManager.radiosity_cancel = bpy.props.BoolProperty(default=False)
    for c in CLASSES:
        bpy.utils.register_class(c)
    for handlers, fn in HANDLERS:
        if fn not in handlers:
            handlers.append(fn)


def unregister():
    stop_running_bake(bpy.context.window_manager)
    for handlers, fn in HANDLERS:
        if fn in handlers:
            handlers.remove(fn)
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)
    del bpy.types.WindowManager.radiosity_cancel
