"""Rebuild the converged Cycles references under tests/data (slow: about 10 minutes).

    .venv/bin/python tests/make_references.py [--samples 2048]
    .venv/bin/python tests/make_references.py --lightmap --samples 8192   (about 30 minutes)
    .venv/bin/python tests/make_references.py --render --samples 8192     (about 15 minutes)

cornell_patches.npz: the Cornell box (sample_blends/cornell_box.obj, metres, the albedos in
docs/ACCURACY.md) split with core's own patch split at 0.06 m; for each patch its corners
and the mean of Cycles' COMBINED bake over the texels inside it (Cycles 5.0.1, settings in
cycles_reference).
"""
import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

import core  # noqa: E402
from core.radiosity.patches import Patches  # noqa: E402
from sample_blends.scenes import cornell_box  # noqa: E402
from tests.support.cycles_reference import camera_render, extension_uvs, lightmap_bake, patch_reference, vertex_bake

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
    attributes of sample_blends/<name>.blend, per object and loop, and a second COMBINED
    bake with another seed (combined_b/), whose difference is the reference's own noise."""
    blend = os.path.join(os.path.dirname(HERE), "sample_blends", f"{name}.blend")
    t0 = time.time()
    combined = vertex_bake(blend, samples, "COMBINED")
    diffuse = vertex_bake(blend, samples, "DIFFUSE")
    arrays = {f"combined/{k}": v for k, v in combined.items()}
    arrays.update({f"diffuse/{k}": v for k, v in diffuse.items()})
    arrays.update({f"combined_b/{k}": v for k, v in vertex_bake(blend, samples, "COMBINED", seed=1).items()})
    np.savez_compressed(os.path.join(HERE, "data", f"{name}_vertex.npz"), samples=samples,
                        seconds=time.time() - t0, **arrays)


def second_seed(name):
    """Add the seed-1 COMBINED bake (combined_b/) to an existing vertex reference, at its
    own sample count."""
    path = os.path.join(HERE, "data", f"{name}_vertex.npz")
    old = dict(np.load(path))
    blend = os.path.join(os.path.dirname(HERE), "sample_blends", f"{name}.blend")
    old.update({f"combined_b/{k}": v for k, v in vertex_bake(blend, int(old["samples"]), "COMBINED", seed=1).items()})
    np.savez_compressed(path, **old)


def lightmap_file(scene):
    """The lightmap reference's file name (the Cornell box's came first)."""
    return "cornell_lightmap.npz" if scene == "cornell_box" else f"{scene}_lightmap.npz"


def lightmap_reference(samples, size=256, scene="cornell_box"):
    """tests/data/cornell_lightmap.npz (or <scene>_lightmap.npz): the extension's own xatlas UVs for a scene at
    size x size (stored per object and loop, so the test bakes onto the very same UVs), and
    two independent Cycles DIFFUSE bakes (direct + indirect, no colour) of that atlas, seeds
    0 and 1: their difference measures the reference's own noise, which the test takes out
    of the error (a converged 512^2 bake would take hours on two cores)."""
    blend = os.path.join(os.path.dirname(HERE), "sample_blends", f"{scene}.blend")
    uvs = extension_uvs(blend, size)
    t0 = time.time()
    a = lightmap_bake(blend, uvs, size, samples, seed=0)
    b = lightmap_bake(blend, uvs, size, samples, seed=1)
    np.savez_compressed(os.path.join(HERE, "data", lightmap_file(scene)), samples=samples, size=size,
                        seconds=time.time() - t0, image_a=a.astype(np.float16), image_b=b.astype(np.float16),
                        **{f"uv/{k}": v for k, v in uvs.items()})


RENDER_SIZE = (128, 128)


def render_reference(name, samples):
    """tests/data/<name>_render.npz: two independent Cycles renders (seeds 0 and 1) of a
    sample scene from its camera at RENDER_SIZE; their difference measures the reference's
    own noise."""
    blend = os.path.join(os.path.dirname(HERE), "sample_blends", f"{name}.blend")
    w, h = RENDER_SIZE
    t0 = time.time()
    a = camera_render(blend, samples, w, h, seed=0)
    b = camera_render(blend, samples, w, h, seed=1)
    np.savez_compressed(os.path.join(HERE, "data", f"{name}_render.npz"), samples=samples, width=w, height=h,
                        seconds=time.time() - t0, image_a=a, image_b=b)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--vertex", nargs="*", help="sample scenes to make vertex references for")
    ap.add_argument("--second-seed", nargs="*",
                    help="add a second-seed COMBINED bake to these scenes' vertex references")
    ap.add_argument("--samples", type=int, default=2048)
    ap.add_argument("--from-npy", help="store an already computed patch_reference array")
    ap.add_argument("--seconds", type=float, default=0.0)
    ap.add_argument("--lightmap", nargs="*",
                    help="lightmap references of these sample scenes (default: the Cornell box)")
    ap.add_argument("--render", nargs="*", help="camera renders of these sample scenes (default: both Cornell boxes)")
    args = ap.parse_args()
    out = os.path.join(HERE, "data", "cornell_patches.npz")
    if args.render is not None:
        for name in args.render or ["cornell_box", "cornell_spheres"]:
            render_reference(name, args.samples)
            print("wrote the render reference for", name)
    elif args.lightmap is not None:
        for name in args.lightmap or ["cornell_box"]:
            lightmap_reference(args.samples, scene=name)
            print("wrote the lightmap reference for", name)
    elif args.second_seed is not None:
        for name in args.second_seed:
            second_seed(name)
            print("added the second seed to the vertex reference for", name)
    elif args.vertex is not None:
        for name in args.vertex or ["cornell_box"]:
            vertex_reference(name, args.samples)
            print("wrote vertex reference for", name)
    elif args.from_npy:
        save_existing(args.from_npy, args.samples, args.seconds, out)
        print("wrote", out)
    else:
        cornell(args.samples, out)
        print("wrote", out)
