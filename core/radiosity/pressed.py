"""Patches pressed against another surface, wholly or in part (a box's bottom on a floor, the
floor under it, the strip of floor at the bottom of a slot between two plates standing on it).

A patch pressed all over takes no part in the solve. A patch pressed in part gets no light on
its pressed part (its rays start on the far side of the touching surface, see contact.py),
so its mean over the whole patch would understate the light on the part that can be seen:
each patch side's incident light is taken as the mean over its free part instead (the solve
divides by the free fraction). Where the free part is a narrow strip between pressed
regions, the patches along the footprint are also split finer (refine.gap_splits), so that
the strip's light is not averaged with the open floor's beside it.
"""
import numpy as np

from ..common.sequences import lattice_points
from ..common.warps import fold_into_triangle
from .patches import per_area

FREE_POINTS = 16     # points per patch that tell whether it is pressed in part
FINE_POINTS = 256    # ... and per patch pressed in part, the points that measure how much
FEWEST_POINTS = 1 / 4  # a patch finer than the preset's takes both by its cell's area, down
#                      to this share of them (patches.per_area)
LEAST_FREE = 0.125   # the free fraction divided by is at least this (a sliver's few rays
#                      would otherwise be scaled up without bound)


def pressed_patches(contact, patches):
    """(P,) bool: patches whose middle and three corners (moved a tenth of the way in) are all
    pressed against another surface."""
    c = patches.corners
    middle = c.mean(1)
    tri = patches.tri
    out = contact.pressed(tri, middle)
    for k in range(3):
        ask = np.flatnonzero(out)
        out[ask] = contact.pressed(tri[ask], c[ask, k] + 0.1 * (middle[ask] - c[ask, k]))
    return out


def free_fraction(contact, patches, cell_free=None, cell_area=None, patch_area=None):
    """(P,) the fraction of each patch's front that no other surface touches: FREE_POINTS
    points spread evenly over every patch, FINE_POINTS over those found pressed in part; a
    patch whose cell is smaller than half the preset's patch area (cell_area (T,) per
    triangle, patch_area; None: none is) takes fewer of both, by that area. cell_free
    (cells,): the fractions of refined patches' cells (Patches' sub), which the patches of
    the cells left whole keep."""
    free = np.empty(patches.count)
    ask = np.arange(patches.count)
    if cell_free is not None and patches.sub is not None:
        whole = patches.sub[patches.cell] == 1
        free[whole] = cell_free[patches.cell[whole]]
        ask = np.flatnonzero(~whole)
    area = cell_area[patches.tri] if cell_area is not None else np.zeros(patches.count)
    free[ask] = 1.0 - _pressed_share(contact, patches, ask, per_area(area[ask], FREE_POINTS, patch_area, FEWEST_POINTS))
    part = ask[(free[ask] > 0) & (free[ask] < 1)]
    if len(part):
        free[part] = 1.0 - _pressed_share(contact, patches, part,
                                          per_area(area[part], FINE_POINTS, patch_area, FEWEST_POINTS))
    return free


def _pressed_share(contact, patches, cells, points):
    """(len(cells),) the share of points (len(cells),) lattice points on each of patches
    cells that is pressed."""
    out = np.zeros(len(cells))
    o, e1, e2 = patches.edges()
    for k in np.unique(points):
        of_k = np.flatnonzero(points == k)
        k = int(k)
        u = lattice_points(2, k) + 0.5 / k
        u -= np.floor(u)
        r1, r2 = u[:, 0].copy(), u[:, 1].copy()
        fold_into_triangle(r1, r2)
        step = max(1, (1 << 20) // k)
        for a in range(0, len(of_k), step):
            rows = of_k[a:a + step]
            c = cells[rows]
            x = (o[c, None] + r1[None, :, None] * e1[c, None] + r2[None, :, None] * e2[c, None]).reshape(-1, 3)
            out[rows] = contact.pressed(np.repeat(patches.tri[c], k), x).reshape(len(c), k).mean(1)
    return out


def capped_scale(scale, reach):
    """scale (S,) no higher than 1 / reach (S,), the share of each side's rays that meet a
    surface or the sky (and never below 1). Scaled up to its free part, a side pressed in
    part still collects at most what all its rays bring: where the pressed points and the
    rays disagree (a sliver's free part that the points miss), a larger scale lets two such
    sides facing each other feed each other more than they receive, and the solve has no
    positive answer there (the Sponza atrium: 27 sides came out negative, the lightmap's
    texels that saw them infinite)."""
    return np.maximum(1.0, np.minimum(scale, 1.0 / np.maximum(reach, 1e-12)))


def side_scale(free, active):
    """(S,) the factor on each side's incident light: 1 / its free fraction on the fronts
    (the fraction at least LEAST_FREE), 1 on the backs and on inactive sides."""
    s = np.ones(2 * len(free))
    s[0::2] = 1.0 / np.maximum(free, LEAST_FREE)
    s[~active] = 1.0
    return s
