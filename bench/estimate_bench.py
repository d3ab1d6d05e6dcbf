"""The bake's estimate (core.estimate, what `radiosity bake --dry-run` prints) against the
bake itself: predicted and measured rays and seconds on the sample scenes and the first
levels of the scaling series, with their ratios.

    .venv/bin/python -m bench.estimate_bench [--quality medium]
"""
import argparse
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [ROOT]

import core  # noqa: E402
from bench.level import level  # noqa: E402


def sample_scene(name):
    """(the extension's own core module, the sample's core.Scene as the extension reads it)."""
    sys.path[:0] = [os.path.join(ROOT, "addon")]
    import standalone

    from bench.refine_bench import read_scene
    scene = read_scene(name)  # loads the extension
    return sys.modules[standalone.MODULE + ".core"], scene


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quality", default="medium")
    args = ap.parse_args()
    rows = [(n, lambda n=n: sample_scene(n)) for n in ("cornell_box", "lamp_room", "window_room")]
    rows += [(f"level {t // 1000}k", lambda t=t: (core, core.Scene(*level(t)[:4]))) for t in (10_000, 100_000)]
    print("| scene | predicted rays | rays | ratio | predicted s | measured s | ratio |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, make in rows:
        mod, scene = make()
        e = mod.estimate(scene, args.quality)
        t0 = time.perf_counter()
        r = mod.bake(scene, args.quality)
        seconds = time.perf_counter() - t0
        rays = r.stats["rays"]
        print(f"| {name} | {e['rays']:,} | {rays:,} | {e['rays'] / rays:.2f} | {e['seconds']:.1f} | "
              f"{seconds:.1f} | {e['seconds'] / seconds:.2f} |", flush=True)


if __name__ == "__main__":
    main()
