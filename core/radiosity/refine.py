"""Refinement where surfaces face each other closer than a patch is wide (a lamp a hair under
a ceiling, a frame off a wall, a slot between two plates, the floor under a ball).

Radiosity takes each patch's light as constant over the patch. A patch that straddles the rim
of such a gap averages the bright light trapped inside with the light outside and sends that
mean back into the room: light trapped in the gap leaks out, and the room is brightened. The
leak is as wide as the patches along the rim, so the patches there are split finer: each
patch side casts a few short probe rays from points spread over it, and where one of them
meets a surface that faces back towards it within the patch's width, the patch is split
into m x m patches about as wide as twice that distance (m at most MAX_REFINE), within a
budget of added patches (Patches' sub). Patches pressed in part against another surface (along
a footprint) are split MAX_REFINE times too: a strip left free between two footprints (the
floor at the bottom of a slot) is then not averaged with the open floor beside it.
"""
import copy

import numpy as np

from ..common.arrays import repeat_rows
from ..common.parallel import machine_threads, run_chunks
from ..common.progress import Tracker
from ..common.warps import cosine_directions, fold_into_triangle
from .direct import chunks_of
from .patches import longest_edges

PROBES = 32         # probe rays per patch side: a patch that holds only a sliver of a gap (the
#                     ceiling a centimetre beside a lamp's rim) is missed by fewer (panel_gap's
#                     ceiling 11.8 % RMS with 8, 7.4 % with 32); they cost 4 % of medium's rays
MAX_REFINE = 4      # a refined patch is split into at most this many times narrower ones
MAX_RIM = 8         # ... and one on a gap's rim (some of its probes get out), where the light
#                     falls off over a few gap widths, at most this many
BUDGET = 1.0        # the gaps' refinement adds at most this many times the unrefined patches
PRESSED_BUDGET = 0.25  # the footprints' at most this many times (a 100k-triangle level with
#                     props standing on its floors: 1.8 x the time and 3.8 x the memory at 1)
BUDGET_MIN = 6000   # ... or this many patches each, if more: a small scene's are all split
FACING = -0.5       # a hit surface faces back when its normal . the probe side's normal < this
WIDTHS = 2.0        # refined patches are about this many times the probes' near distance wide


def gap_splits(scene, caster, patches, active_back, rng, partly_pressed=None, threads=None, tracker=None):
    """(cells,) the sub-split of each of patches' cells (Patches' sub): 1, or more where the
    cell's probes meet a surface facing back within its width, MAX_REFINE where
    partly_pressed (cells,) bool says so; and the probe rays cast. active_back (T,) says
    which triangles' back sides take part (the inside of a closed solid does not). The
    probes run on `threads` threads (default: the machine's), reporting to tracker's
    "patches" stage."""
    threads = threads or machine_threads()
    tracker = tracker or Tracker()
    P = patches.count
    c = patches.corners
    width = longest_edges(c)
    near = np.full(P, np.inf)
    rim = np.zeros(P, bool)
    rays = 0
    for back in (False, True):
        cells = np.flatnonzero(active_back[patches.tri]) if back else np.arange(P)
        if len(cells):
            d, count = _probe(scene, caster, patches, cells, width[cells], back, rng, threads, tracker)
            closer = d < near[cells]
            near[cells[closer]] = d[closer]
            rim[cells[closer]] = count[closer] < PROBES
            rays += PROBES * len(cells)
    want_gap = np.ones(P, np.int64)
    gap = np.flatnonzero(np.isfinite(near))
    want_gap[gap] = np.clip(np.ceil(width[gap] / (WIDTHS * near[gap])), 1,
                            np.where(rim[gap], MAX_RIM, MAX_REFINE))
    sub = _within(want_gap, max(BUDGET * P, BUDGET_MIN))
    if partly_pressed is not None:
        # footprints have a budget of their own: a level's props standing on its floors
        # would otherwise take it all
        want_pressed = np.where(partly_pressed, MAX_REFINE, 1)
        sub = np.maximum(sub, _within(want_pressed, max(PRESSED_BUDGET * P, BUDGET_MIN)))
    return sub, rays


def _within(want, budget):
    """want (cells,) capped at the largest split whose added patches fit in budget."""
    cap = int(want.max()) if len(want) else 1
    while cap > 1 and np.sum(np.minimum(want, cap) ** 2 - 1) > budget:
        cap -= 1
    return np.minimum(want, cap)


def under_a_gap(scene, caster, points, normals, reach):
    """(n,) bool: whether a surface facing back lies within reach (n,) straight in front of
    points (n, 3) along their normals (n, 3): the inside of a gap."""
    tri, _, _, dist = caster.intersect(points + caster.eps * normals, normals, far=reach)
    ok = np.flatnonzero(tri >= 0)
    out = np.zeros(len(points), bool)
    # straight in front, the side met faces the point when the hit normal opposes its own
    out[ok] = np.einsum("ij,ij->i", scene.normal[tri[ok]], normals[ok]) ** 2 > FACING ** 2
    out[ok] &= dist[ok] < reach[ok]
    return out


def _probe(scene, caster, patches, cells, width, back, rng, threads, tracker):
    """For the sides of patches cells: the median distance of the probes that met a surface
    facing back within the patch's width (inf where none did), and how many did. Traced in
    chunks of cells on `threads` threads; each chunk draws its numbers from rng's stream at
    its own place (the probes' four uniform numbers, each a run over all probes), so the
    result is the same with any chunking and rng ends past all of them."""
    n = len(cells) * PROBES
    start = copy.deepcopy(rng.bit_generator)

    def draws(stream, first, count):
        bits = copy.deepcopy(start)
        bits.advance(stream * n + first)
        return np.random.Generator(bits).random(count)

    def work(rows):
        own = cells[rows]
        k = len(rows)
        first, m = int(rows[0]) * PROBES, k * PROBES
        r1, r2 = draws(0, first, m), draws(1, first, m)
        fold_into_triangle(r1, r2)
        o, e1, e2 = patches.edges()
        # each cell's corner and edges broadcast over its probes, not gathered once a probe
        x = (o[own][:, None] + r1.reshape(k, PROBES, 1) * e1[own][:, None]
             + r2.reshape(k, PROBES, 1) * e2[own][:, None]).reshape(m, 3)
        nrm = scene.normal[patches.tri[own]]  # the patches' normals (Patches.normal), of these cells only
        nrm = repeat_rows(-nrm if back else nrm, PROBES)
        d, _ = cosine_directions(nrm, draws(2, first, m), draws(3, first, m))
        far = np.repeat(width[rows], PROBES)
        hit_tri, _, _, dist = caster.intersect(x + caster.eps * nrm, d, far=far)
        ok = np.flatnonzero((hit_tri >= 0) & (dist < far))
        n_hit = scene.normal[hit_tri[ok]]
        # the side of the hit surface that faces the probe, against the probe side's normal
        seen = n_hit * -np.sign(np.einsum("ij,ij->i", n_hit, d[ok]))[:, None]
        ok = ok[np.einsum("ij,ij->i", seen, nrm[ok]) < FACING]
        hits = np.zeros(m, bool)
        hits[ok] = True
        dd = np.sort(np.where(hits, dist, np.inf).reshape(k, PROBES), axis=1)
        count = hits.reshape(k, PROBES).sum(1)
        med = dd[np.arange(k), np.maximum(count - 1, 0) // 2]
        return np.where(count > 0, med, np.inf), count

    patches.edges()  # made once here, not by the first chunks at once
    # chunks of direct.CHUNK_RAYS probes: a million cells' probes at once held gigabytes
    res = run_chunks(chunks_of(np.arange(len(cells)), PROBES), work, threads, tracker, "patches", local=True)
    rng.bit_generator.advance(4 * n)
    return np.concatenate([r[0] for r in res]), np.concatenate([r[1] for r in res])
