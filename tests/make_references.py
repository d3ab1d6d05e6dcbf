"""Rebuild the converged Cycles references under tests/data (slow: about 10 minutes).

    .venv/bin/python tests/make_references.py [--samples 2048]

cornell_patches.npz: the Cornell box (sample_blends/cornell_box.obj, metres, GUIDE albedos)
split with core's own patch split at 0.06 m; for each patch its corners and the mean of
Cycles' COMBINED bake over the texels inside it (Cycles 5.0.1, settings in cycles_reference).
"""
import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [os.path.dirname(HERE), HERE]

import core  # noqa: E402
from core.patches import Patches  # noqa: E402
from sample_blends.scenes import cornell_box  # noqa: E402
from cycles_reference import patch_reference, vertex_bake  # noqa: E402

CORNELL_PATCH_SIZE = 0.06


def cornell(samples, out):
    v, t, a, e, _, _ = cornell_box()
    scene = core.Scene(v, t, a, e)
    patches = Patches(scene, CORNELL_PATCH_SIZE)
    t0 = time.time()
    ref = patch_reference(patches.corners, a[patches.tri], e[patches.tri], samples=samples)
    np.savez_compressed(out, corners=patches.corners, radiance=ref, samples=samples,
                        seconds=time.time() - t0, patch_size=CORNELL_PATCH_SIZE)


def save_existing(npy, samples, seconds, out):
    """Store a reference computed earlier by patch_reference (same patch split)."""
    v, t, a, e, _, _ = cornell_box()
    patches = Patches(core.Scene(v, t, a, e), CORNELL_PATCH_SIZE)
    np.savez_compressed(out, corners=patches.corners, radiance=np.load(npy), samples=samples,
                        seconds=seconds, patch_size=CORNELL_PATCH_SIZE)


def vertex_reference(name, samples):
    """tests/data/<name>_vertex.npz: Cycles COMBINED and DIFFUSE (light only) bakes to colour
    attributes of sample_blends/<name>.blend, per object and loop."""
    blend = os.path.join(os.path.dirname(HERE), "sample_blends", f"{name}.blend")
    t0 = time.time()
    combined = vertex_bake(blend, samples, "COMBINED")
    diffuse = vertex_bake(blend, samples, "DIFFUSE")
    arrays = {f"combined/{k}": v for k, v in combined.items()}
    arrays.update({f"diffuse/{k}": v for k, v in diffuse.items()})
    np.savez_compressed(os.path.join(HERE, "data", f"{name}_vertex.npz"), samples=samples,
                        seconds=time.time() - t0, **arrays)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--vertex", nargs="*", help="sample scenes to make vertex references for")
    ap.add_argument("--samples", type=int, default=2048)
    ap.add_argument("--from-npy", help="store an already computed patch_reference array")
    ap.add_argument("--seconds", type=float, default=0.0)
    args = ap.parse_args()
    out = os.path.join(HERE, "data", "cornell_patches.npz")
    if args.vertex is not None:
        for name in args.vertex or ["cornell_box"]:
            vertex_reference(name, args.samples)
            print("wrote vertex reference for", name)
    elif args.from_npy:
        save_existing(args.from_npy, args.samples, args.seconds, out)
        print("wrote", out)
    else:
        cornell(args.samples, out)
        print("wrote", out)
