"""How the bake scales with threads on this machine: a whole bake (colour attributes, and a
lightmap) on 1 and on 2 threads, against raw embreex on the same thread counts, interleaved
rounds, medians. The bake's speed-up over embree's own says how much of the bake holds the
GIL (NumPy work between the ray batches), which is what caps scaling on more cores.

    .venv/bin/python -m bench.threads_bench [--rounds 3]
"""
import argparse
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [ROOT]

import core  # noqa: E402
from bench.core_bench import cornell_scene, raw_rate  # noqa: E402
from bench.level import level  # noqa: E402


def timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def lightmap_of(scene, threads):
    """A medium bake's lightmap of every triangle, one chart per triangle on a 256 grid."""
    r = core.bake(scene, "medium", threads=threads, target_patches=8000, rays_per_patch=128)
    T = len(scene.triangles)
    side = int(np.ceil(np.sqrt(T)))
    cell = 1.0 / side
    i, j = np.arange(T) % side, np.arange(T) // side
    uv = np.stack([np.stack([i * cell + 0.1 * cell, j * cell + 0.1 * cell], 1),
                   np.stack([i * cell + 0.9 * cell, j * cell + 0.1 * cell], 1),
                   np.stack([i * cell + 0.1 * cell, j * cell + 0.9 * cell], 1)], 1)
    core.bake_lightmap(r, np.arange(T), uv, np.arange(T), 256, 256)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    scenes = {"cornell_box": cornell_scene(), "level 10k": core.Scene(*level(10_000)[:4])}
    core.bake(scenes["cornell_box"], "draft")  # first-use costs out of the rounds
    print("| work | 1 thread s | 2 threads s | speed-up | raw embreex speed-up | share of embree's |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, scene in scenes.items():
        jobs = [(f"{name}, colour attributes at medium", lambda t, s=scene: core.bake(s, "medium", threads=t))]
        if name == "cornell_box":
            jobs.append((f"{name}, lightmap 256 x 256", lambda t, s=scene: lightmap_of(s, t)))
        for label, job in jobs:
            times = {1: [], 2: []}
            raw = {1: [], 2: []}
            for _ in range(args.rounds):
                for t in (1, 2):
                    raw[t].append(raw_rate(scene, n_rays=1_000_000, threads=t))
                    times[t].append(timed(lambda j=job, n=t: j(n)))
            t1, t2 = np.median(times[1]), np.median(times[2])
            r1, r2 = np.median(raw[1]), np.median(raw[2])
            up, raw_up = t1 / t2, r2 / r1
            share = (up - 1) / max(raw_up - 1, 1e-9)
            print(f"| {label} | {t1:.2f} | {t2:.2f} | {up:.2f} | {raw_up:.2f} | {share:.2f} |", flush=True)


if __name__ == "__main__":
    main()
