"""Mesh topology: which triangle backs face the inside of a closed solid.

A connected, edge-manifold, consistently wound component with positive signed volume
encloses a solid that its normals point away from; the back sides of its triangles see
only that solid's inside, which no camera outside it can see, so they need no rays.
"""
import numpy as np

from .arrays import distinct_keys


def components(triangles, n_vertices):
    """Connected component label of every triangle (shared vertex indices connect)."""
    parent = np.arange(n_vertices)
    a = triangles.reshape(-1)
    b = np.roll(triangles, 1, axis=1).reshape(-1)
    while True:
        pa, pb = parent[a], parent[b]
        lo, hi = np.minimum(pa, pb), np.maximum(pa, pb)
        diff = lo != hi
        if not diff.any():
            break
        np.minimum.at(parent, hi[diff], lo[diff])
        while True:  # pointer jumping: flatten the trees
            pp = parent[parent]
            if np.array_equal(pp, parent):
                break
            parent = pp
    return parent[triangles[:, 0]]


def interior_backs(scene):
    """Boolean per triangle (read-only): its back side faces the inside of a closed solid.
    Worked out once per scene (the bake, its emitters and a lightmap's gather all ask; 0.8 s
    at a million triangles) and kept on it: a Scene's geometry does not change."""
    cached = getattr(scene, "_interior_backs", None)
    if cached is None:
        cached = _interior_backs(scene)
        cached.setflags(write=False)
        scene._interior_backs = cached
    return cached


def _interior_backs(scene):
    closed, outward = closed_solids(scene.triangles, len(scene.vertices), scene.vertices, scene.valid)
    return closed & outward


def closed_solids(triangles, n_vertices, vertices, mask):
    """Of the triangles where mask (T,) holds: (T,) bool whether each lies on a closed,
    edge-manifold, consistently wound component of them, and (T,) bool whether that
    component's normals point out of its solid (positive signed volume)."""
    tris = triangles
    closed = np.zeros(len(tris), bool)
    outward = np.zeros(len(tris), bool)
    idx = np.flatnonzero(mask)
    if len(idx) == 0:
        return closed, outward
    t = tris[idx]
    comp = components(t, n_vertices)
    # directed edges; a closed, consistently wound component has each edge exactly once
    # in each direction
    src = t.reshape(-1)
    dst = np.roll(t, -1, axis=1).reshape(-1)
    V = np.int64(n_vertices)
    fwd = src * V + dst
    rev = dst * V + src
    order = np.argsort(fwd)
    fs = fwd[order]
    dup = np.zeros(len(fwd), bool)
    dup[order[1:]] = fs[1:] == fs[:-1]
    dup[order[:-1]] |= fs[1:] == fs[:-1]
    pos = np.searchsorted(fs, rev)
    pos = np.minimum(pos, len(fs) - 1)
    has_rev = fs[pos] == rev
    bad_edge = dup | ~has_rev
    labels, inv = np.unique(comp, return_inverse=True)
    bad = np.zeros(len(labels), bool)
    np.logical_or.at(bad, inv[np.arange(len(fwd)) // 3], bad_edge)
    p = vertices[t]
    vol6 = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2]))
    volume = np.bincount(inv, weights=vol6, minlength=len(labels))
    closed[idx] = (~bad & (volume != 0))[inv]
    outward[idx] = (volume > 0)[inv]
    return closed, outward


def border_vertices(triangles, n_vertices):
    """(n_vertices,) bool: the vertices on an open border, an edge only one of the triangles
    (m, 3) has. Edges are counted as one int64 key each: np.unique over (a, b) rows sorts
    them as records, seconds at a million triangles."""
    e = np.sort(np.stack([triangles, np.roll(triangles, -1, axis=1)], -1).reshape(-1, 2), axis=1).astype(np.int64)
    key, count = distinct_keys(e[:, 0] * n_vertices + e[:, 1])
    lone = key[count == 1]
    border = np.zeros(n_vertices, bool)
    border[lone // n_vertices] = True
    border[lone % n_vertices] = True
    return border
