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
from cycles_reference import patch_reference  # noqa: E402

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


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=2048)
    ap.add_argument("--from-npy", help="store an already computed patch_reference array")
    ap.add_argument("--seconds", type=float, default=0.0)
    args = ap.parse_args()
    out = os.path.join(HERE, "data", "cornell_patches.npz")
    if args.from_npy:
        save_existing(args.from_npy, args.samples, args.seconds, out)
    else:
        cornell(args.samples, out)
    print("wrote", out)
