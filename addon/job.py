"""One bake, shared by the operator (UI and headless) and the command line.

Making a BakeJob reads the scene on the main thread, run() calls the core (any thread, no
bpy), finish() writes the attributes or lightmaps on the main thread. Nothing is written
unless run() succeeded, so a failed or cancelled bake leaves the scene as it was.
"""
import threading
import time

import numpy as np

from .. import core
from . import probes as scene_probes
from .extract import as_rendered, extract
from .lightmap import uv as lightmap_uv
from .writeback import write_results

# share of the progress bar the radiosity solve takes when lightmaps follow it
SOLVE_SHARE = 0.35
# and the light probes' share, at the end, when there are probes
PROBE_SHARE = 0.05


class BakeJob:
    """One bake from reading the scene to writing the result.

    Holds the settings read from scene.radiosity (target, content, the core's keyword
    arguments, the lightmap options), the extracted arrays (data, an extract.Extracted) and the
    core.Scene made from them, then what the core returns: result (core.bake's) and, for
    lightmaps, the atlases planned and one baked lightmap per atlas. messages collects
    (level, text) for the user; error and cancelled say how run() ended.

    Threads: the constructor (extract, the up-front refusals, the atlas plan) and finish()
    (writing into the .blend) touch bpy and run on the main thread only. run() touches no
    bpy, only the core and these arrays: start() runs it on a worker thread (the operator's
    invoke()), while the operator's execute() and the command line call it directly. During
    a threaded run the main thread only reads progress, stage and done, and calls cancel(),
    which sets an Event the core polls; the worker reports through _progress(), which sets
    progress and stage.
    """

    def __init__(self, context, settings, only=None):
        self.settings = settings
        self.only = None if only is None else set(only)
        self.attribute_name = settings.attribute_name or "Radiosity"
        self.target = settings.target
        self.lightmap_opts = settings.lightmap_settings() if self.target == "LIGHTMAP" else None
        self.content = settings.content if self.target == "ATTRIBUTE" else settings.lightmap_content
        self.core_kw = settings.core_settings()
        self.atlases, self.lightmaps = [], []
        self.probe_grids = scene_probes.plan(context.scene, settings)
        self.probes = None
        self.scene_name = context.scene.name
        self.result = None
        self.error = None
        self.cancelled = False
        self.progress = 0.0
        self.stage = "reading scene"
        self._cancel = threading.Event()
        self._thread = None
        self._started = None
        t0 = time.perf_counter()
        with as_rendered(context) as depsgraph:
            self.data = extract(depsgraph)
        self.messages = list(self.data.messages)
        if self.only is not None:
            self._select(context)
        if not self.data.targets:
            raise ValueError("no mesh can receive the bake: every mesh is excluded, shared, linked or "
                             "has its topology changed by modifiers (see the messages above)")
        self.scene = self.data.core_scene()
        if not self.scene.has_light():
            raise ValueError("the scene has no light: add a lamp, an emissive material or a world colour")
        if self.target == "LIGHTMAP":
            self._check_lightmaps(context)
        self.read_seconds = time.perf_counter() - t0
        self.write_seconds = 0.0

    def _select(self, context):
        """Only the meshes named in self.only are written; the rest of the scene still blocks
        and reflects light. A name the scene lacks, or a mesh that cannot be written, refuses."""
        scene_names = {ob.name for ob in context.scene.objects}
        missing = sorted(self.only - scene_names)
        if missing:
            raise ValueError(f"no object named {', '.join(repr(n) for n in missing)} in scene '{context.scene.name}'")
        writable = {t.object_name for t in self.data.targets}
        unwritable = sorted(self.only - writable)
        if unwritable:
            raise ValueError(f"{', '.join(repr(n) for n in unwritable)} cannot be baked (not a mesh, excluded, "
                             "shared or linked: see the messages)")
        self.data.targets = [t for t in self.data.targets if t.object_name in self.only]

    def estimate(self, rate=None):
        """What this bake will cost (core.estimate): patches, rays, texels, bytes, seconds;
        rate: the rays per second to assume (default: measured now)."""
        texels = sum(int(self._atlas_texels(self._atlas_meshes(a))[0]) for a in self.atlases)
        return core.estimate(self.scene, texels=texels, for_lightmaps=self.target == "LIGHTMAP", rate=rate,
                             light_probes=sum(len(p) for _, p in self.probe_grids), **self.core_kw)

    def _check_lightmaps(self, context):
        """Refuse, before any work, what the lightmap pass could not write or fit."""
        import bpy

        from .lightmap.write import MARK, foreign_uv_maps
        opts = self.lightmap_opts
        obs = [bpy.data.objects[t.object_name] for t in self.data.targets]
        if not opts["reuse_uv"]:
            foreign = foreign_uv_maps(obs)
            if foreign:
                raise ValueError(f"{', '.join(foreign[:5])} already ha{'s' if len(foreign) == 1 else 've'} a UV map "
                                 "named Lightmap that Radiosity Baker did not make: turn on Reuse Lightmap UVs, "
                                 "or rename that map")
        self._resolve_density()
        self.atlases = lightmap_uv.plan(self.data.targets, opts)
        # an image that objects outside this bake show (another scene's, or those left out by
        # `only`) keeps their light: this bake's atlas is named after the scene instead
        ours = {t.object_name for t in self.data.targets}
        shown_elsewhere = {ob.get(MARK) for ob in bpy.data.objects if ob.get(MARK) and ob.name not in ours}
        for atlas in self.atlases:
            if atlas.image_name in shown_elsewhere:
                name = f"{context.scene.name}_{atlas.image_name}"
                self.messages.append(("INFO", f"{atlas.image_name} shows objects outside this bake: this bake's "
                                              f"lightmap is {name}"))
                atlas.image_name = name
        rays = core.BakeSettings.from_quality(**{k: v for k, v in self.core_kw.items() if k != "seed"}).texel_rays
        for atlas in self.atlases:
            meshes = self._atlas_meshes(atlas)
            core.lightmap.atlas.check_request(meshes, opts["texels_per_metre"], opts["resolution"], opts["padding"])
            texels, side = self._atlas_texels(meshes)
            directional = opts.get("directional", False)
            core.lightmap.gather.check_memory(int(texels), side, side, rays, directional=directional,
                                              keep=core.lightmap.gather.keeps_records(side, side, rays, directional))

    def _atlas_meshes(self, atlas):
        """The atlas's targets as (world vertices in metres, triangles)."""
        opts = self.lightmap_opts
        return [lightmap_uv.target_mesh(self.scene, self.data.targets[k], opts["metres_per_unit"])
                for k in atlas.targets]

    def _atlas_texels(self, meshes):
        """(texels an atlas of these meshes will gather, its side) before it is packed."""
        opts = self.lightmap_opts
        if opts["resolution"]:
            side = opts["resolution"]
            return 0.8 * side * side, side
        texels = core.lightmap.atlas.surface_area(meshes) * opts["texels_per_metre"] ** 2
        return texels, int(np.sqrt(texels / core.lightmap.atlas.FILL)) + 1

    def _resolve_density(self):
        """The lightmap sizes work in metres (the geometry x the unit scale), so the user's
        texels per metre are used as they are. A density of 0 (automatic) becomes the one at
        which all targets together fill about auto_side^2 texels, the same for every atlas
        so texels are one size across objects; with a fixed resolution it is None."""
        opts = self.lightmap_opts
        opts["automatic"] = not opts["resolution"] and not opts["texels_per_metre"]
        if opts["resolution"]:
            opts["texels_per_metre"] = None
        elif opts["automatic"]:
            meshes = [lightmap_uv.target_mesh(self.scene, t, opts["metres_per_unit"]) for t in self.data.targets]
            opts["texels_per_metre"] = core.lightmap.atlas.density_for(meshes, opts["auto_side"])

    # ---- core, off the main thread ----
    def _progress(self, fraction, stage):
        if self._started is None:
            self._started = time.perf_counter()
        self.progress, self.stage = fraction, stage

    def seconds_left(self):
        """Time left at the pace so far, or None before there is a pace to go by (the first
        second, or the first 2 %)."""
        return time_left(self._started, self.progress)

    def _span(self, a, b):
        return lambda f, stage: self._progress(a + (b - a) * f, stage)

    def run(self):
        try:
            end = 1.0 - PROBE_SHARE if self.probe_grids else 1.0
            share = SOLVE_SHARE * end if self.target == "LIGHTMAP" else end
            kw = core.radiosity.settings.lightmap_solve(self.core_kw) if self.target == "LIGHTMAP" else self.core_kw
            self.result = core.bake(self.scene, progress=self._span(0.0, share), cancel=self._cancel.is_set, **kw)
            if self.target == "LIGHTMAP":
                self._bake_lightmaps(share, end)
            self.bake_probes(end)
        except (core.Cancelled, InterruptedError):
            self.cancelled = True
        except Exception as exc:  # reported to the user by whoever started the job
            self.error = exc

    def bake_probes(self, start=0.0):
        """The light probes of the solved result (self.probes), when the settings ask for them."""
        self.probes = scene_probes.bake(self.result, self.probe_grids, self.core_kw.get("seed", 0),
                                        self._span(start, 1.0), self._cancel.is_set)

    def _bake_lightmaps(self, start, end=1.0):
        opts, targets = self.lightmap_opts, self.data.targets
        n = len(self.atlases)
        for i, atlas in enumerate(self.atlases):
            a = start + (end - start) * i / n
            b = start + (end - start) * (i + 1) / n
            self._progress(a, "unwrap")
            lightmap_uv.make_uvs(self.scene, targets, atlas, opts, self.messages, cancel=self._cancel.is_set)
            tris = np.concatenate([np.arange(targets[k].first, targets[k].first + targets[k].count)
                                   for k in atlas.targets])
            uv = np.concatenate([atlas.corner_uv[k] for k in atlas.targets])
            chart = np.concatenate([atlas.chart[k] for k in atlas.targets])
            lm = core.bake_lightmap(self.result, tris, uv, chart, atlas.width, atlas.height,
                                    padding=opts["padding"], seed=self.core_kw.get("seed", 0),
                                    progress=self._span(a, b), cancel=self._cancel.is_set,
                                    directional=opts.get("directional", False))
            self.lightmaps.append(lm)

    def start(self):
        self._thread = threading.Thread(target=self.run, name="radiosity-bake", daemon=True)
        self._thread.start()

    def cancel(self):
        self._cancel.set()

    def join(self, timeout=None):
        """Wait for a threaded run to end (at most timeout seconds); whether it has."""
        if self._thread is not None:
            self._thread.join(timeout)
        return self.done

    @property
    def done(self):
        return self._thread is None or not self._thread.is_alive()

    # ---- back on the main thread ----
    def finish(self):
        """Write the result; after a threaded run, only where the scene is as it was read
        (what changed meanwhile is said in messages)."""
        t0 = time.perf_counter()
        stale = self._changed_since_read() if self._thread is not None else set()
        if self.target == "LIGHTMAP":
            if stale:
                names = ", ".join(sorted(stale))
                self.messages.append(("ERROR", "no lightmap written: they share atlases with meshes that changed, "
                                               f"were renamed or removed while the bake ran ({names}); bake again"))
                written = []
            else:
                written = self._write_lightmaps()
        else:
            values = self.result.corner_radiance if self.content == "COMBINED" else self.result.corner_irradiance
            keep = [t for t in self.data.targets if t.object_name not in stale]
            written = write_results(keep, values, self.attribute_name, self.content)
        self.write_probes()
        self.write_seconds = time.perf_counter() - t0
        return written

    def write_probes(self):
        """The probes into the scene, replacing an earlier bake's (which go when this bake has none)."""
        import bpy
        scene = bpy.data.scenes.get(self.scene_name)
        if scene is None:
            return
        if self.probes is None:
            if scene_probes.clear(scene):
                self.messages.append(("INFO", "removed the light probes of an earlier bake (Light Probes is off)"))
            return
        scene_probes.write(scene, self.probes, self.probe_grids)

    def _changed_since_read(self):
        """The scene read again (the user kept working while the worker ran): the names of the
        target meshes that changed, were renamed or removed, which are not written; what else
        changed goes into messages."""
        import bpy
        old = self.data
        try:
            with as_rendered(bpy.context) as depsgraph:
                new = extract(depsgraph)
        except ValueError:
            new = None
        if new is not None and self.only is not None:
            new.targets = [t for t in new.targets if t.object_name in self.only]
        if new is not None and _same_scene(old, new):
            return set()
        by_name = {} if new is None else {t.object_name: t for t in new.targets}
        stale = set()
        for t in old.targets:
            n = by_name.get(t.object_name)
            same = n is not None and (n.mesh_name, n.n_loops, n.count) == (t.mesh_name, t.n_loops, t.count)
            if not same or not np.array_equal(old.vertices[old.triangles[t.first:t.first + t.count]],
                                              new.vertices[new.triangles[n.first:n.first + n.count]]):
                stale.add(t.object_name)
        if stale:
            self.messages.append(("WARNING", "not written, changed, renamed or removed while the bake ran: "
                                             f"{', '.join(sorted(stale))}; bake again for them"))
        if len(stale) < len(old.targets):
            self.messages.append(("WARNING", "the scene changed while the bake ran (geometry, materials, lights or "
                                             "world): the light written is the scene's as it was when the bake "
                                             "started; bake again to bring it up to date"))
        return stale

    def _write_lightmaps(self):
        from .lightmap.write import remove_unused, write_atlas, write_directional
        written, hooked = [], {}
        for atlas, lm in zip(self.atlases, self.lightmaps):
            pixels = lm.radiance if self.content == "COMBINED" else lm.irradiance
            info = dict(content=self.content, width=atlas.width, height=atlas.height,
                        units="W m^-2 sr^-1" if self.content == "COMBINED" else "W m^-2 sr^-1 (E/pi)",
                        texels_per_metre=atlas.texels_per_metre, padding=self.lightmap_opts["padding"],
                        reused_uv=atlas.reused, objects=[self.data.targets[k].object_name for k in atlas.targets],
                        texel_scale={self.data.targets[k].object_name: self.data.targets[k].texel_scale
                                     for k in atlas.targets},
                        valid_texels=lm.stats["valid_texels"])
            written += write_atlas(atlas, self.data.targets, pixels, info, lm.valid, hooked, self.messages)
            l1 = lm.l1_radiance if self.content == "COMBINED" else lm.l1
            write_directional(atlas.image_name, l1, info, lm.valid, self.lightmap_opts.get("encoding", "SH"), pixels,
                              lm.l1_normal)
        # this bake's images replace the last one's: an atlas no object shows any more goes
        removed = remove_unused()
        if removed:
            self.messages.append(("INFO", f"removed {removed} lightmap image(s) of an earlier bake that no "
                                          "object shows any more"))
        return written

    def summary(self):
        s = self.result.stats
        extra = self.lightmaps + ([self.probes] if self.probes is not None else [])
        seconds = s["seconds"] + sum(part.stats["seconds"] for part in extra)
        rays = s["rays"] + sum(part.stats["rays"] for part in extra)
        text = (f"Radiosity baked in {seconds + self.read_seconds + self.write_seconds:.1f} s: "
                f"{s['patches']} patches, {rays:,} rays, {s['iterations']} iterations, "
                f"residual {s['residual']:.1e}")
        if self.lightmaps:
            sizes = ", ".join(f"{a.image_name} {a.width}x{a.height}" for a in self.atlases)
            density = ", ".join(dict.fromkeys(f"{a.texels_per_metre:.3g}" for a in self.atlases))
            auto = " (automatic)" if self.lightmap_opts["automatic"] else ""
            text += f"; lightmaps {sizes} at {density} texels per metre{auto}"
        if self.probes is not None:
            inside = int(self.probes.inside.sum())
            text += f"; {len(self.probes.positions)} light probes" + (f" ({inside} inside geometry)" if inside else "")
        return text


def time_left(started, fraction):
    """Seconds left of a run started at perf_counter() time started and fraction done, at
    its pace so far; None for the first second or 2 %."""
    if started is None:
        return None
    elapsed = time.perf_counter() - started
    if elapsed < 1.0 or fraction < 0.02:
        return None
    return elapsed * (1 - fraction) / fraction


def eta_text(seconds):
    """'about 40 s left', '' when unknown."""
    if seconds is None:
        return ""
    if seconds >= 90:
        return f"about {seconds / 60:.0f} min left"
    return f"about {max(seconds, 1):.0f} s left"


def _same_scene(a, b):
    """Whether two reads of the scene (extract.Extracted) hold the same light and geometry."""
    arrays = ("vertices", "triangles", "albedo", "emission")
    return (all(np.array_equal(getattr(a, k), getattr(b, k)) for k in arrays) and tuple(a.sky) == tuple(b.sky)
            and repr(a.lights) == repr(b.lights) and len(a.targets) == len(b.targets))
