"""Relight against a bake, through the extension in the bpy module: the Cornell box's colour
attributes at about 10k patches and its 256 x 256 lightmap at medium, each baked, then the
lamp made brighter and a wall recoloured and relit (Relight: the re-solve, the reconstruction
and the write), next to a full bake of the changed scene. Medians of rounds.

    .venv/bin/python -m bench.relight_bench [--rounds 3]
"""
import argparse
import os
import statistics
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [ROOT, os.path.join(ROOT, "addon")]


def _change(bpy, k):
    bpy.data.materials["light"].node_tree.nodes["Emission"].inputs["Strength"].default_value *= k
    bpy.data.materials["red"].node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (
        0.2 + 0.1 * k, 0.3, 0.7, 1.0)


def run(bpy, relight, setup, rounds):
    bpy.ops.wm.open_mainfile(filepath=os.path.join(ROOT, "sample_blends", "cornell_box.blend"), load_ui=False)
    setup(bpy.context.scene.radiosity)
    bakes, relights = [], []
    for i in range(rounds):
        t0 = time.perf_counter()
        assert bpy.ops.radiosity.bake() == {"FINISHED"}
        bakes.append(time.perf_counter() - t0)
        _change(bpy, 1.5 if i % 2 == 0 else 1 / 1.5)
        t0 = time.perf_counter()
        assert bpy.ops.radiosity.relight() == {"FINISHED"}
        relights.append(time.perf_counter() - t0)
    job = relight.kept(bpy.context.scene)
    return job.result.stats["patches"], statistics.median(bakes), statistics.median(relights)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    import standalone
    standalone.load_extension()
    import bpy
    relight = sys.modules[standalone.MODULE + ".addon.relight"]

    def attributes(s):
        s.quality, s.use_advanced, s.patch_size = "medium", True, 0.036  # about 10k patches in the 0.55 m box

    def lightmap(s):
        s.quality, s.target, s.lightmap_size, s.lightmap_resolution = "medium", "LIGHTMAP", "RESOLUTION", 256

    print("| bake | patches | bake s | relight s | relight / bake |")
    print("|---|---:|---:|---:|---:|")
    for name, setup in (("colour attributes", attributes), ("lightmap 256 x 256", lightmap)):
        patches, bake, rel = run(bpy, relight, setup, args.rounds)
        print(f"| {name} | {patches:,} | {bake:.2f} | {rel:.2f} | {rel / bake:.3f} |", flush=True)


if __name__ == "__main__":
    main()
