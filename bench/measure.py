"""One measurement in a fresh process, so that its peak memory is its own: a bake of ours or
of Cycles on a sample scene, its wall time, peak resident memory and error against the
converged reference. Prints one JSON line. Called by bench/report.py:

    .venv/bin/python -m bench.measure ours attribute cornell_box medium
    .venv/bin/python -m bench.measure cycles lightmap cornell_box 256
"""
import json
import os
import resource
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [os.path.join(ROOT, "addon"), ROOT]

from bench.refs import reference_path  # noqa: E402
from tests.support.agreement import compared, reference_corners, relative_rms  # noqa: E402


def compared_objects(scene, ref):
    return [n for n in ref if compared(scene, n)]


def attribute_reference(scene):
    """Per object: (reference corners, their own noise), as reference_corners gives them."""
    ref = np.load(reference_path(f"{scene}_vertex.npz"))
    return {k[len("combined/"):]: reference_corners(ref, "combined", k[len("combined/"):])
            for k in ref.files if k.startswith("combined/")}


def stack(per_object, names, part=None):
    """The named objects' values, one after another; part: which of a tuple's items."""
    return np.concatenate([per_object[n] if part is None else per_object[n][part] for n in names])


def ours_attribute(scene, quality):
    import standalone
    standalone.load_extension()
    import bpy

    from bench.timing import timed_bake
    from tests.support.agreement import loop_colours
    job_mod = sys.modules[standalone.MODULE + ".addon.job"]
    seconds, job = timed_bake(bpy, job_mod, os.path.join(ROOT, "sample_blends", f"{scene}.blend"),
                              quality=quality, content="COMBINED")
    ref = attribute_reference(scene)
    names = compared_objects(scene, ref)
    ours = stack({n: loop_colours(bpy.data.objects[n]) for n in names}, names)
    st = job.result.stats
    return dict(seconds=seconds, error=relative_rms(ours, stack(ref, names, 0), stack(ref, names, 1)), rays=st["rays"],
                transport_seconds=st["transport_seconds"], transport_rays_per_second=st["rays_per_second"])


def cycles_attribute(scene, samples):
    from tests.support.cycles_reference import vertex_bake
    t0 = time.perf_counter()
    # seed 7: the reference is seed 0, whose first samples these would otherwise be
    got = vertex_bake(os.path.join(ROOT, "sample_blends", f"{scene}.blend"), samples, seed=7)
    seconds = time.perf_counter() - t0
    ref = attribute_reference(scene)
    names = compared_objects(scene, ref)
    return dict(seconds=seconds, error=relative_rms(stack(got, names), stack(ref, names, 0), stack(ref, names, 1)))


def _lightmap_ref(scene):
    return np.load(reference_path("cornell_lightmap.npz" if scene == "cornell_box" else f"{scene}_lightmap.npz"))


def ours_lightmap(scene, quality):
    import standalone
    standalone.load_extension()
    from tests.support.agreement import lightmap_agreement
    lm_mod = sys.modules[standalone.MODULE + ".core.lightmap.gather"]
    stats = {}
    orig = lm_mod.bake_lightmap

    def spy(*a, **k):
        out = orig(*a, **k)
        stats.update(out.stats)
        return out

    sys.modules[standalone.MODULE + ".core"].bake_lightmap = spy
    t0 = time.perf_counter()
    res = lightmap_agreement(quality, scene)
    seconds = time.perf_counter() - t0
    return dict(seconds=seconds, error=res["rms"], gather_rays=stats.get("rays"),
                lightmap_seconds=stats.get("seconds"),
                gather_rays_per_second=stats.get("rays", 0) / max(stats.get("seconds", 1e-9), 1e-9))


def cycles_lightmap(scene, samples):
    from tests.support.agreement import lightmap_rms
    from tests.support.cycles_reference import lightmap_bake
    ref = _lightmap_ref(scene)
    uvs = {k[3:]: ref[k] for k in ref.files if k.startswith("uv/")}
    t0 = time.perf_counter()
    px = lightmap_bake(os.path.join(ROOT, "sample_blends", f"{scene}.blend"), uvs, int(ref["size"]), samples,
                       seed=7)
    seconds = time.perf_counter() - t0
    return dict(seconds=seconds, error=lightmap_rms(ref, px[..., :3].astype(np.float64))["rms"])


def picture(scene, path):
    """The Cornell box as the user sees it: our medium bake previewed (colour attribute,
    16 samples), and a Cycles render from the same camera given the same wall time."""
    import standalone
    standalone.load_extension()
    import bpy

    from bench.preview_bench import engine_render
    from tests.support.cycles_reference import camera_render
    ref = np.load(reference_path(f"{scene}_render.npz"))
    w, h = int(ref["width"]), int(ref["height"])
    blend = os.path.join(ROOT, "sample_blends", f"{scene}.blend")
    bpy.ops.wm.open_mainfile(filepath=blend, load_ui=False)
    t0 = time.perf_counter()
    bpy.ops.radiosity.bake()
    bake_s = time.perf_counter() - t0
    render_s, ours = engine_render(bpy, bpy.context.scene, w, h, 16)
    seconds = bake_s + render_s
    t0 = time.perf_counter()
    camera_render(blend, 16, w, h, seed=3)
    per16 = time.perf_counter() - t0
    samples = max(1, int(16 * seconds / per16))
    for attempt in range(2):  # Cycles' time is not quite proportional to its samples: aim again once
        t0 = time.perf_counter()
        cyc = camera_render(blend, samples, w, h, seed=3)
        cyc_s = time.perf_counter() - t0
        better = max(1, int(samples * seconds / cyc_s))
        if abs(better - samples) <= 0.1 * samples:
            break
        if attempt == 0:
            samples = better
    reference = 0.5 * (ref["image_a"].astype(np.float64) + ref["image_b"].astype(np.float64))
    np.savez_compressed(path, ours=ours, cycles=cyc, reference=reference)
    return dict(seconds=seconds, cycles_seconds=cyc_s, cycles_samples=samples)


JOBS = {("ours", "attribute"): ours_attribute, ("cycles", "attribute"): cycles_attribute,
        ("ours", "lightmap"): ours_lightmap, ("cycles", "lightmap"): cycles_lightmap}


def main(argv):
    who, kind, scene, setting = argv
    setting = int(setting) if who == "cycles" else setting
    out = picture(scene, setting) if who == "picture" else JOBS[(who, kind)](scene, setting)
    out["peak_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print("RESULT " + json.dumps(out), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
