"""Build the sample .blend files from documented data (run with the bpy module):

    .venv/bin/python sample_blends/make_samples.py

cornell_box.blend: the measured Cornell box (cornell_box.obj, Cornell Program of Computer
Graphics), millimetres -> metres, rotated from the OBJ's y-up to Blender's z-up, each wall
and block face a grid of quads so colour attributes have vertices to hold the light; the block
footprints on the floor (hidden under the blocks) are left out. Albedos and the lamp's
radiance are the GUIDE's; materials are Principled BSDFs with no specular, the lamp an
emission shader. The world is black. Camera as published (35 mm lens on a 25 mm film).
"""
import math
import os
import sys

import bpy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
from core.meshio import read_obj  # noqa: E402
from sample_blends.scenes import CORNELL_ALBEDO, CORNELL_LIGHT_RADIANCE, CORNELL_OBJ  # noqa: E402

GRID = 8


def obj_to_blender(p):
    p = np.asarray(p, float) * 0.001
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], -1)  # +90 degrees about X


def principled(name, colour):
    m = bpy.data.materials.new(name)
    m.use_nodes = True
    b = m.node_tree.nodes["Principled BSDF"]
    b.inputs["Base Color"].default_value = (*colour, 1.0)
    b.inputs["Roughness"].default_value = 1.0
    b.inputs["Specular IOR Level"].default_value = 0.0
    m.diffuse_color = (*colour, 1.0)
    return m


def emitter(name, radiance):
    m = bpy.data.materials.new(name)
    m.use_nodes = True
    nt = m.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    em = nt.nodes.new("ShaderNodeEmission")
    strength = max(radiance)
    em.inputs["Color"].default_value = (*[c / strength for c in radiance], 1.0)
    em.inputs["Strength"].default_value = strength
    nt.links.new(em.outputs[0], out.inputs["Surface"])
    return m


def grid_quads(corners, n):
    """Bilinear n x n grid over a quad (4, 3): (vertices, faces) keeping the quad's winding."""
    a, b, c, d = corners
    s, t = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1), indexing="ij")
    s, t = s[..., None], t[..., None]
    v = (1 - s) * (1 - t) * a + s * (1 - t) * b + s * t * c + (1 - s) * t * d
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    faces = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    return v.reshape(-1, 3), faces


def cornell(path):
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    v, t, objects, materials = read_obj(CORNELL_OBJ)
    # rebuild the OBJ's quads (each was fanned into two triangles)
    quads = {}
    for k in range(0, len(t), 2):
        quad = [t[k][0], t[k][1], t[k][2], t[k + 1][2]]
        quads.setdefault(objects[k], []).append((quad, materials[k]))
    mats = {name: principled(name, col) for name, col in CORNELL_ALBEDO.items() if name != "light"}
    mats["light"] = emitter("light", CORNELL_LIGHT_RADIANCE)
    for name, faces in quads.items():
        verts, polys, mat_of = [], [], []
        for i, (quad, mname) in enumerate(faces):
            if name == "floor" and i > 0:
                continue  # the block footprints
            n = 1 if name == "light" else GRID if name not in ("short_block", "tall_block") else GRID // 2
            gv, gf = grid_quads(obj_to_blender(v[quad]), n)
            polys += (gf + sum(len(x) for x in verts)).tolist()
            verts.append(gv)
            mat_of.append(mname)
        mesh = bpy.data.meshes.new(name)
        mesh.from_pydata(np.concatenate(verts).tolist(), [], polys)
        mesh.materials.append(mats[mat_of[0]])
        mesh.validate()
        ob = bpy.data.objects.new(name, mesh)
        scene.collection.objects.link(ob)
    world = bpy.data.worlds.new("Black")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0, 0, 0, 1)
    scene.world = world
    cam = bpy.data.cameras.new("Camera")
    cam.lens, cam.sensor_width, cam.sensor_fit = 35.0, 25.0, "HORIZONTAL"
    cam_ob = bpy.data.objects.new("Camera", cam)
    cam_ob.location = obj_to_blender([278.0, 273.0, -800.0])
    cam_ob.rotation_euler = (math.pi / 2, 0.0, math.pi)  # looking along -Y, into the box
    scene.collection.objects.link(cam_ob)
    scene.camera = cam_ob
    scene.render.resolution_x = scene.render.resolution_y = 512
    bpy.ops.wm.save_as_mainfile(filepath=path, compress=True)


if __name__ == "__main__":
    cornell(os.path.join(HERE, "cornell_box.blend"))
    print("wrote", os.path.join(HERE, "cornell_box.blend"))
