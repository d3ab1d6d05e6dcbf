"""Light probes against the bake they come from, in the core: the Cornell box and the lamp
room at medium, baked, then 64, 512 and 4096 probes over the room's box; the probes'
seconds and rays next to the bake's, and the spread of one probe's light between two seeds
(its noise). Medians of rounds.

    .venv/bin/python -m bench.probes_bench [--rounds 3]
"""
import argparse
import os
import statistics
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [ROOT, os.path.join(ROOT, "addon")]

import standalone  # noqa: E402

standalone.load_extension()
# the extension's own copy of the core: the scenes it reads are that copy's
core = sys.modules[standalone.MODULE + ".core"]
grid = sys.modules[standalone.MODULE + ".core.probes.grid"]
sh = sys.modules[standalone.MODULE + ".core.probes.sh"]


def scenes():
    """The sample blends as the extension reads them (core.Scene)."""
    import bpy
    job_mod = sys.modules[standalone.MODULE + ".addon.job"]
    for name in ("cornell_box", "lamp_room"):
        bpy.ops.wm.open_mainfile(filepath=os.path.join(ROOT, "sample_blends", f"{name}.blend"), load_ui=False)
        yield name, job_mod.BakeJob(bpy.context, bpy.context.scene.radiosity).scene


def noise(result, lo, hi):
    """RMS difference of the irradiance over six axis normals between two seeds, over its mean."""
    x = grid.box_points(lo, hi, (4, 4, 4))
    a, b = (core.bake_probes(result, x, seed=k) for k in (1, 2))
    n = np.repeat(np.eye(3), 2, 0) * np.tile([1, -1], 3)[:, None]
    ea = np.stack([sh.irradiance(c, n) for c in a.sh])
    eb = np.stack([sh.irradiance(c, n) for c in b.sh])
    return float(np.sqrt(np.mean((ea - eb) ** 2) / 2) / np.mean(ea))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    print("| scene | bake s | probes | probe s | probes / bake | rays per probe | probes per s | noise |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for name, scene in scenes():
        t0 = time.perf_counter()
        result = core.bake(scene, "medium")
        bake = time.perf_counter() - t0
        lo, hi = scene.vertices.min(0), scene.vertices.max(0)
        pad = 0.1 * (hi - lo)
        lo, hi = lo + pad, hi - pad
        spread = noise(result, lo, hi)
        for side in (4, 8, 16):
            x = grid.box_points(lo, hi, (side, side, side))
            times = []
            for _ in range(args.rounds):
                t0 = time.perf_counter()
                p = core.bake_probes(result, x)
                times.append(time.perf_counter() - t0)
            s = statistics.median(times)
            print(f"| {name} | {bake:.2f} | {len(x):,} | {s:.2f} | {s / bake:.2f} | "
                  f"{p.stats['rays'] / len(x):,.0f} | {len(x) / s:,.0f} | {spread:.4f} |", flush=True)


if __name__ == "__main__":
    main()
