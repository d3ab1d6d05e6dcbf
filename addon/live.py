"""Live Relight: while it is on, a change to a light, a material or the world relights the
last bake a moment later, as the user drags a strength or picks a colour.

A depsgraph handler sees the change and schedules one relight on a timer (so it runs after
the change, outside the depsgraph's own update, and once for a whole drag's burst of
updates); the relight's own writes (meshes, images) are not changes it answers. A change
only a bake can follow pauses it, with the reason in the panel, until the next bake.
"""
import bpy
from bpy.app.handlers import persistent

from .. import core
from . import relight

DELAY = 0.15  # seconds after the last change
# what a relight follows: the ID types whose updates ask for one
WATCHED = (bpy.types.Light, bpy.types.Material, bpy.types.World, bpy.types.ShaderNodeTree)
_pending = {"scene": None}


def _wants_relight(scene, depsgraph):
    s = scene.radiosity
    if not s.live_relight or relight.kept(scene) is None:
        return False
    if bpy.context.window_manager is not None and bpy.context.window_manager.radiosity_runtime.running:
        return False
    return any(isinstance(u.id, WATCHED) and (u.is_updated_shading or u.is_updated_geometry or
                                               isinstance(u.id, bpy.types.Light)) for u in depsgraph.updates)


@persistent
def on_depsgraph_update(scene, depsgraph):
    if not _wants_relight(scene, depsgraph):
        return
    _pending["scene"] = scene.name
    if not bpy.app.timers.is_registered(tick):
        bpy.app.timers.register(tick, first_interval=DELAY)


def tick():
    """Relight the scene a change asked for (a timer's callback; returns None: once)."""
    name, _pending["scene"] = _pending["scene"], None
    context = bpy.context
    scene = context.scene
    # the scene the change was made in, still the one shown, and not being edited
    if scene is None or scene.name != name or relight.kept(scene) is None:
        return None
    wm = context.window_manager
    rt = wm.radiosity_runtime if wm is not None else None

    def say(text):
        if rt is not None:
            rt.live_status = text
            for area in context.screen.areas if context.screen else ():
                if area.type == "PROPERTIES":
                    area.tag_redraw()

    if context.mode == "EDIT_MESH":
        say("Live relight waits while a mesh is in Edit Mode")
        return None
    try:
        job = relight.kept(scene)
        run = relight.Relight(context, job)
        if run.reasons:
            say("Live relight paused: " + "; ".join(run.reasons) + " (bake again)")
            return None
        # an update that changed no light value (a lightmap's own material hooks, a node
        # moved): nothing to write, and so no update of ours to answer in turn
        now = core.radiosity.relight.values(run.scene)
        if now == getattr(job, "values", None):
            return None
        run.run()
        run.finish()
        relight.keep(job, scene)
    except ValueError as exc:
        say(f"Live relight paused: {exc}")
        return None
    say(f"Live: relit in {run.result.stats['seconds']:.2f} s")
    return None


def register():
    if on_depsgraph_update not in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.append(on_depsgraph_update)


def unregister():
    if on_depsgraph_update in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.remove(on_depsgraph_update)
    if bpy.app.timers.is_registered(tick):
        bpy.app.timers.unregister(tick)
