"""Blender-side overhead: reading the scene and writing attributes, next to the core's time.

    .venv/bin/python -m bench.addon_bench
"""
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "addon"))


def main():
    import standalone
    standalone.load_extension()
    import bpy
    job_mod = sys.modules[standalone.MODULE + ".addon.job"]
    print("| scene | quality | read s | core s | write s | Blender side % |")
    print("|---|---|---:|---:|---:|---:|")
    for name in ("cornell_box",):
        for quality in ("draft", "medium", "high"):
            bpy.ops.wm.open_mainfile(filepath=os.path.join(ROOT, "sample_blends", f"{name}.blend"), load_ui=False)
            bpy.context.scene.radiosity.quality = quality
            job = job_mod.BakeJob(bpy.context, bpy.context.scene.radiosity)
            t0 = time.perf_counter()
            job.run()
            core_s = time.perf_counter() - t0
            job.finish()
            side = job.read_seconds + job.write_seconds
            print(f"| {name} | {quality} | {job.read_seconds:.3f} | {core_s:.2f} | {job.write_seconds:.3f} | "
                  f"{100 * side / (side + core_s):.1f} |", flush=True)


if __name__ == "__main__":
    main()
