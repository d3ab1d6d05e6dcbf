"""Test scenes of real-geometry cases the sample scenes do not hold, built in bpy the same way
for our bake and for the Cycles references (tests/make_geometry_references.py), so the
reference's loops are ours. Materials are Diffuse BSDFs (cycles_reference.material, no
specular); flat faces are grids of quads (cells of a few centimetres) so the colour
attributes have corners where the light changes; every number is fixed here, so each
builder makes the same meshes every time.

smooth_shapes: a floor with a smooth UV sphere, a smooth-shaded low-poly column (eight
sides and its caps, one normal per vertex, so its normals lean 45 degrees off the faces
at the rims) and a box whose custom split normals are the per-vertex averages, as an
imported mesh carries them; a sun, a point light and a sky.

panel_gap: a Cornell-like room, 0.55 m inside, open at the front (y = 0), white floor,
ceiling and back wall, a red left and a green right wall, black world, a camera; its only
light is a lamp panel, a closed 0.13 x 0.105 x 0.004 m slab (albedo 0.78 and emission
(17, 12, 4) on every face, so it also shines up) whose top hangs 1 mm under the ceiling.

box_contacts: a 3 x 3 m floor and a 3 x 2 m wall at its back edge, a box standing on the
floor and a second one standing on the floor pushed against the wall (their bottom and
back faces exactly in the floor's and the wall's planes), under a sun and a sky.

frame_gap: a picture frame, a 0.6 x 0.4 x 0.02 m slab, hanging 2 mm off a wall over a
floor, lit by a spot light in front of it and to one side; black world.

book_on_table: a table (a 1.2 x 0.8 x 0.04 m top on four legs, the legs' tops in the top's
underside, their feet on the floor) with a book (a 0.25 x 0.15 x 0.03 m box) lying on it,
turned 27 degrees; a point light and a sky.

slot: two plates (0.5 m squares, 2 cm thick, albedo 0.9) standing on a floor, parallel and
1 cm apart, under a sun slanted into the slot's open top and end, and a sky.

real_model: Spot, Keenan Crane's cow (tests/data/models/spot_triangulated.obj, 5856
triangles, no normals of its own), smooth-shaded, standing on a floor under a sun and a sky.
"""
import math
import os

import numpy as np

from tests.support.cycles_reference import make_world, material

SCENES = {}


def scene_builder(fn):
    SCENES[fn.__name__] = fn
    return fn


def _object(bpy, scene, name, verts, faces, mat, smooth=False):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(map(float, v)) for v in verts], [], [list(map(int, f)) for f in faces])
    mesh.materials.append(mat)
    mesh.validate()
    if smooth:
        mesh.shade_smooth()
    ob = bpy.data.objects.new(name, mesh)
    scene.collection.objects.link(ob)
    return ob


def _grid(n, size):
    """An n x n grid of quads over [-size/2, size/2]^2 at z = 0, facing up."""
    xs = np.linspace(-size / 2, size / 2, n + 1)
    verts = [(x, y, 0.0) for y in xs for x in xs]
    faces = [(j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i)
             for j in range(n) for i in range(n)]
    return verts, faces


def _uv_sphere(centre, radius, segments, rings):
    cx, cy, cz = centre
    verts = [(cx, cy, cz + radius)]
    for r in range(1, rings):
        th = math.pi * r / rings
        for s in range(segments):
            ph = 2 * math.pi * s / segments
            verts.append((cx + radius * math.sin(th) * math.cos(ph), cy + radius * math.sin(th) * math.sin(ph),
                          cz + radius * math.cos(th)))
    verts.append((cx, cy, cz - radius))
    bottom = len(verts) - 1

    def ring(r, s):
        return 1 + (r - 1) * segments + s % segments

    faces = [(0, ring(1, s), ring(1, s + 1)) for s in range(segments)]
    for r in range(1, rings - 1):
        faces += [(ring(r, s), ring(r + 1, s), ring(r + 1, s + 1), ring(r, s + 1)) for s in range(segments)]
    faces += [(ring(rings - 1, s), bottom, ring(rings - 1, s + 1)) for s in range(segments)]
    return verts, faces


def _column(centre, radius, height, sides):
    cx, cy, z0 = centre
    ring = [(cx + radius * math.cos(2 * math.pi * k / sides), cy + radius * math.sin(2 * math.pi * k / sides))
            for k in range(sides)]
    verts = [(x, y, z0) for x, y in ring] + [(x, y, z0 + height) for x, y in ring]
    faces = [(k, (k + 1) % sides, sides + (k + 1) % sides, sides + k) for k in range(sides)]
    faces += [tuple(range(sides - 1, -1, -1)), tuple(range(sides, 2 * sides))]
    return verts, faces


def _box(lo, hi):
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    verts = [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0),
             (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)]
    faces = [(3, 2, 1, 0), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    return verts, faces


@scene_builder
def smooth_shapes(bpy):
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.world = make_world(bpy, (0.25, 0.3, 0.4))
    _object(bpy, scene, "floor", *_grid(8, 4.0), material(bpy, "floor", (0.7, 0.7, 0.7), (0, 0, 0)))
    _object(bpy, scene, "sphere", *_uv_sphere((-0.8, 0.1, 0.5), 0.5, 24, 12),
            material(bpy, "sphere", (0.8, 0.35, 0.25), (0, 0, 0)), smooth=True)
    _object(bpy, scene, "column", *_column((0.8, 0.5, 0.0), 0.3, 1.4, 8),
            material(bpy, "column", (0.3, 0.6, 0.8), (0, 0, 0)), smooth=True)
    box = _object(bpy, scene, "box", *_box((0.0, -1.2, 0.0), (0.6, -0.6, 0.6)),
                  material(bpy, "box", (0.75, 0.7, 0.4), (0, 0, 0)), smooth=True)
    mesh = box.data
    # one normal per vertex, averaged over the faces around it, as an OBJ export writes them
    normals = np.array([v.co for v in mesh.vertices]) - np.array([0.3, -0.9, 0.3])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    mesh.normals_split_custom_set_from_vertices(normals.tolist())
    sun = bpy.data.lights.new("Sun", "SUN")
    sun.energy, sun.angle = 3.0, math.radians(2.0)
    sun_ob = bpy.data.objects.new("Sun", sun)
    sun_ob.rotation_euler = (math.radians(40), 0.0, math.radians(30))
    scene.collection.objects.link(sun_ob)
    point = bpy.data.lights.new("Point", "POINT")
    point.energy, point.shadow_soft_size = 400.0, 0.1
    point_ob = bpy.data.objects.new("Point", point)
    point_ob.location = (0.2, 1.2, 2.2)
    scene.collection.objects.link(point_ob)
    return scene

# ---- gridded shapes: every flat face a grid of quads, welded, wound to face outwards ----

def _cells(length, cell):
    return max(1, int(round(length / cell)))


def _sheet(corner, e1, e2, cell):
    """The parallelogram corner + s e1 + t e2 as a grid of quads of about cell x cell, wound so
    it faces e1 x e2: (vertices (V, 3), quads (F, 4))."""
    c, e1, e2 = (np.asarray(a, float) for a in (corner, e1, e2))
    n1, n2 = _cells(np.linalg.norm(e1), cell), _cells(np.linalg.norm(e2), cell)
    s, t = np.meshgrid(np.linspace(0, 1, n1 + 1), np.linspace(0, 1, n2 + 1), indexing="ij")
    v = c + s.reshape(-1, 1) * e1 + t.reshape(-1, 1) * e2
    idx = np.arange((n1 + 1) * (n2 + 1)).reshape(n1 + 1, n2 + 1)
    quads = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    return v, quads


def _weld(parts):
    """Merge (vertices, faces) parts into one mesh, vertices at the same point (to 1e-9 m)
    made one, in order of first appearance."""
    index, verts, faces = {}, [], []
    for v, f in parts:
        remap = []
        for p in v:
            key = tuple(np.round(p, 9))
            if key not in index:
                index[key] = len(verts)
                verts.append(p)
            remap.append(index[key])
        faces += np.asarray(remap)[np.asarray(f)].tolist()
    return np.array(verts), faces


def _slab(lo, hi, cell):
    """A closed axis-aligned box lo..hi, each side a grid of about cell x cell, facing out."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    dx, dy, dz = (x1 - x0, 0, 0), (0, y1 - y0, 0), (0, 0, z1 - z0)
    return _weld([
        _sheet((x0, y0, z0), dy, dx, cell),  # bottom, -z
        _sheet((x0, y0, z1), dx, dy, cell),  # top, +z
        _sheet((x0, y0, z0), dx, dz, cell),  # front, -y
        _sheet((x0, y1, z0), dz, dx, cell),  # back, +y
        _sheet((x0, y0, z0), dz, dy, cell),  # left, -x
        _sheet((x1, y0, z0), dy, dz, cell),  # right, +x
    ])


def _light(bpy, scene, name, kind, location, energy, aim=None, **props):
    """A light object; aim: the point its -Z axis (the way it shines) looks at."""
    from sample_blends.make_samples import add_light
    direction = (0.0, 0.0, -1.0) if aim is None else tuple(np.subtract(aim, location))
    return add_light(scene, name, kind, location, energy, direction=direction, **props)


def _sun(bpy, scene, travel, strength, angle_degrees=2.0):
    """A sun whose light travels along `travel`."""
    t = np.asarray(travel, float)
    return _light(bpy, scene, "Sun", "SUN", tuple(-t), strength, aim=(0.0, 0.0, 0.0),
                  angle=math.radians(angle_degrees))


def _floor(bpy, scene, size, cell, albedo=(0.6, 0.6, 0.6), name="floor"):
    h = size / 2
    return _object(bpy, scene, name, *_sheet((-h, -h, 0.0), (size, 0, 0), (0, size, 0), cell),
                   material(bpy, name, albedo, (0, 0, 0)))


def _empty_scene(bpy, sky):
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.world = make_world(bpy, sky)
    return scene


CORNELL_WHITE, CORNELL_RED, CORNELL_GREEN = (0.725, 0.71, 0.68), (0.63, 0.065, 0.05), (0.14, 0.45, 0.091)


@scene_builder
def panel_gap(bpy):
    """The lamp panel 1 mm under the ceiling: the ceiling over it sees the panel's lit top
    across almost its whole hemisphere (far brighter than the rest of the room), and light
    leaves the gap only at its edges. The ceiling is a 2.5 cm grid (5 x 5 corners over the
    panel), the walls 5 cm grids."""
    scene = _empty_scene(bpy, (0.0, 0.0, 0.0))
    L = 0.55
    white, red, green = (material(bpy, n, c, (0, 0, 0)) for n, c in
                         (("white", CORNELL_WHITE), ("red", CORNELL_RED), ("green", CORNELL_GREEN)))
    _object(bpy, scene, "floor", *_sheet((0, 0, 0), (L, 0, 0), (0, L, 0), 0.05), white)
    _object(bpy, scene, "ceiling", *_sheet((0, 0, L), (0, L, 0), (L, 0, 0), 0.025), white)
    _object(bpy, scene, "back", *_sheet((0, L, 0), (L, 0, 0), (0, 0, L), 0.05), white)
    _object(bpy, scene, "left", *_sheet((0, 0, 0), (0, L, 0), (0, 0, L), 0.05), red)
    _object(bpy, scene, "right", *_sheet((L, 0, 0), (0, 0, L), (0, L, 0), 0.05), green)
    w, d, top, thick = 0.13, 0.105, L - 0.001, 0.004
    lo = (L / 2 - w / 2, L / 2 - d / 2, top - thick)
    hi = (L / 2 + w / 2, L / 2 + d / 2, top)
    _object(bpy, scene, "panel", *_slab(lo, hi, 0.025),
            material(bpy, "panel", (0.78, 0.78, 0.78), (17.0, 12.0, 4.0)))
    cam = bpy.data.cameras.new("Camera")
    cam.lens, cam.sensor_width, cam.sensor_fit = 35.0, 25.0, "HORIZONTAL"
    cam_ob = bpy.data.objects.new("Camera", cam)
    cam_ob.location = (L / 2, -0.8, L / 2)
    cam_ob.rotation_euler = (math.pi / 2, 0.0, 0.0)  # looking along +y, into the room
    scene.collection.objects.link(cam_ob)
    scene.camera = cam_ob
    scene.render.resolution_x = scene.render.resolution_y = 512
    return scene


@scene_builder
def box_contacts(bpy):
    """Faces pressed flat against another surface: the standing box's bottom on the floor,
    the pushed box's bottom on the floor and its back on the wall. The floor's and the
    wall's 10 cm grids have corners along the boxes' footprints and inside them."""
    scene = _empty_scene(bpy, (0.25, 0.3, 0.4))
    _floor(bpy, scene, 3.0, 0.1)
    _object(bpy, scene, "wall", *_sheet((-1.5, 1.5, 0), (3.0, 0, 0), (0, 0, 2.0), 0.1),
            material(bpy, "wall", (0.7, 0.7, 0.7), (0, 0, 0)))  # faces -y, into the floor's side
    _object(bpy, scene, "standing", *_slab((-0.9, -0.5, 0.0), (-0.3, 0.1, 0.6), 0.1),
            material(bpy, "standing", (0.75, 0.6, 0.4), (0, 0, 0)))
    _object(bpy, scene, "pushed", *_slab((0.3, 1.1, 0.0), (0.9, 1.5, 0.5), 0.1),
            material(bpy, "pushed", (0.4, 0.55, 0.75), (0, 0, 0)))
    _sun(bpy, scene, (-0.35, 0.55, -0.76), 3.0)
    return scene


@scene_builder
def frame_gap(bpy):
    """A thin slab 2 mm off a wall: the wall behind it and its back get only the light that
    finds its way into the gap at the edges. Wall and frame are 5 cm grids (the frame's
    outline on wall grid lines)."""
    scene = _empty_scene(bpy, (0.0, 0.0, 0.0))
    _object(bpy, scene, "wall", *_sheet((-1.5, 0.0, 0.0), (3.0, 0, 0), (0, 0, 2.5), 0.05),
            material(bpy, "wall", (0.7, 0.7, 0.7), (0, 0, 0)))  # faces -y
    _object(bpy, scene, "floor", *_sheet((-1.5, -2.0, 0.0), (3.0, 0, 0), (0, 2.0, 0), 0.1),
            material(bpy, "floor", (0.5, 0.45, 0.4), (0, 0, 0)))
    _object(bpy, scene, "frame", *_slab((-0.3, -0.022, 1.2), (0.3, -0.002, 1.6), 0.05),
            material(bpy, "frame", (0.6, 0.5, 0.3), (0, 0, 0)))
    _light(bpy, scene, "Spot", "SPOT", (0.8, -1.4, 2.0), 150.0, aim=(0.0, 0.0, 1.4),
           spot_size=math.radians(60), spot_blend=0.15, shadow_soft_size=0.05)
    return scene


@scene_builder
def book_on_table(bpy):
    """A book lying on a table (its bottom on the top's upper face), turned on it as a book
    put down is; the table's legs under its top (their tops' outlines on the top's 5 cm grid)
    and on the floor."""
    scene = _empty_scene(bpy, (0.25, 0.3, 0.4))
    _floor(bpy, scene, 3.0, 0.1)
    wood = material(bpy, "wood", (0.55, 0.4, 0.25), (0, 0, 0))
    _object(bpy, scene, "table", *_slab((-0.6, -0.4, 0.72), (0.6, 0.4, 0.76), 0.05), wood)
    legs = [_slab((x, y, 0.0), (x + 0.05, y + 0.05, 0.72), 0.05)
            for x in (-0.55, 0.5) for y in (-0.35, 0.3)]
    verts, faces, off = [], [], 0
    for v, f in legs:
        verts.append(v)
        faces += (np.asarray(f) + off).tolist()
        off += len(v)
    _object(bpy, scene, "legs", np.concatenate(verts), faces, wood)
    # turned 27 degrees about its centre (-0.05, 0): no corner of the table's grid within
    # 7.7 mm of its outline (15 under it), so none sits on the contact's edge
    bv, bf = _slab((-0.125, -0.075, 0.76), (0.125, 0.075, 0.79), 0.025)
    a = math.radians(27.0)
    bv = np.stack([-0.05 + math.cos(a) * bv[:, 0] - math.sin(a) * bv[:, 1],
                   math.sin(a) * bv[:, 0] + math.cos(a) * bv[:, 1], bv[:, 2]], 1)
    _object(bpy, scene, "book", bv, bf, material(bpy, "book", (0.6, 0.2, 0.15), (0, 0, 0)))
    _light(bpy, scene, "Point", "POINT", (0.3, -0.3, 1.7), 100.0, shadow_soft_size=0.05)
    return scene


@scene_builder
def slot(bpy):
    """A narrow slot between two bright plates: the light in it comes in at the open top and
    ends and bounces many times between faces 1 cm apart (albedo 0.9). Plates in 2.5 cm
    grids."""
    scene = _empty_scene(bpy, (0.25, 0.3, 0.4))
    _floor(bpy, scene, 3.0, 0.1)
    plate = material(bpy, "plate", (0.9, 0.9, 0.9), (0, 0, 0))
    _object(bpy, scene, "plate_a", *_slab((-0.25, -0.025, 0.0), (0.25, -0.005, 0.5), 0.025), plate)
    _object(bpy, scene, "plate_b", *_slab((-0.25, 0.005, 0.0), (0.25, 0.025, 0.5), 0.025), plate)
    _sun(bpy, scene, (0.45, 0.2, -0.87), 3.0)
    return scene


@scene_builder
def walls_on_grid(bpy):
    """Thin walls (one sheet each, no thickness) standing on the floor's 10 cm grid lines: an
    open box with no bottom, as the lamp room's, and two partitions crossing each other. The
    floor's corners at a vertex a wall stands on lie inside and outside the box, or in the
    four quarters of the cross; so do the partitions' own corners along the crossing line."""
    scene = _empty_scene(bpy, (0.25, 0.3, 0.4))
    _floor(bpy, scene, 3.0, 0.1)
    (x0, y0, z0), (x1, y1, z1) = (-0.9, -0.5, 0.0), (-0.3, 0.1, 0.6)
    dx, dy, dz = (x1 - x0, 0, 0), (0, y1 - y0, 0), (0, 0, z1 - z0)
    _object(bpy, scene, "open_box", *_weld([
        _sheet((x0, y0, z1), dx, dy, 0.1),  # top, +z
        _sheet((x0, y0, z0), dx, dz, 0.1),  # front, -y
        _sheet((x0, y1, z0), dz, dx, 0.1),  # back, +y
        _sheet((x0, y0, z0), dz, dy, 0.1),  # left, -x
        _sheet((x1, y0, z0), dy, dz, 0.1),  # right, +x
    ]), material(bpy, "open_box", (0.75, 0.6, 0.4), (0, 0, 0)))
    wall = material(bpy, "partition", (0.7, 0.7, 0.7), (0, 0, 0))
    _object(bpy, scene, "partition_x", *_sheet((0.2, 0.6, 0.0), (1.0, 0, 0), (0, 0, 0.8), 0.1), wall)
    _object(bpy, scene, "partition_y", *_sheet((0.7, 0.1, 0.0), (0, 1.0, 0), (0, 0, 0.8), 0.1), wall)
    _sun(bpy, scene, (-0.35, 0.55, -0.76), 3.0)
    return scene


MODELS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data", "models")


def _read_obj(path):
    """Vertices (V, 3) and polygons (vertex indices) of a Wavefront OBJ; texture coordinates
    and normals are skipped."""
    verts, faces = [], []
    with open(path) as f:
        for line in f:
            parts = line.split()
            if parts and parts[0] == "v":
                verts.append([float(x) for x in parts[1:4]])
            elif parts and parts[0] == "f":
                idx = [int(p.split("/")[0]) for p in parts[1:]]
                faces.append([i - 1 if i > 0 else len(verts) + i for i in idx])
    return np.array(verts), faces


@scene_builder
def real_model(bpy):
    """Spot the cow, a real model nobody on this team made: Keenan Crane's, from his model
    repository (https://www.cs.cmu.edu/~kmcrane/Projects/ModelRepository/), which he released
    into the public domain ("As the sole author of this data, I hereby release it into the
    public domain", the README of his spot.zip; usually given as CC0 1.0). The file is the
    spot_triangulated.obj that github.com/skius/raytracer (commit 92fcd81) carries unchanged
    (that repository states no licence of its own; the model's is Crane's). 2930 vertices,
    5856 triangles, closed; it has no normals of its own, so it is smooth-shaded by Blender's
    vertex normals. Turned from the OBJ's y-up to z-up, scaled by 0.6 (1.01 m tall),
    its lowest points (two hooves) on the floor; the other two hooves are 1.8 mm above it."""
    scene = _empty_scene(bpy, (0.25, 0.3, 0.4))
    _floor(bpy, scene, 3.0, 0.1)
    v, faces = _read_obj(os.path.join(MODELS, "spot_triangulated.obj"))
    v = 0.6 * np.stack([v[:, 0], -v[:, 2], v[:, 1]], 1)
    v[:, 2] -= v[:, 2].min()
    _object(bpy, scene, "spot", v, faces, material(bpy, "spot", (0.8, 0.75, 0.7), (0, 0, 0)), smooth=True)
    _sun(bpy, scene, (-0.35, 0.55, -0.76), 3.0)
    return scene


def build(name, path):
    """Build scene `name` and save it to path (a .blend)."""
    import bpy
    SCENES[name](bpy)
    bpy.ops.wm.save_as_mainfile(filepath=str(path), compress=True)
    return path
