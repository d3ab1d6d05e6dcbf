"""Noise against bias in a colour-attribute bake: one sample scene baked through the
extension at several seeds, each bake's RMS error per corner against the Cycles reference,
and the error of the seeds' mean (what more rays of the same kind would leave).

    .venv/bin/python -m bench.seeds window_room high 0,1,2,3
    .venv/bin/python -m bench.seeds cornell_box medium 0,1 use_advanced=1 rays_per_patch=1536 \
        light_samples=64 tolerance=0.0001

Extra KEY=VALUE pairs set scene.radiosity properties before each bake; use_advanced=1
bakes with the panel's Rays per Patch, Light Samples and Tolerance together (set all three;
the crease corners keep the preset's multiple of the rays)."""
import argparse
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [os.path.join(ROOT, "addon"), ROOT]


def _coerce(current, text):
    """text as the type of the property's current value."""
    if isinstance(current, bool):
        return text.lower() in ("1", "true", "yes", "on")
    if isinstance(current, float):
        return float(text)
    if isinstance(current, int):
        return int(text)
    return text


def bake_seeds(name, quality, seeds, settings):
    """Per seed: (seconds of opening and baking, tests.support.agreement.baked_corners' meshes)."""
    import bpy

    from tests.support.agreement import baked_corners
    props = bpy.context.scene.radiosity
    typed = {key: _coerce(getattr(props, key), text) for key, text in settings.items()}
    runs = []
    for seed in seeds:
        t0 = time.perf_counter()
        meshes, _ = baked_corners(name, "COMBINED", "combined", quality, dict(typed, seed=seed))
        runs.append((time.perf_counter() - t0, meshes))
    return runs


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", help="a sample scene with a vertex reference: cornell_box, lamp_room, window_room, "
                                  "cornell_spheres")
    ap.add_argument("quality", choices=("draft", "medium", "high"))
    ap.add_argument("seeds", help="comma-separated seeds, e.g. 0,1,2,3")
    ap.add_argument("settings", nargs="*", help="KEY=VALUE of scene.radiosity")
    args = ap.parse_args()
    import standalone
    standalone.load_extension()
    from tests.support.agreement import relative_rms
    seeds = [int(s) for s in args.seeds.split(",")]
    settings = dict(kv.split("=", 1) for kv in args.settings)
    runs = bake_seeds(args.scene, args.quality, seeds, settings)
    names = [m[0] for m in runs[0][1]]
    ref = [m[2] for m in runs[0][1]]
    noise = [m[3] for m in runs[0][1]]
    for seed, (seconds, meshes) in zip(seeds, runs):
        rms = relative_rms(*(np.concatenate([m[i] for m in meshes]) for i in (1, 2, 3)))
        print(f"seed {seed}: {100 * rms:.2f} % RMS per corner, {seconds:.1f} s")
    mean = [np.mean([meshes[j][1] for _, meshes in runs], axis=0) for j in range(len(names))]
    print(f"mean of the {len(seeds)} bakes: "
          f"{100 * relative_rms(np.concatenate(mean), np.concatenate(ref), np.concatenate(noise)):.2f} %")
    for j, name in enumerate(names):
        print(f"  {name}: {100 * relative_rms(mean[j], ref[j], noise[j]):.2f} %")


if __name__ == "__main__":
    main()
