"""A procedural level for the scaling series: a grid of closed rooms, each lit by a lamp
panel in its ceiling and furnished with boxes, its walls split finely enough that the
triangle count hits a target (1k to 1M). Core arrays only, no bpy."""
import numpy as np

ROOM = 4.0  # metres, square rooms
HEIGHT = 3.0


def _grid(corner, e1, e2, n, flip=False):
    s, t = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1), indexing="ij")
    v = corner + s.reshape(-1, 1) * e1 + t.reshape(-1, 1) * e2
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    tri = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return v, (tri[:, ::-1] if flip else tri)


def _box(lo, hi, n, inward):
    """Six faces of an axis box, each n x n quads, facing in or out."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    x, y, z = np.eye(3) * (hi - lo)
    faces = [(lo, y, x), (lo + z, x, y), (lo, x, z), (lo + y, z, x), (lo, z, y), (lo + x, y, z)]
    parts = [_grid(c, a, b, n, flip=inward) for c, a, b in faces]
    return parts


def level(target_triangles, seed=0):
    """(vertices, triangles, albedo, emission, rooms) with about target_triangles triangles."""
    rng = np.random.default_rng(seed)
    per_room_min = 12 * 4 + 2 + 12 * 6
    rooms = max(1, int(round(target_triangles / 4000))) if target_triangles > 4000 else 1
    side = int(np.ceil(np.sqrt(rooms)))
    rooms = side * side
    budget = target_triangles / rooms
    # walls n x n per face (12 n^2 triangles), props with m x m faces (6 boxes, 12 m^2 each)
    n = max(2, int(np.sqrt(max(budget - per_room_min, 0) * 0.6 / 12)))
    m = max(1, int(np.sqrt(max(budget - 12 * n * n - 2, 12) / (6 * 12))))
    verts, tris, alb, emi = [], [], [], []
    offset = 0

    def add(parts, albedo, emission=(0.0, 0.0, 0.0)):
        nonlocal offset
        for v, t in parts:
            verts.append(v)
            tris.append(t + offset)
            alb.append(np.broadcast_to(albedo, (len(t), 3)))
            emi.append(np.broadcast_to(emission, (len(t), 3)))
            offset += len(v)

    for i in range(side):
        for j in range(side):
            o = np.array([i * ROOM, j * ROOM, 0.0])
            add(_box(o, o + [ROOM, ROOM, HEIGHT], n, inward=True), rng.uniform(0.4, 0.8, 3))
            # the lamp panel, a hair below the ceiling, shining down
            lamp = o + [ROOM / 2 - 0.4, ROOM / 2 - 0.4, HEIGHT - 0.01]
            add([_grid(lamp, np.array([0.8, 0, 0]), np.array([0, 0.8, 0]), 1, flip=True)], (0.0, 0.0, 0.0),
                (8.0, 7.5, 6.5))
            for _ in range(6):
                size = rng.uniform(0.3, 0.9, 3) * [1, 1, 1.5]
                lo = o + [rng.uniform(0.1, ROOM - 0.1 - size[0]), rng.uniform(0.1, ROOM - 0.1 - size[1]), 0.0]
                add(_box(lo, lo + size, m, inward=False), rng.uniform(0.2, 0.7, 3))
    v = np.concatenate(verts)
    t = np.concatenate(tris)
    return v, t, np.concatenate(alb), np.concatenate(emi), rooms
