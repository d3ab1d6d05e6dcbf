"""Lightmap UVs for the bake's targets: which objects share an atlas, xatlas unwraps (in a
child process), and checks of a reused "Lightmap" map. Arrays only, no bpy, so it can run
on the worker thread: make_uvs does; plan and target_mesh also serve the checks BakeJob
makes on the main thread before the bake.

Lightmap sizes work in metres: the geometry (Blender units) times opts["metres_per_unit"],
the scene's unit scale, is what xatlas unwraps and what opts["texels_per_metre"] applies to,
so the same room modelled in metres or in millimetres gets the same atlas."""
from dataclasses import dataclass, field

import numpy as np

from ... import core
from ...core.common.topology import components
from ...core.lightmap.texels import Texels, uv_area


@dataclass
class Atlas:
    image_name: str
    targets: list            # indices into the job's targets
    width: int = 0
    height: int = 0
    loop_uv: dict = field(default_factory=dict)   # target index -> (n_loops, 2)
    corner_uv: dict = field(default_factory=dict)  # target index -> (count, 3, 2)
    chart: dict = field(default_factory=dict)      # target index -> (count,)
    reused: bool = False
    texels_per_metre: float = 0.0  # as packed


def plan(targets, opts):
    """One atlas for everything, or one per object."""
    if opts["per_object"]:
        return [Atlas(f"{t.object_name}_lightmap", [k]) for k, t in enumerate(targets)]
    return [Atlas(f"{opts['atlas_name']}_lightmap", list(range(len(targets))))]


def target_mesh(scene, t, metres_per_unit=1.0):
    """(world vertices x metres_per_unit x the target's texel scale, local triangles) of
    one target. The texel scale (Object > Radiosity > Texel Density Scale) enlarges the mesh
    as xatlas and the atlas sizes see it, so its charts get that many times the texels per
    metre and its share of an atlas grows with it."""
    tri = scene.triangles[t.first:t.first + t.count]
    used, local = np.unique(tri, return_inverse=True)
    factor = metres_per_unit * t.texel_scale
    v = scene.vertices[used]
    return (v if factor == 1 else v * factor), local.reshape(-1, 3)


def uv_charts(corner_uv, triangles):
    """Chart of each triangle for given UVs: triangles joined where they share a vertex at
    the same UV position."""
    key = np.concatenate([triangles.reshape(-1, 1), np.round(corner_uv.reshape(-1, 2) * 2**20)], 1)
    _, ids = np.unique(key, axis=0, return_inverse=True)
    labels = components(ids.reshape(-1, 3), int(ids.max()) + 1 if len(ids) else 0)
    return np.unique(labels, return_inverse=True)[1].reshape(-1)


def check_uv(corner_uv, triangles, world_area, width, height):
    """Problems of existing UVs, as text (empty when fine): degenerate or overlapping."""
    problems = []
    area = uv_area(corner_uv * [width, height])
    flat = int(np.count_nonzero((area < 1e-6) & (world_area > 0)))
    if flat:
        problems.append(f"{flat} face(s) with no UV area")
    if np.any(corner_uv < 0) or np.any(corner_uv > 1):
        problems.append("UVs outside 0-1")
    tex = Texels(np.clip(corner_uv, 0, 1), uv_charts(corner_uv, triangles), width, height)
    shared = int(tex.shared.sum())
    if shared:
        problems.append(f"charts overlap on {shared} texel(s)")
    return problems


def _size_for(scene, targets, atlas, corner_uvs, opts):
    """(width, height, texels per metre) of an atlas on reused UVs."""
    world = sum(scene.area[targets[k].first:targets[k].first + targets[k].count].sum() for k in atlas.targets)
    uv = sum(uv_area(corner_uvs[k]).sum() for k in atlas.targets)
    stretch = np.sqrt(world / max(uv, 1e-12)) * opts["metres_per_unit"]  # metres per UV length
    if opts["resolution"]:
        side = int(opts["resolution"])
        return side, side, side / max(stretch, 1e-300)
    side = int(np.ceil(opts["texels_per_metre"] * stretch))
    if side > core.lightmap.atlas.MAX_RESOLUTION:
        raise ValueError(f"the reused Lightmap UVs need {side} x {side} texels at {opts['texels_per_metre']:g} "
                         f"texels per metre, above the {core.lightmap.atlas.MAX_RESOLUTION} limit: lower the density")
    side = max(side, 16)
    return side, side, side / max(stretch, 1e-300)


def make_uvs(scene, targets, atlas, opts, messages, cancel=None):
    """Fill atlas with UVs: the reused "Lightmap" maps when asked and sound, else xatlas."""
    if opts["reuse_uv"] and all(targets[k].lightmap_uv is not None for k in atlas.targets):
        corner = {k: targets[k].lightmap_uv[targets[k].loops] for k in atlas.targets}
        w, h, tpm = _size_for(scene, targets, atlas, corner, opts)
        problems = []
        for k in atlas.targets:
            t = targets[k]
            tri = scene.triangles[t.first:t.first + t.count]
            for p in check_uv(corner[k], tri, scene.area[t.first:t.first + t.count], w, h):
                problems.append(f"'{t.object_name}': {p}")
        if problems and opts["reunwrap_invalid"]:
            messages.append(("WARNING", f"the Lightmap UVs of {atlas.image_name} are unusable ("
                             + "; ".join(problems) + "): unwrapped anew"))
        else:
            if problems:
                messages.append(("WARNING", f"the Lightmap UVs of {atlas.image_name} have problems ("
                                 + "; ".join(problems) + "): baked as they are; turn on Re-unwrap Invalid to fix"))
            atlas.width, atlas.height, atlas.reused, atlas.texels_per_metre = w, h, True, tpm
            first = 0
            for k in atlas.targets:
                t = targets[k]
                atlas.loop_uv[k] = targets[k].lightmap_uv
                atlas.corner_uv[k] = corner[k]
                atlas.chart[k] = uv_charts(corner[k], scene.triangles[t.first:t.first + t.count]) + first
                first = int(atlas.chart[k].max()) + 1 if len(atlas.chart[k]) else first
            return
    elif opts["reuse_uv"]:
        missing = [targets[k].object_name for k in atlas.targets if targets[k].lightmap_uv is None]
        messages.append(("INFO", f"no Lightmap UV map on {', '.join(missing[:5])}: {atlas.image_name} unwrapped anew"))
    meshes = [target_mesh(scene, targets[k], opts["metres_per_unit"]) for k in atlas.targets]
    un = core.unwrap(meshes, opts["texels_per_metre"], opts["resolution"], opts["padding"], cancel=cancel)
    atlas.width, atlas.height, atlas.texels_per_metre = un.width, un.height, un.texels_per_metre
    conflicts = 0
    for k, uv, chart in zip(atlas.targets, un.uv, un.chart):
        t = targets[k]
        loop_uv = np.zeros((t.n_loops, 2))
        flat_loops, flat_uv = t.loops.reshape(-1), uv.reshape(-1, 2)
        # a polygon's loop sits in several of its triangles: xatlas may put them in
        # different charts; the first triangle's UV wins
        first = np.unique(flat_loops, return_index=True)[1]
        loop_uv[flat_loops[first]] = flat_uv[first]
        conflicts += int(np.count_nonzero(np.abs(loop_uv[flat_loops] - flat_uv).max(1) > 1e-6))
        atlas.loop_uv[k] = loop_uv
        atlas.corner_uv[k] = loop_uv[t.loops]
        atlas.chart[k] = chart
    if conflicts:
        messages.append(("WARNING", f"{atlas.image_name}: xatlas cut {conflicts} polygon corner(s) apart; "
                                    "triangulate non-planar polygons for a clean lightmap"))
