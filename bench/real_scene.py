"""A real scene nobody here made, baked as a user would: the CLI's default bakes, each in a
fresh process, with its wall time and peak resident memory.

    .venv/bin/python -m bench.real_scene --obj sponza.obj
    .venv/bin/python -m bench.real_scene --blend scene.blend

Writes bench/results/real_scene.json.

--obj builds a .blend from a Wavefront OBJ (Blender's importer, y up): one grey stone
material (albedo 0.6, 0.55, 0.5), a sun from 30 degrees off the zenith and a blue sky. The
Sponza atrium (Marko Dabrovic's, 66,454 triangles, 35 m long) is the scene this was made
for; the model is not in the repository (no licence stated with the copy used).

Bakes: colour attributes at draft and medium; the lightmap at its default (automatic
density, medium) and at 2048 x 2048. "warnings" counts the Python warnings (a NumPy
RuntimeWarning, say) the CLI printed: none should reach a user.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VPY = sys.executable

BAKES = (
    ("colour attributes, draft", ["--quality", "draft"]),
    ("colour attributes, medium", ["--quality", "medium"]),
    ("lightmap, default (automatic size)", ["--target", "lightmap"]),
    ("lightmap, 2048 x 2048", ["--target", "lightmap", "--resolution", "2048"]),
)

BUILD = """
import bpy, math, sys
bpy.ops.wm.read_homefile(use_empty=True)
bpy.ops.wm.obj_import(filepath=sys.argv[-2])
scene = bpy.context.scene
mat = bpy.data.materials.new("stone")
mat.use_nodes = True
mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (0.6, 0.55, 0.5, 1)
for ob in scene.objects:
    if ob.type == "MESH":
        ob.data.materials.clear()
        ob.data.materials.append(mat)
sun = bpy.data.lights.new("Sun", "SUN")
sun.energy, sun.angle = 4.0, math.radians(2)
so = bpy.data.objects.new("Sun", sun)
so.rotation_euler = (math.radians(30), math.radians(15), math.radians(40))
scene.collection.objects.link(so)
world = bpy.data.worlds.new("World")
world.use_nodes = True
world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.3, 0.4, 0.6, 1)
scene.world = world
bpy.ops.wm.save_as_mainfile(filepath=sys.argv[-1])
"""


def build_blend(obj, out):
    subprocess.run([VPY, "-c", BUILD, obj, out], check=True, capture_output=True)


def run_bake(blend, extra, tmp):
    """One CLI bake in a child whose peak memory is its own (ru_maxrss of that child)."""
    out = os.path.join(tmp, "out.blend")
    code = ("import resource, subprocess, sys, json\n"
            "p = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
            "r = resource.getrusage(resource.RUSAGE_CHILDREN)\n"
            "out = (p.stdout + p.stderr).replace(chr(13), chr(10)).strip().splitlines()\n"
            "print(json.dumps(dict(rc=p.returncode, peak=r.ru_maxrss * 1024, tail=out[-3:],"
            " warnings=[ln for ln in out if 'Warning:' in ln])))\n")
    cli = [os.path.join(os.path.dirname(VPY), "radiosity"), "bake", blend, "-o", out] + extra
    t0 = time.perf_counter()
    p = subprocess.run([VPY, "-c", code] + cli, capture_output=True, text=True, check=True)
    seconds = time.perf_counter() - t0
    res = json.loads(p.stdout.strip().splitlines()[-1])
    res["seconds"] = seconds
    return res


def main():
    ap = argparse.ArgumentParser()
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--obj", help="a Wavefront OBJ to build the scene from")
    src.add_argument("--blend", help="a .blend to bake as it is")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        blend = args.blend
        if args.obj:
            blend = os.path.join(tmp, "scene.blend")
            build_blend(os.path.abspath(args.obj), blend)
        print("| bake | seconds | peak MiB | warnings | result |")
        print("|---|---:|---:|---:|---|")
        for label, extra in BAKES:
            r = run_bake(blend, extra, tmp)
            said = next((ln for ln in reversed(r["tail"]) if "baked" in ln or "refuse" in ln.lower()), r["tail"][-1])
            rows.append(dict(bake=label, seconds=r["seconds"], peak_bytes=r["peak"], rc=r["rc"], said=said,
                             warnings=r["warnings"]))
            print(f"| {label} | {r['seconds']:.1f} | {r['peak'] / 2**20:.0f} | {len(r['warnings'])} | {said} |",
                  flush=True)
    from bench.save import save_json
    save_json("real_scene", dict(source=os.path.basename(args.obj or args.blend), bakes=rows))


if __name__ == "__main__":
    main()
