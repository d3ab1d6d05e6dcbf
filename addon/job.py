"""One bake, shared by the operator (UI and headless) and the command line.

prepare() reads the scene on the main thread, run() calls the core (any thread, no bpy),
finish() writes the attributes on the main thread. Nothing is written unless run() succeeded,
so a failed or cancelled bake leaves the scene as it was.
"""
import threading
import time

from .. import core
from .extract import extract
from .writeback import write_results


class BakeJob:
    def __init__(self, context, settings):
        self.settings = settings
        self.attribute_name = settings.attribute_name or "Radiosity"
        self.content = settings.content
        self.core_kw = settings.core_settings()
        self.result = None
        self.error = None
        self.cancelled = False
        self.progress = 0.0
        self.stage = "reading scene"
        self._cancel = threading.Event()
        self._thread = None
        t0 = time.perf_counter()
        depsgraph = context.evaluated_depsgraph_get()
        self.data = extract(depsgraph)
        self.messages = list(self.data.messages)
        if not self.data.targets:
            raise ValueError("no mesh can receive the bake: every mesh is excluded, shared, linked or "
                             "has its topology changed by modifiers (see the messages above)")
        self.scene = core.Scene(self.data.vertices, self.data.triangles, self.data.albedo,
                                self.data.emission, self.data.lights, self.data.sky, self.data.textures)
        if not self.scene.has_light():
            raise ValueError("the scene has no light: add a lamp, an emissive material or a world colour")
        self.read_seconds = time.perf_counter() - t0
        self.write_seconds = 0.0

    # ---- core, off the main thread ----
    def _progress(self, fraction, stage):
        self.progress, self.stage = fraction, stage

    def run(self):
        try:
            self.result = core.bake(self.scene, progress=self._progress, cancel=self._cancel.is_set,
                                    **self.core_kw)
        except core.Cancelled:
            self.cancelled = True
        except Exception as exc:  # reported to the user by whoever started the job
            self.error = exc

    def start(self):
        self._thread = threading.Thread(target=self.run, name="radiosity-bake", daemon=True)
        self._thread.start()

    def cancel(self):
        self._cancel.set()

    @property
    def done(self):
        return self._thread is None or not self._thread.is_alive()

    # ---- back on the main thread ----
    def finish(self):
        t0 = time.perf_counter()
        values = self.result.corner_radiance if self.content == "COMBINED" else self.result.corner_irradiance
        written = write_results(self.data.targets, values, self.attribute_name)
        self.write_seconds = time.perf_counter() - t0
        return written

    def summary(self):
        s = self.result.stats
        return (f"Radiosity baked in {s['seconds'] + self.read_seconds + self.write_seconds:.1f} s: "
                f"{s['patches']} patches, {s['rays']:,} rays, {s['iterations']} iterations, "
                f"residual {s['residual']:.1e}")
