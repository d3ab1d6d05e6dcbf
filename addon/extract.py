"""The evaluated scene -> arrays for core: meshes, materials, lights and the world.

Reads the evaluated depsgraph, so modifiers, geometry-nodes and collection instances are
included with their world transforms; curves, text and metaballs come in as meshes. Objects
hidden from rendering are left out, as Cycles leaves them out, and as_rendered() lets the
viewport depsgraph see the scene as the render does. Nothing bpy leaves here.
"""
import contextlib
from dataclasses import dataclass, field

import numpy as np

from ..core import AreaLight, PointLight, Scene, SpotLight, SunLight, Texture
from .materials import base_image, image_pixels, read_material, read_surface

LIGHTMAP_UV = "Lightmap"
# materials with at least this transmission are glass: the bake's rays refract through a
# closed glass solid and pass straight through a single sheet (core.Scene's glass)
TRANSPARENT = 0.5
# materials at least this metallic and at most this rough are mirrors to the bake's rays
MIRROR_METALLIC = 0.5
MIRROR_ROUGHNESS = 0.5
GEOMETRY_TYPES = {"MESH", "CURVE", "SURFACE", "FONT", "META", "CURVES"}


@dataclass
class Target:
    """A mesh the bake may write into: its triangles' range in the arrays and their loops."""
    object_name: str
    mesh_name: str
    first: int
    count: int
    loops: np.ndarray  # (count, 3) loop index of every triangle corner
    n_loops: int
    lightmap_uv: np.ndarray = None  # (n_loops, 2) of an existing "Lightmap" UV map
    texel_scale: float = 1.0  # the object's lightmap texel density over the atlas's


@dataclass
class Extracted:
    """What extract() returns (the shapes are in its docstring)."""
    vertices: np.ndarray
    triangles: np.ndarray
    albedo: np.ndarray
    emission: np.ndarray
    lights: list
    sky: tuple
    textures: list = field(default_factory=list)
    targets: list = field(default_factory=list)
    messages: list = field(default_factory=list)  # (level, text)
    # per triangle base rgb, metallic, roughness, transmission, ior, specular level (T, 8), for
    # the preview and for transparent
    surface: np.ndarray = None
    corner_normals: np.ndarray = None  # (T, 3, 3) shading normal at each corner
    transparent: np.ndarray = None  # (T,) glass: the diffuse light passes through it
    dynamic: np.ndarray = None  # (T,) a dynamic object's (read only when asked for)
    mirror: np.ndarray = None  # (T,) the reflectance of polished metal, 0 elsewhere
    glass: np.ndarray = None  # (T,) the index of refraction of glass, 0 elsewhere

    def core_scene(self):
        """The core.Scene a bake works on: mirrors and glass as the rays meet them."""
        return Scene(self.vertices, self.triangles, self.albedo, self.emission, self.lights, self.sky, self.textures,
                     corner_normals=self.corner_normals, mirror=self.mirror, glass=self.glass)


def _mesh_arrays(mesh):
    mesh.calc_loop_triangles()
    n = len(mesh.loop_triangles)
    pos = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.attributes["position"].data.foreach_get("vector", pos)
    verts = np.empty(n * 3, np.int32)
    mesh.loop_triangles.foreach_get("vertices", verts)
    loops = np.empty(n * 3, np.int32)
    mesh.loop_triangles.foreach_get("loops", loops)
    mats = np.empty(n, np.int32)
    mesh.loop_triangles.foreach_get("material_index", mats)
    return pos.reshape(-1, 3).astype(np.float64), verts.reshape(-1, 3), loops.reshape(-1, 3), mats


def _uv_layer(mesh, name):
    layer = mesh.uv_layers.get(name)
    if layer is None:
        return None
    uv = np.empty(len(mesh.loops) * 2, np.float32)
    layer.uv.foreach_get("vector", uv)
    return uv.reshape(-1, 2).astype(np.float64)


def _writable(inst, ob_eval, mesh, messages, instanced=None):
    """The original object whose mesh can hold this instance's colours, or None (with why;
    instances are counted per object in instanced and said once, by add_instance_messages)."""
    orig = ob_eval.original
    if inst.is_instance:
        if instanced is not None:
            instanced[orig.name] = instanced.get(orig.name, 0) + 1
        return None
    if orig.type != "MESH":
        messages.append(("INFO", f"'{orig.name}' is a {orig.type.lower()}, not a mesh: it lights the "
                                 "scene but gets no colour attribute (convert it to a mesh to bake it)"))
        return None
    if not getattr(orig, "radiosity_include", True):
        return None
    data = orig.data
    if data.library is not None or getattr(data, "override_library", None) is not None:
        messages.append(("WARNING", f"'{orig.name}' uses linked mesh '{data.name}', which is read-only: skipped"))
        return None
    if data.users > 1:
        messages.append(("WARNING", f"mesh '{data.name}' is shared by {data.users} users, so it cannot hold "
                                    f"a colour per copy: '{orig.name}' still lights the scene but is not "
                                    "written (Object > Relations > Make Single User to bake it)"))
        return None
    if len(mesh.loops) != len(data.loops) or len(mesh.polygons) != len(data.polygons):
        messages.append(("WARNING", f"modifiers change the topology of '{orig.name}': it is not written "
                                    "(apply them to bake it)"))
        return None
    if data.shape_keys is not None:
        messages.append(("INFO", f"'{orig.name}' has shape keys: baked as the current shape"))
    return orig


def _corner_normals(mesh, loops, M):
    n = np.empty(len(mesh.loops) * 3, np.float32)
    mesh.corner_normals.foreach_get("vector", n)
    # normals transform by the inverse transpose, so a scaled object keeps them perpendicular
    world = n.reshape(-1, 3).astype(np.float64) @ np.linalg.inv(M[:3, :3])
    world /= np.maximum(np.linalg.norm(world, axis=1, keepdims=True), 1e-30)
    return world[loops]


# modifier settings that have a render counterpart: (viewport attribute, render attribute)
_RENDER_LEVELS = (("show_viewport", "show_render"), ("levels", "render_levels"))


@contextlib.contextmanager
def as_rendered(context):
    """The scene set up for the viewport depsgraph to evaluate it as a render does, for the
    with block, then put back exactly: objects and collections hidden in the viewport (the
    eye or the monitor icon) but renderable are shown, hidden-from-render ones hidden, and
    modifiers take their render visibility and subdivision levels. Cycles, whose bakes the
    light is compared with, reads the scene so."""
    changed = []  # (undo callable) in the order made

    def put(owner, attr, value):
        old = getattr(owner, attr)
        if old != value:
            setattr(owner, attr, value)
            changed.append(lambda o=owner, a=attr, v=old: setattr(o, a, v))

    view_layer = context.view_layer
    try:
        def walk(layer_coll):
            coll = layer_coll.collection
            if not layer_coll.exclude:
                put(layer_coll, "hide_viewport", False)
                put(coll, "hide_viewport", coll.hide_render)
            for child in layer_coll.children:
                walk(child)
        walk(view_layer.layer_collection)
        for ob in context.scene.objects:
            put(ob, "hide_viewport", ob.hide_render)
            if not ob.hide_render and ob.hide_get(view_layer=view_layer):
                ob.hide_set(False, view_layer=view_layer)
                changed.append(lambda o=ob: o.hide_set(True, view_layer=view_layer))
            if ob.library is not None:
                continue
            for mod in ob.modifiers:
                for viewport, render in _RENDER_LEVELS:
                    if hasattr(mod, viewport) and hasattr(mod, render):
                        put(mod, viewport, getattr(mod, render))
        yield context.evaluated_depsgraph_get()
    finally:
        for undo in reversed(changed):
            undo()
        if changed:
            view_layer.update()


def extract(depsgraph, dynamic=False):
    """The visible scene of an evaluated depsgraph as arrays, in an Extracted.

    Objects marked Dynamic (Object.radiosity_dynamic: props that move) are left out, unless
    dynamic: then they are read too, never as targets, and Extracted.dynamic (T,) says which
    triangles are theirs (the preview lights them from the probes).

    With T triangles over V vertices, all in world space: vertices (V, 3) float64, triangles
    (T, 3) int64 indices into them, albedo and emission (T, 3) float64 per triangle (emission
    as radiance), surface (T, 8) and transparent (T,) bool (see Extracted), lights the core
    light objects, sky a uniform RGB tuple, textures the core.Texture of each image a base
    colour reads, targets the Target of each mesh the bake may write, messages (level, text)
    for the user, corner_normals (T, 3, 3) the shading normal at each triangle corner (smooth
    shading, custom normals). Raises ValueError when no visible mesh has a face.
    """
    reader = _SceneReader(dynamic)
    for inst in depsgraph.object_instances:
        reader.read_instance(inst)
    reader.add_material_warnings()
    sky = _world(depsgraph.scene, reader.messages)
    if reader.tri_count == 0:
        raise ValueError("there are no visible meshes with faces to bake")
    return reader.assemble(sky)


def _hidden(inst):
    """Hidden from rendering, itself or through the object instancing it."""
    return inst.object.original.hide_render or (inst.parent is not None and inst.parent.original.hide_render)


def _dynamic(inst):
    """Marked Dynamic, itself or through the object instancing it."""
    return bool(getattr(inst.object.original, "radiosity_dynamic", False)
                or (inst.parent is not None and getattr(inst.parent.original, "radiosity_dynamic", False)))


class _SceneReader:
    """Gathers the depsgraph's instances one at a time: each mesh's triangles appended to
    per-mesh lists (offset into the shared vertex and triangle numbering), each lamp to the
    lights; the materials and images are read once each, whichever meshes share them."""

    def __init__(self, dynamic=False):
        self.with_dynamic = dynamic
        self.dynamic = []   # (first triangle, count) of the dynamic objects read
        self.left_out = {}  # dynamic objects left out, by name
        self.messages = []
        self.lights, self.targets = [], []
        self.verts, self.tris, self.albedo, self.emission, self.surface, self.normals = [], [], [], [], [], []
        self.offset = 0     # vertices so far
        self.tri_count = 0  # triangles so far
        self._mat_warnings = []
        self._material_cache, self._surface_cache, self._image_cache = {}, {}, {}
        self._tex_parts = []  # (image name, triangle indices, their corner UVs (n, 3, 2))
        self.instanced = {}  # object name -> instances read (they light the scene, none is written)

    def read_instance(self, inst):
        if _hidden(inst):
            return
        ob = inst.object
        M = np.array(inst.matrix_world, dtype=np.float64)
        if ob.type == "LIGHT":
            light = _light(ob.data, M)
            if light is not None:
                self.lights.append(light)
            return
        if ob.type not in GEOMETRY_TYPES:
            return
        dynamic = _dynamic(inst)
        if dynamic and not self.with_dynamic:
            self.left_out[ob.original.name] = True
            return
        try:
            mesh = ob.to_mesh()
        except RuntimeError:
            return
        try:
            if mesh is None or len(mesh.polygons) == 0:
                if ob.type == "MESH":
                    self.messages.append(("INFO", f"'{ob.original.name}' has no faces: skipped"))
                return
            first = self.tri_count
            self._read_mesh(inst, ob, mesh, M, writable=not dynamic)
            if dynamic:
                self.dynamic.append((first, self.tri_count - first))
        finally:
            ob.to_mesh_clear()

    def _read_mesh(self, inst, ob, mesh, M, writable=True):
        pos, vt, loops, mats = _mesh_arrays(mesh)
        if len(vt) == 0:
            return
        world = pos @ M[:3, :3].T + M[:3, 3]
        if np.linalg.det(M[:3, :3]) < 0:  # mirrored: keep the front on Blender's normal side
            vt, loops = vt[:, ::-1], loops[:, ::-1]
        slots = [s.material for s in ob.material_slots] or [None]
        self._read_textures(mesh, slots, loops, mats)
        table = [self._cached(self._material_cache, m, lambda m: read_material(m, self._mat_warnings))
                 for m in slots]
        a = np.array([t[0] for t in table], np.float64)
        e = np.array([t[1] for t in table], np.float64)
        mi = np.clip(mats, 0, len(table) - 1)
        target = _writable(inst, ob, mesh, self.messages, self.instanced) if writable else None
        if target is not None:
            self.targets.append(Target(target.name, target.data.name, self.tri_count, len(vt), loops.copy(),
                                       len(mesh.loops), _uv_layer(mesh, LIGHTMAP_UV),
                                       float(getattr(target, "radiosity_texel_scale", 1.0))))
        rows = [self._cached(self._surface_cache, m, _surface_row) for m in slots]
        self.surface.append(np.array(rows, np.float64)[mi])
        self.normals.append(_corner_normals(mesh, loops, M))
        self.verts.append(world)
        self.tris.append(vt.astype(np.int64) + self.offset)
        self.albedo.append(a[mi])
        self.emission.append(e[mi])
        self.offset += len(world)
        self.tri_count += len(vt)

    @staticmethod
    def _cached(cache, m, read):
        key = m.name if m is not None else None
        if key not in cache:
            cache[key] = read(m)
        return cache[key]

    def _read_textures(self, mesh, slots, loops, mats):
        """Note, for each slot whose base colour is an image, its triangles and their UVs."""
        for slot, m in enumerate(slots):
            found = base_image(m)
            if found is None:
                continue
            image, uv_name = found
            layer = mesh.uv_layers.get(uv_name) if uv_name else next(
                (l for l in mesh.uv_layers if l.active_render), None)
            sel = np.flatnonzero(np.clip(mats, 0, len(slots) - 1) == slot)
            if layer is None or not len(sel):
                continue
            uv = np.empty(len(mesh.loops) * 2, np.float32)
            layer.uv.foreach_get("vector", uv)
            uv = uv.reshape(-1, 2).astype(np.float64)
            if image.name not in self._image_cache:
                self._image_cache[image.name] = image_pixels(image)
            self._tex_parts.append((image.name, self.tri_count + sel, uv[loops[sel]]))

    def add_material_warnings(self):
        for w in dict.fromkeys(self._mat_warnings):
            self.messages.append(("WARNING", w))
        if self.left_out:
            names = ", ".join(repr(n) for n in list(self.left_out)[:5]) + (" ..." if len(self.left_out) > 5 else "")
            self.messages.append(("INFO", f"{len(self.left_out)} dynamic object(s) left out of the bake, to be lit by "
                                          f"light probes: {names}"))
        for name, count in self.instanced.items():
            # one mesh shared by every copy cannot hold a colour per copy
            self.messages.append(("INFO", f"{count} instance(s) of '{name}' (collection instances, particles or "
                                          "geometry nodes) light the scene but get no baked light: make them real "
                                          "(Object > Apply > Make Instances Real) to bake them"))

    def _textures(self):
        """One core.Texture per image, over every triangle that reads it."""
        textures = []
        for name in dict.fromkeys(p[0] for p in self._tex_parts):
            parts = [p for p in self._tex_parts if p[0] == name]
            pixels, srgb = self._image_cache[name]
            textures.append(Texture(pixels, np.concatenate([p[1] for p in parts]),
                                    np.concatenate([p[2] for p in parts]), srgb=srgb))
        return textures

    def assemble(self, sky):
        out = Extracted(np.concatenate(self.verts), np.concatenate(self.tris), np.concatenate(self.albedo),
                        np.concatenate(self.emission), self.lights, sky, self._textures(), self.targets,
                        self.messages)
        out.surface = np.concatenate(self.surface)
        s = out.surface
        out.transparent = s[:, 5] >= TRANSPARENT
        polished = (s[:, 3] >= MIRROR_METALLIC) & (s[:, 4] <= MIRROR_ROUGHNESS) & ~out.transparent
        out.mirror = np.where(polished, np.clip(s[:, :3].mean(1), 0.0, 1.0), 0.0)
        out.glass = np.where(out.transparent, np.maximum(s[:, 6], 1.0), 0.0)
        out.corner_normals = np.concatenate(self.normals)
        out.dynamic = np.zeros(len(out.triangles), bool)
        for first, count in self.dynamic:
            out.dynamic[first:first + count] = True
        return out


def _surface_row(m):
    """read_surface as one flat row: base r, g, b, metallic, roughness, transmission, ior, specular."""
    base, *rest = read_surface(m)
    return (*base, *rest)


def _light(data, M):
    colour = np.array(data.color[:3], np.float64) * 2.0 ** float(getattr(data, "exposure", 0.0))
    pos = M[:3, 3]
    down = -M[:3, 2] / max(np.linalg.norm(M[:3, 2]), 1e-30)  # Blender lights shine along local -Z
    if data.type == "POINT":
        return PointLight(pos, data.energy, colour, radius=data.shadow_soft_size,
                          soft_falloff=getattr(data, "use_soft_falloff", True))
    if data.type == "SPOT":
        return SpotLight(pos, down, data.energy, data.spot_size, data.spot_blend, colour,
                         radius=data.shadow_soft_size, soft_falloff=getattr(data, "use_soft_falloff", True))
    if data.type == "SUN":
        return SunLight(down, data.energy, colour, angle=data.angle)
    if data.type == "AREA":
        sx = data.size
        sy = data.size_y if data.shape in {"RECTANGLE", "ELLIPSE"} else data.size
        u = M[:3, 0] * sx
        v = -M[:3, 1] * sy  # u x v then points along local -Z, the side the lamp lights
        shape = "DISK" if data.shape in {"DISK", "ELLIPSE"} else "RECTANGLE"
        return AreaLight(pos, u, v, data.energy, shape, normalize=getattr(data, "normalize", True), color=colour)
    return None


def _world(scene, messages):
    world = scene.world
    if world is None:
        return (0.0, 0.0, 0.0)
    if not world.use_nodes or world.node_tree is None:
        return tuple(world.color)
    out = next((n for n in world.node_tree.nodes if n.type == "OUTPUT_WORLD" and n.is_active_output), None)
    if out is None or not out.inputs["Surface"].is_linked:
        return (0.0, 0.0, 0.0)
    node = out.inputs["Surface"].links[0].from_node
    if node.type != "BACKGROUND":
        messages.append(("WARNING", f"world '{world.name}': '{node.name}' is not read; its colour is used"))
        return tuple(world.color)
    col = node.inputs["Color"]
    strength = float(node.inputs["Strength"].default_value)
    if col.is_linked:
        src = col.links[0].from_node
        if src.type in {"TEX_ENVIRONMENT", "TEX_IMAGE"} and src.image is not None and src.image.size[0] > 0:
            px = np.empty(len(src.image.pixels), np.float32)
            src.image.pixels.foreach_get(px)
            mean = px.reshape(-1, src.image.channels)[:, :3].mean(0)
            messages.append(("WARNING", f"world '{world.name}' is textured: its average colour is used as a "
                                        "uniform sky"))
            return tuple(float(c) * strength for c in mean)
        messages.append(("WARNING", f"world '{world.name}': the colour input is textured; its default value is used"))
    return tuple(float(c) * strength for c in col.default_value[:3])
