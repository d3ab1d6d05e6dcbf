"""Core results -> colour attributes on the user's meshes (main thread only)."""
import bpy
import numpy as np


def corner_to_loops(values, loops, n_loops):
    """Mean of the triangle-corner values that fall on each loop (a polygon's loop can sit in
    several of its triangles)."""
    flat = loops.reshape(-1)
    v = values.reshape(-1, 3)
    cnt = np.bincount(flat, minlength=n_loops)
    out = np.stack([np.bincount(flat, weights=v[:, c], minlength=n_loops) for c in range(3)], 1)
    return out / np.maximum(cnt, 1)[:, None]


def write_attribute(mesh, name, loop_rgb):
    """Replace (or make) a FLOAT_COLOR face-corner attribute and make it the active colour."""
    old = mesh.color_attributes.get(name)
    if old is not None:
        mesh.color_attributes.remove(old)
    attr = mesh.color_attributes.new(name, "FLOAT_COLOR", "CORNER")
    rgba = np.ones((len(loop_rgb), 4), np.float32)
    rgba[:, :3] = loop_rgb
    attr.data.foreach_set("color", rgba.reshape(-1))
    mesh.color_attributes.active_color = attr
    mesh.attributes.active_color = attr
    mesh.update()
    return attr


CONTENT_KEY = "radiosity_contents"  # on a mesh: {attribute name: "COMBINED" | "LIGHT"}, for the preview


def write_results(targets, corner_values, attribute_name, content="COMBINED"):
    written = []
    for t in targets:
        ob = bpy.data.objects.get(t.object_name)
        if ob is None or ob.type != "MESH" or ob.data.name != t.mesh_name or len(ob.data.loops) != t.n_loops:
            continue  # deleted or edited while the bake ran: nothing to write it onto
        vals = corner_values[t.first:t.first + t.count]
        write_attribute(ob.data, attribute_name, corner_to_loops(vals, t.loops, t.n_loops))
        contents = dict(ob.data.get(CONTENT_KEY, {}))
        contents[attribute_name] = content
        ob.data[CONTENT_KEY] = contents
        written.append(ob.name)
    return written


def clear_attribute(objects, attribute_name):
    cleared = []
    for ob in objects:
        if ob.type != "MESH" or ob.data.library is not None:
            continue
        attr = ob.data.color_attributes.get(attribute_name)
        contents = ob.data.get(CONTENT_KEY)
        if contents is not None and attribute_name in contents:
            del contents[attribute_name]
            if not contents:
                del ob.data[CONTENT_KEY]
        if attr is not None:
            ob.data.color_attributes.remove(attr)
            ob.data.update()
            cleared.append(ob.name)
    return cleared
