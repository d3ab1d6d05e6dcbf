"""Baking on a Dask cluster on this machine against local threads, and what more workers
would give.

Measured: the Cornell box at medium and the procedural level (bench/level.py) at about 10k
and 100k triangles at draft, each baked with two threads in this process, then on local
clusters of 1 and 2 worker processes (one thread each); the same result each time (checked).
Per cluster bake: its wall time, the cluster's compute seconds (Dask's task stream), the
bytes scattered to each worker, the bytes of results brought back, the form-factor entries
left on the workers, and the solve's products (count, seconds, bytes each way).

On paper: from the 100k level's figures scaled to the 1M level (the report's scaling row:
its rays and the tracing rate there) and to a 10M one (ten times the rays, at the 1M
rate), the time W workers would take over a network of BANDWIDTH bytes a second:

    T(W) = caller + compute / W + (scatter x W + results + iterations x x_bytes x (W + 2)) / BANDWIDTH
           + tasks x TASK_OVERHEAD

and the W past which it stops shrinking: sqrt(compute x BANDWIDTH / (scatter + iterations x x_bytes)).

    .venv/bin/python -m bench.cluster_bench [--quick]
"""
import argparse
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import core  # noqa: E402
from bench.level import level  # noqa: E402
from core.cluster import Cluster  # noqa: E402

BANDWIDTH = 1.1e9      # bytes/s: 10 Gb Ethernet
TASK_OVERHEAD = 1e-3   # seconds of the scheduler per task (Dask's own figure: about 1 ms)
# the report's 1M row (bench/report.md, scaling series, draft): rays and the rate they are cast at
LEVEL_1M = dict(triangles=980_480, patches=1_734_437, rays=622_569_374, rays_per_second_2_threads=1.55e6)


def scenes(quick):
    from sample_blends.scenes import cornell_box
    v, t, a, e, _, _ = cornell_box()
    yield "Cornell box, medium", core.Scene(v, t, a, e), "medium"
    for n in ((10_000,) if quick else (10_000, 100_000)):
        v, t, a, e, _ = level(n)
        yield f"level {len(t):,} triangles, draft", core.Scene(v, t, a, e), "draft"


def timed(scene, quality, cluster=None):
    t0 = time.perf_counter()
    if cluster is None:
        return core.bake(scene, quality, seed=1, threads=2), time.perf_counter() - t0, None
    cluster.runs.clear()
    cluster.products.clear()
    from distributed import get_task_stream
    with cluster.active(), get_task_stream(client=cluster.client) as ts:
        result = core.bake(scene, quality, seed=1)
    wall = time.perf_counter() - t0
    compute = sum(s["stop"] - s["start"] for task in ts.data for s in task["startstops"] if s["action"] == "compute")
    return result, wall, dict(compute=compute, runs=list(cluster.runs), products=list(cluster.products),
                              tasks=len(ts.data))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    clusters = {n: Cluster(f"local:{n}") for n in (1, 2)}
    rows, big = [], None
    try:
        print("| scene | run | wall s | vs threads | compute s | tasks | scattered MiB per worker | results MiB | "
              "F entries kept | products | product s |")
        print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for name, scene, quality in scenes(args.quick):
            local, t_local, _ = timed(scene, quality)
            print(f"| {name} | 2 threads | {t_local:.2f} | 1.00 | | | | | | | |", flush=True)
            for n, cluster in clusters.items():
                remote, wall, info = timed(scene, quality, cluster)
                err = np.abs(remote.corner_radiance - local.corner_radiance).max() / np.abs(local.corner_radiance).max()
                assert err <= 1e-6, err
                runs, products = info["runs"], info["products"]
                scattered = sum(r["shared_bytes"] + r["work_bytes"] for r in runs)
                back = sum(r["result_bytes"] for r in runs) + sum(p["back_bytes"] for p in products)
                kept = sum(r.get("kept_entries", 0) for r in runs)
                print(f"| {name} | {n} worker process{'es' if n > 1 else ''} | {wall:.2f} | {t_local / wall:.2f} | "
                      f"{info['compute']:.2f} | {info['tasks']} | {scattered / 2**20:.1f} | {back / 2**20:.1f} | "
                      f"{kept:,} | {len(products)} | {sum(p['seconds'] for p in products):.2f} |", flush=True)
                rows.append((name, n, wall, info))
                if n == 2:
                    big = (scene, remote, wall, info)
    finally:
        for c in clusters.values():
            c.close()
    project(*big)


def project(scene, result, wall, info):
    """The model above, from the largest scene's 2-worker bake."""
    runs, products = info["runs"], info["products"]
    rays = result.stats["rays"]
    in_runs = sum(r["seconds"] for r in runs) + sum(p["seconds"] for p in products)
    caller = max(wall - in_runs, 0.0)  # the caller's own work: patches, merges, solve steps, reconstruct
    scatter = sum(r["shared_bytes"] + r["work_bytes"] for r in runs)
    results = sum(r["result_bytes"] for r in runs)
    iterations = max(len(products), 1)
    tasks = info["tasks"]
    S = 2 * result.stats["patches"]
    print(f"\nmeasured on the largest scene ({len(scene.triangles):,} triangles, {result.stats['patches']:,} patches, "
          f"{rays:,} rays): caller {caller:.1f} s, compute {info['compute']:.1f} s on the workers, "
          f"scattered {scatter / 2**20:.0f} MiB per worker, results {results / 2**20:.0f} MiB, "
          f"{iterations} products of F, {tasks} tasks")
    print("\n| level | workers | T s | compute / W | network s | caller s | stops shrinking at W |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    per_ray_caller = caller / rays
    size = LEVEL_1M["triangles"] / len(scene.triangles)
    for label, k_rays, k_size in (("1M triangles", LEVEL_1M["rays"] / rays, size),
                                  ("10M triangles", 10 * LEVEL_1M["rays"] / rays, 10 * size)):
        R = rays * k_rays
        compute = R / (LEVEL_1M["rays_per_second_2_threads"] / 2)  # one worker thread at the 1M level's rate
        sc, res = scatter * k_size, results * k_rays
        x_bytes = 12 * S * k_size
        c = per_ray_caller * R
        n_tasks = tasks * k_rays
        w_star = np.sqrt(compute * BANDWIDTH / (sc + iterations * x_bytes))
        for W in (8, 32, 128):
            net = (sc * W + res + iterations * x_bytes * (W + 2)) / BANDWIDTH
            T = c + compute / W + net + n_tasks * TASK_OVERHEAD
            print(f"| {label} | {W} | {T:.0f} | {compute / W:.0f} | {net:.0f} | {c:.0f} | {w_star:.0f} |", flush=True)


if __name__ == "__main__":
    main()
