"""The last bake of each scene, kept for Relight, and the relight itself.

A finished bake's job (its arrays, its core result and lightmaps, what it wrote) stays in
memory while Blender runs, per scene (KEPT, keyed by the scene's name); with the panel's
Keep on Disk (or the command line's --cache), its transport goes into a cache folder too,
so that a later run relights a scene baked in an earlier one. Relight reads the scene
again, asks the core what only a bake can follow (core.BakeResult.changes: geometry, light
placement, glass, shading, new emitters) and what the extension adds to that (the meshes
baked, their Lightmap UVs), and otherwise re-solves with the new light values and rewrites
what the bake wrote. Nothing bpy goes into the core, and nothing of the core into the .blend.
"""
import hashlib
import os
import time

import numpy as np

from .. import core
from . import probes as scene_probes
from .extract import as_rendered, extract

# scene name -> the BakeJob of its last bake (in memory while Blender runs)
KEPT = {}
CACHE_NAME = "{scene}.radiosity-transport.npz"


def keep(job, scene):
    """Keep a finished job as scene's last bake (what Relight starts from), with the digest
    of the Lightmap UVs it wrote."""
    job.uv_digest = _uv_digest([t.object_name for t in job.data.targets]) if job.target == "LIGHTMAP" else None
    job.values = core.radiosity.relight.values(job.scene)  # the light values written
    KEPT[scene.name] = job


def forget(scene=None):
    """Drop the kept bake of scene (all of them with None)."""
    if scene is None:
        KEPT.clear()
    else:
        KEPT.pop(scene.name, None)


def kept(scene):
    return KEPT.get(scene.name)


def cache_path(folder, scene):
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in scene.name)
    return os.path.join(folder, CACHE_NAME.format(scene=safe))


def resolve_cache_folder(path):
    """The cache folder as an absolute path (Blender's // is the .blend's folder); refused
    inside the extension's own folder, which an update replaces."""
    import bpy
    if path.startswith("//") and not bpy.data.filepath:
        raise ValueError("the cache folder is relative to the .blend file (//), but the file is not saved yet: "
                         "save it, or name an absolute folder")
    return checked_cache_folder(bpy.path.abspath(path))


def checked_cache_folder(folder):
    """folder as an absolute path; refused inside the extension's own folder."""
    folder = os.path.abspath(folder)
    ours = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        inside = os.path.commonpath([folder, ours]) == ours
    except ValueError:  # on two Windows drives
        inside = False
    if inside:
        raise ValueError(f"the cache folder {folder} lies inside the extension's folder, which an update "
                         "replaces: choose another")
    return folder


def save(job, folder, scene):
    """Write job's transport into folder; returns the file's path and bytes."""
    path = cache_path(folder, scene)
    meta = dict(target=job.target, content=job.content, attribute_name=job.attribute_name,
                objects=sorted(t.object_name for t in job.data.targets), core_kw=job.core_kw)
    if job.target == "LIGHTMAP":
        if any(lm.kept is None for lm in job.lightmaps):
            raise ValueError("the lightmaps were too large to keep their gather records")
        names = [t.object_name for t in job.data.targets]
        meta.update(uv_digest=job.uv_digest, atlases=[
            dict(image_name=a.image_name, objects=[names[k] for k in a.targets], width=a.width, height=a.height,
                 texels_per_metre=a.texels_per_metre, reused=a.reused) for a in job.atlases])
    size = core.save_transport(job.result, path, extra=meta, lightmaps=job.lightmaps)
    return path, size


def unfit_settings(job, settings, only):
    """Why a kept job cannot serve a bake of the meshes `only` with these settings (the
    same preset, seed, refinement, target, content and attribute; threads do not change a
    bake), or None when it can."""
    def same(kw):
        return {k: v for k, v in kw.items() if k != "threads"}
    if job.target != "ATTRIBUTE" or settings.target != "ATTRIBUTE":
        return "lightmaps are baked anew"
    if same(job.core_kw) != same(settings.core_settings()):
        return "the bake settings differ from the cached bake's"
    if job.content != settings.content or job.attribute_name != (settings.attribute_name or "Radiosity"):
        return "the content or the attribute differs from the cached bake's"
    missing = set(only) - {t.object_name for t in job.data.targets}
    if missing:
        return f"{', '.join(sorted(missing)[:5])} were not in the cached bake"
    return None


def _uv_digest(names):
    import bpy

    from .lightmap.write import LIGHTMAP_UV
    h = hashlib.sha256()
    for name in names:
        ob = bpy.data.objects.get(name)
        layer = None if ob is None or ob.type != "MESH" else ob.data.uv_layers.get(LIGHTMAP_UV)
        h.update(name.encode())
        if layer is not None:
            uv = np.empty(len(ob.data.loops) * 2, np.float32)
            layer.uv.foreach_get("vector", uv)
            h.update(uv.tobytes())
    return h.hexdigest()


class Relight:
    """One relight: the scene read again (constructor, main thread), checked against the
    kept job, re-solved (run, no bpy) and written (finish, main thread) by the kept job's
    own writer. reasons lists what only a bake can follow; run() refuses while there are any."""

    def __init__(self, context, job):
        self.job = job
        t0 = time.perf_counter()
        with as_rendered(context) as depsgraph:
            data = extract(depsgraph)
        names = [t.object_name for t in job.data.targets]
        by_name = {t.object_name: t for t in data.targets}
        self.reasons = []
        missing = [n for n in names if n not in by_name]
        if missing:
            self.reasons.append(f"meshes baked are gone or excluded: {', '.join(missing[:5])}")
        else:
            data.targets = [by_name[n] for n in names]
            moved = [t.object_name for t, o in zip(data.targets, job.data.targets)
                     if (t.first, t.count, t.n_loops) != (o.first, o.count, o.n_loops)]
            if moved:
                self.reasons.append(f"the meshes' faces changed: {', '.join(moved[:5])}")
        self.scene = data.core_scene()
        self.reasons += job.result.changes(self.scene)
        if job.target == "LIGHTMAP" and job.uv_digest != _uv_digest(names):
            self.reasons.append("the Lightmap UV maps were edited")
        if job.target == "LIGHTMAP" and any(lm.kept is None for lm in job.lightmaps):
            self.reasons.append("the lightmaps were too large to keep their gather records")
        self.data = data
        self.read_seconds = time.perf_counter() - t0
        self.result, self.lightmaps, self.probes = None, [], None

    def run(self):
        if self.reasons:
            raise core.SceneChanged(self.reasons)
        self.result = self.job.result.relit(self.scene)
        self.lightmaps = [core.relight_lightmap(lm, self.result) for lm in self.job.lightmaps]
        # probes gathered again: their rays follow the geometry, so they are a new bake's
        self.probes = scene_probes.bake(self.result, self.job.probe_grids, self.job.core_kw.get("seed", 0))

    def finish(self, only=None):
        """Write through the kept job, which then holds the relit state (a second relight
        starts from it: the transport is the same); with only (names), to those meshes alone
        (colour attributes)."""
        job = self.job
        job.data, job.scene, job.result, job.lightmaps = self.data, self.scene, self.result, self.lightmaps
        job.probes = self.probes
        job.messages, job._thread = [], None
        if only is None:
            return job.finish()
        every = job.data.targets
        job.data.targets = [t for t in every if t.object_name in only]
        try:
            return job.finish()
        finally:
            job.data.targets = every

    def summary(self, seconds):
        what = "lightmaps" if self.job.target == "LIGHTMAP" else f"'{self.job.attribute_name}'"
        return (f"Radiosity relit in {seconds:.2f} s with no new rays: {self.result.stats['patches']} patches, "
                f"rewrote {what}")


class _Overrides:
    """scene.radiosity with some values replaced (what the cached bake wrote)."""

    def __init__(self, base, **values):
        self._base, self._values = base, values

    def __getattr__(self, name):
        values = self.__dict__["_values"]
        return values[name] if name in values else getattr(self.__dict__["_base"], name)


def job_from_cache(context, path):
    """A job for the scene as it is now, its result the transport cached at path (raises
    ValueError, SceneChanged among them, when it cannot be used)."""
    from .job import BakeJob
    meta = core.radiosity.stored.read_header(path).get("extra", {})
    lightmaps = meta.get("target") == "LIGHTMAP"
    settings = _Overrides(context.scene.radiosity, target=meta["target"], attribute_name=meta["attribute_name"],
                          **{"lightmap_content" if lightmaps else "content": meta["content"]})
    job = BakeJob(context, settings, only=meta.get("objects"))
    job.core_kw = meta.get("core_kw", job.core_kw)  # the settings it was baked with
    job.result = core.load_transport(path, job.scene)
    job.uv_digest = meta.get("uv_digest")
    if lightmaps:
        job.lightmaps = core.load_lightmaps(path, job.result)
        job.atlases = _stored_atlases(job, meta["atlases"])
    return job


def _stored_atlases(job, infos):
    """The atlases of a cached lightmap bake, on the meshes' Lightmap UV maps as they are now
    (Relight refuses when those differ from the ones the bake wrote)."""
    from .lightmap import uv as lightmap_uv
    index = {t.object_name: k for k, t in enumerate(job.data.targets)}
    atlases = []
    for info, lm in zip(infos, job.lightmaps):
        atlas = lightmap_uv.Atlas(info["image_name"], [index[n] for n in info["objects"]], info["width"],
                                  info["height"], reused=info["reused"], texels_per_metre=info["texels_per_metre"])
        first = 0
        for k in atlas.targets:
            t = job.data.targets[k]
            atlas.corner_uv[k] = lm.kept.uv[first:first + t.count]
            atlas.chart[k] = lm.kept.chart[first:first + t.count]
            atlas.loop_uv[k] = t.lightmap_uv if t.lightmap_uv is not None else np.zeros((t.n_loops, 2))
            first += t.count
        atlases.append(atlas)
    return atlases
