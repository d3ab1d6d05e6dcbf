"""Light probes in the .blend: where they go (Light Probe Volumes or the panel's grid),
what a bake left (kept on the scene as ID properties, saved with the .blend), and their
files for engines (core.formats.probes)."""
import json
import os

import numpy as np

from ..core.formats import probes as probe_format
from ..core.probes import grid

STORE = "radiosity_probes"  # the scene's ID property holding the last bake's probes


def plan(scene, settings):
    """[(grid description dict, points (n, 3))] of the probes to bake: none when probes are
    off. Raises ValueError when there is nowhere to put them."""
    if settings.probes == "NONE":
        return []
    if settings.probes == "GRID":
        res = tuple(settings.probe_resolution)
        lo, hi = np.array(settings.probe_min), np.array(settings.probe_max)
        if np.any(hi < lo):
            raise ValueError("the probe grid's Max is below its Min on some axis: swap them on the Radiosity panel")
        return [(dict(name="Grid", kind="grid", resolution=list(res), min=lo.tolist(), max=hi.tolist()),
                 grid.box_points(lo, hi, res))]
    out = []
    for ob in sorted(scene.objects, key=lambda o: o.name):
        if ob.type == "LIGHT_PROBE" and ob.data.type == "VOLUME" and not ob.hide_render:
            p = ob.data
            res = (p.resolution_x, p.resolution_y, p.resolution_z)
            m = np.array(ob.matrix_world, np.float64)
            out.append((dict(name=ob.name, kind="volume", resolution=list(res), matrix=m.tolist()),
                        grid.volume_points(m, res)))
    if not out:
        raise ValueError("Light Probes is set to Light Probe Volumes but the scene has none: add one (Add > Light "
                         "Probe > Volume) over the space moving objects cross, or choose Grid")
    return out


def bake(result, grids, seed=0, progress=None, cancel=None):
    """The probes (core.Probes) of a solved result at plan()'s grids, or None without any
    (no bpy: runs on the bake's worker thread)."""
    if not grids:
        return None
    from .. import core
    points = np.concatenate([p for _, p in grids])
    return core.bake_probes(result, points, seed=seed, progress=progress, cancel=cancel)


def write(scene, probes, grids):
    """Keep probes (a core.Probes) on the scene, with the grid descriptions they came from
    (each given its first probe and count, in order)."""
    first, described = 0, []
    for g, points in grids:
        described.append(dict(g, first=first, count=len(points)))
        first += len(points)
    scene[STORE] = dict(positions=probes.positions.reshape(-1).tolist(), sh=probes.sh.reshape(-1).tolist(),
                        inside=probes.inside.astype(int).tolist(), grids=json.dumps(described))


def clear(scene):
    """Remove the probes a bake kept on the scene; whether there were any."""
    if STORE in scene:
        del scene[STORE]
        return True
    return False


def stored(scene):
    """(positions (N, 3), coefficients (N, 9, 3), inside (N,) bool, grids) the last bake kept
    on the scene, in Blender's frame, or None."""
    d = scene.get(STORE)
    if d is None:
        return None
    x = np.array(d["positions"].to_list(), np.float64).reshape(-1, 3)
    c = np.array(d["sh"].to_list(), np.float64).reshape(-1, 9, 3)
    inside = np.array(d["inside"].to_list(), bool).reshape(-1)
    return x, c, inside, json.loads(d["grids"])


def export(scene, folder):
    """Write probes.json and probes.bin into folder (a temporary one: the caller moves the
    set in whole); the file names, none when the scene has no probes."""
    found = stored(scene)
    if found is None:
        return []
    text, binary = probe_format.probe_files(*found)
    with open(os.path.join(folder, "probes.json"), "w") as f:
        f.write(text)
    with open(os.path.join(folder, "probes.bin"), "wb") as f:
        f.write(binary)
    return ["probes.json", "probes.bin"]
