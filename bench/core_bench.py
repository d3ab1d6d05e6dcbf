"""Core benchmark: raw embreex ray rate against the bake's end-to-end rate, the Cornell box
at "medium", and time and peak memory as the patch count grows.

    make bench            (or: .venv/bin/python -m bench.core_bench [--quick])

Prints tables and writes bench/results/core.json. Ratios are against the raw rate measured
in the same run, on the same scene, so they hold across machines.
"""
import argparse
import concurrent.futures as cf
import os
import platform
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import core  # noqa: E402
from core.rays import RayCaster  # noqa: E402
from bench.save import save_json  # noqa: E402
from sample_blends.scenes import cornell_box  # noqa: E402


def cornell_scene():
    v, t, a, e, _, _ = cornell_box()
    return core.Scene(v, t, a, e)


def raw_rate(scene, n_rays=2_000_000, threads=2, batch=1 << 17):
    """Incoherent rays from random points inside the box in random directions, traced by
    embreex alone on `threads` threads (the rays are made before the clock starts)."""
    caster = RayCaster(scene)
    rng = np.random.default_rng(0)
    lo, hi = scene.vertices.min(0), scene.vertices.max(0)
    o = (lo + (hi - lo) * rng.random((n_rays, 3))).astype(np.float32)
    d = rng.normal(size=(n_rays, 3))
    d = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
    chunks = [(o[i:i + batch], d[i:i + batch]) for i in range(0, n_rays, batch)]
    embree = caster._embree
    t0 = time.perf_counter()
    with cf.ThreadPoolExecutor(threads) as pool:
        list(pool.map(lambda c: embree.run(c[0], c[1], output=1), chunks))
    return n_rays / (time.perf_counter() - t0)


def bake_row(scene, **kw):
    r = core.bake(scene, "medium", **kw)
    s = r.stats
    return dict(patches=s["patches"], rays=s["rays"], seconds=s["seconds"],
                transport_seconds=s["transport_seconds"], solve_seconds=s["solve_seconds"],
                iterations=s["iterations"], rays_per_second=s["rays_per_second"],
                peak_bytes=s["peak_bytes"])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="skip the 100k-patch row")
    args = ap.parse_args()
    scene = cornell_scene()
    out = dict(machine=dict(cpus=os.cpu_count(), python=platform.python_version(),
                            processor=platform.processor() or platform.machine()))
    raw2 = raw_rate(scene, threads=2)
    raw1 = raw_rate(scene, threads=1)
    med = bake_row(scene)
    out["raw_rays_per_second"] = {"1 thread": raw1, "2 threads": raw2}
    out["cornell_medium"] = med
    print(f"raw embreex, Cornell box: {raw1 / 1e6:.2f} M rays/s on 1 thread, {raw2 / 1e6:.2f} on 2")
    print(f"core end to end (rays in stats / transport wall time): {med['rays_per_second'] / 1e6:.2f} M rays/s"
          f" = {100 * med['rays_per_second'] / raw2:.0f} % of the raw 2-thread rate")
    print(f"Cornell box at medium: {med['seconds']:.2f} s whole bake, {med['patches']} patches")
    print()
    print("| patches | rays | bake s | transport s | solve s | iterations | M rays/s | peak MiB |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    rows = []
    targets = [1_000, 10_000] + ([] if args.quick else [100_000])
    for target in targets:
        row = bake_row(scene, target_patches=target)
        rows.append(row)
        print(f"| {row['patches']} | {row['rays']:,} | {row['seconds']:.2f} | {row['transport_seconds']:.2f} | "
              f"{row['solve_seconds']:.2f} | {row['iterations']} | {row['rays_per_second'] / 1e6:.2f} | "
              f"{row['peak_bytes'] / 2**20:.0f} |", flush=True)
    out["scaling"] = rows
    print(f"\nwrote {save_json('core', out)}")


if __name__ == "__main__":
    main()
