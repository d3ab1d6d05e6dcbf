"""Lightmap UVs from xatlas: charts cut and packed so that every texel belongs to one chart.

unwrap() runs xatlas in a child process (this file as a script; that is why this module
imports nothing but numpy and xatlas), for three reasons, each seen on this project's
machines: xatlas holds the GIL for the whole unwrap (seconds on a big scene), so a front end's
threads would stop; its task scheduler races (a worker keeps a pointer into a task queue
that another thread grows), so now and then a worker calls through a freed task and the
process dies by SIGSEGV (about once in 200 unwraps of the Cornell box's ten walls as separate
meshes): a child that dies so is run again; and destroying an atlas can hang for ever,
joining a worker that missed its wake-up: the child leaves without destroying it.

Lengths are the meshes' own units, taken as metres: "texels per metre" is texels per unit
of the vertices. A front end whose unit is another length hands over vertices in metres
(x metres per unit): xatlas's tolerances are absolute lengths, so that also makes the same
scene modelled in metres or millimetres unwrap alike.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike

# one mesh: vertices (V, 3) and triangles (T, 3)
Mesh = tuple[ArrayLike, ArrayLike]

MAX_RESOLUTION = 16384
# the share of an atlas that xatlas's packed charts fill, for estimates before the unwrap
FILL = 0.7


class Unwrapped:
    """One atlas: uv[k] (T_k, 3, 2) in [0, 1] for mesh k, chart[k] (T_k,) chart number (unique
    across the atlas), width x height texels, texels_per_metre as packed."""

    def __init__(self, uv: list[np.ndarray], chart: list[np.ndarray], width: int, height: int,
                 texels_per_metre: float):
        self.uv, self.chart = uv, chart
        self.width, self.height = int(width), int(height)
        self.texels_per_metre = float(texels_per_metre)


def surface_area(meshes: Sequence[Mesh]) -> float:
    return float(sum(0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1).sum()
                     for v, t in meshes))


def atlas_side(meshes: Sequence[Mesh], texels_per_metre: float) -> float:
    """The side of the square atlas the meshes pack into at this density (an estimate)."""
    return float(np.sqrt(surface_area(meshes) * texels_per_metre ** 2 / FILL))


def density_for(meshes: Sequence[Mesh], side: int) -> float:
    """Texels per metre (unit) at which the meshes pack into about side x side texels: a default
    density that follows the scene's surface area, so it suits a scene of any size or unit
    (as radiosity.patches.patch_size_for picks a patch size from a patch count)."""
    area = surface_area(meshes)
    if not area > 0:
        raise ValueError("the meshes to unwrap have no surface area")
    return float(side * np.sqrt(FILL / area))


def check_request(meshes: Sequence[Mesh], texels_per_metre: float | None = None, resolution: int | None = None,
                  padding: int = 2) -> None:
    """Refuse, before any work, what cannot fit in MAX_RESOLUTION^2 (with the estimate)."""
    if resolution is not None:
        if not 16 <= int(resolution) <= MAX_RESOLUTION:
            raise ValueError(f"a lightmap resolution must be 16 to {MAX_RESOLUTION} texels, got {resolution}")
        return
    if texels_per_metre is None or not texels_per_metre > 0:
        raise ValueError("give a texel density (texels per metre) above 0, or a resolution")
    need = atlas_side(meshes, texels_per_metre)
    if need > MAX_RESOLUTION:
        raise ValueError(f"{texels_per_metre:g} texels per metre needs an atlas of about {need:.0f} x {need:.0f} "
                         f"texels, above the {MAX_RESOLUTION} limit: lower the density or bake one image per object")


def unwrap(meshes: Sequence[Mesh], texels_per_metre: float | None = None, resolution: int | None = None,
           padding: int = 2, cancel: Callable[[], bool] | None = None, poll: float = 0.05) -> Unwrapped:
    """meshes: list of (vertices (V, 3), triangles (T, 3)) in world units, all packed into one
    atlas. Give texels_per_metre (the atlas grows to fit) or resolution (the density is what
    fits in resolution x resolution). xatlas runs in a child process, so the caller's threads
    keep running; cancel() returning True kills it (raises InterruptedError)."""
    check_request(meshes, texels_per_metre, resolution, padding)
    with tempfile.TemporaryDirectory(prefix="radiosity-atlas-") as tmp:
        src, dst = os.path.join(tmp, "in.npz"), os.path.join(tmp, "out.npz")
        arrays = {f"v{k}": np.asarray(v, np.float32) for k, (v, _) in enumerate(meshes)}
        arrays.update({f"t{k}": np.asarray(t, np.int64) for k, (_, t) in enumerate(meshes)})
        np.savez(src, n=len(meshes), tpm=float(texels_per_metre or 0), res=int(resolution or 0),
                 pad=int(padding), **arrays)
        # a child killed by a signal (xatlas's race, module docstring) is run again
        for _ in range(CRASH_TRIES):
            returncode, err = _run_child(src, dst, cancel, poll)
            if returncode >= 0 or os.path.exists(dst):
                break
        if not os.path.exists(dst):
            last = err.splitlines()[-1] if err else f"exit code {returncode}"
            raise ValueError(last.split(": ", 1)[-1] if last.startswith("ValueError") else f"xatlas failed: {last}")
        with np.load(dst) as out:
            n = len(meshes)
            return Unwrapped([out[f"uv{k}"] for k in range(n)], [out[f"chart{k}"] for k in range(n)],
                             int(out["w"]), int(out["h"]), float(out["tpu"]))


def _unwrap_here(meshes, texels_per_metre, resolution, padding):
    """The unwrap in this process: (Unwrapped, the xatlas.Atlas, which the caller must keep
    alive: destroying it can hang)."""
    import xatlas
    res = int(resolution or 0)
    atlas = xatlas.Atlas()
    for v, t in meshes:
        atlas.add_mesh(np.ascontiguousarray(v, np.float32), np.ascontiguousarray(t, np.uint32))

    def pack(tpu, size):
        # xatlas recomputes the charts on each call: one atlas serves every attempt
        opts = xatlas.PackOptions()
        opts.padding = int(padding)
        opts.bilinear = True
        opts.rotate_charts = True
        opts.texels_per_unit = float(tpu)
        opts.resolution = int(size)
        atlas.generate(pack_options=opts)

    if res:
        # xatlas's own estimate of the density for this size can overflow it: shrink to fit
        pack(0.0, res)
        tpu = atlas.texels_per_unit * min(1.0, 0.98 * res / max(atlas.width, atlas.height))
    else:
        tpu = float(texels_per_metre)
    for _ in range(20):
        pack(tpu, res)
        if atlas.atlas_count <= 1 and (not res or max(atlas.width, atlas.height) <= res):
            break
        tpu *= 0.95  # the charts spill into a second page: pack a little smaller
    else:
        raise ValueError("xatlas could not pack the charts into one atlas")
    if max(atlas.width, atlas.height) > MAX_RESOLUTION:
        raise ValueError(f"the packed atlas is {atlas.width} x {atlas.height} texels, above the "
                         f"{MAX_RESOLUTION} limit: lower the texel density")
    width, height = (res, res) if res else (atlas.width, atlas.height)
    scale = np.array([atlas.width / width, atlas.height / height])
    uvs, charts = [], []
    first_chart = 0
    for k in range(len(meshes)):
        vmap, idx, uv = atlas.get_mesh(k)
        uvs.append(uv.astype(np.float64)[idx.astype(np.int64)] * scale)
        chart = np.full(len(idx), -1, np.int64)
        count = atlas.get_mesh_chart_count(k)
        for c in range(count):
            chart[np.asarray(atlas.get_mesh_chart(k, c).faces, np.int64)] = first_chart + c
        first_chart += count
        charts.append(chart)
    return Unwrapped(uvs, charts, width, height, atlas.texels_per_unit), atlas


CRASH_TRIES = 3


def _run_child(src, dst, cancel, poll):
    """One unwrap in a child process: (its exit code, its stderr)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    # no console window on Windows for the child
    flags = getattr(subprocess, "CREATE_NO_WINDOW", 0)
    proc = subprocess.Popen([_python(), os.path.abspath(__file__), src, dst], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, creationflags=flags)
    try:
        while proc.poll() is None:
            if cancel is not None and cancel():
                proc.kill()
                proc.wait()
                raise InterruptedError("unwrap cancelled")
            time.sleep(poll)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        err = proc.stderr.read().decode(errors="replace").strip()
        proc.stderr.close()
    return proc.returncode, err


def _python():
    """The interpreter to run the child: Blender's sys.executable is its bundled Python."""
    exe = sys.executable
    if exe and os.path.basename(exe).lower().startswith("python"):
        return exe
    # inside a Blender binary sys.executable can be Blender itself: find its Python beside it
    import glob
    found = sorted(glob.glob(os.path.join(sys.prefix, "bin", "python3*")))
    return found[0] if found else exe


def _main(src, dst):
    with np.load(src) as d:
        n = int(d["n"])
        meshes = [(d[f"v{k}"], d[f"t{k}"]) for k in range(n)]
        tpm, res, pad = float(d["tpm"]), int(d["res"]), int(d["pad"])
    u, atlas = _unwrap_here(meshes, tpm or None, res or None, pad)
    out = {f"uv{k}": u.uv[k] for k in range(n)}
    out.update({f"chart{k}": u.chart[k] for k in range(n)})
    np.savez(dst + ".tmp.npz", w=u.width, h=u.height, tpu=u.texels_per_metre, **out)
    os.replace(dst + ".tmp.npz", dst)
    return atlas


if __name__ == "__main__":
    try:
        kept = _main(sys.argv[1], sys.argv[2])
    except Exception as exc:  # the parent reads the last line of stderr
        print(f"{type(exc).__name__}: {exc}", file=sys.stderr)
        sys.stderr.flush()
        os._exit(1)
    # leave without destroying the atlas (its destructor can hang) or any other teardown
    sys.stdout.flush()
    os._exit(0)
