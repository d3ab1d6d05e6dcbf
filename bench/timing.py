"""A whole bake through the extension, timed: open a .blend, set scene.radiosity, run the
job as the operator does (read, core, write)."""
import time


def timed_bake(bpy, job_mod, blend, **settings):
    """(seconds, job) of one bake of `blend` with the given scene.radiosity settings."""
    bpy.ops.wm.open_mainfile(filepath=blend, load_ui=False)
    s = bpy.context.scene.radiosity
    for key, value in settings.items():
        setattr(s, key, value)
    t0 = time.perf_counter()
    job = job_mod.BakeJob(bpy.context, s)
    job.run()
    if job.error:
        raise job.error
    job.finish()
    return time.perf_counter() - t0, job
