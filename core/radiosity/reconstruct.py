"""From patch sides back to what callers store: triangles, corners and vertices.

Triangles take the area-weighted mean of their patches. Corners take the direct light
point-sampled at the corner itself (so shadow edges stay sharp) plus the indirect light
averaged over the patches around the vertex on the same smooth surface; the albedo and
emission of the corner's own triangle are applied last, so material borders stay crisp.
"""
import numpy as np

from .nearfield import NearRecords
from .nearfield import light as near_light
from .solve import SPMV_BLOCK, first_bounce, light_scales, record_amounts, spmv

# a crease corner's lone bright ray brings at most this share of the rest of its light, when
# it is this many times brighter than the corner's next (lone_rays_capped)
LONE_SHARE, LONE_RATIO = 0.02, 16


def per_triangle(patches, values_side, T):
    """(T, 3) front and back area-weighted means of per-side values (S, 3)."""
    out = []
    for b in (0, 1):
        v = values_side[b::2] * patches.area[:, None]
        acc = np.stack([np.bincount(patches.tri, weights=v[:, c], minlength=T) for c in range(3)], 1)
        area = np.bincount(patches.tri, weights=patches.area, minlength=T)
        out.append(acc / np.maximum(area, 1e-300)[:, None])
    return out


def corners(tr, scene, H_side, D_side, R_side, Le_gather, emission, corner_albedo, patch_albedo, light_scale,
            textured=True):
    """Incident H, outgoing L and the indirect part of H at every triangle corner, front
    side: (T, 3, 3) float32 each.
    Crease corners gather their indirect light (R_side: reflected radiance of every side,
    Le_gather: emission not sampled as direct light); the others interpolate the patches'.
    With textured, a gather hit reflects with the texture's albedo where it landed (when
    the bake recorded it); off, as after a relight with a new per-triangle albedo, with its
    patch's."""
    C = len(tr.cpoint)
    Hc = tr.light_corner.T @ light_scales(scene, light_scale)
    Hc += spmv(tr.cemit_rows, tr.cemit_tri, tr.cemit_w, emission, C)
    ind = H_side - D_side
    indirect = spmv(tr.interp_rows, tr.interp_cols, tr.interp_w, ind, C)
    if tr.cedge.any():
        # what a hit patch sends on: its reflected indirect light; the reflected direct light
        # is taken at each hit point (the cX records) instead of the patch mean
        rho_side = side_albedo(R_side, H_side)
        hit_albedo = textured and getattr(tr, "cg_albedo", None) is not None
        # what a record's hits bring, per colour: the indirect light their side reflects on
        # (R - rho D = rho I) where the close hits' paths do not take it (nearfield.py), the
        # side's mean direct light where they are far off on an evenly lit side (the others'
        # is the cX records'), and the emission not sampled as direct light
        ind *= rho_side > 0
        unsampled = np.any(Le_gather)
        gathered = np.zeros((C, 3))
        for a, b, rows, per_hit in crease_blocks(tr):
            cols = tr.cg_cols[a:b]
            ind_share = tr.cg_ind_hits[a:b] * per_hit
            dir_share = tr.cg_dir_hits[a:b] * per_hit
            hit_share = tr.cg_hits[a:b] * per_hit if unsampled else None
            for c in range(3):
                weights = ind[cols, c] * ind_share
                weights += D_side[cols, c] * dir_share
                weights *= tr.cg_albedo[a:b, c] if hit_albedo else rho_side[cols, c]
                if hit_share is not None:
                    weights += Le_gather[cols, c] * hit_share
                gathered[:, c] += np.bincount(rows, weights=weights, minlength=C)
        del ind
        near = NearRecords(rays=0, **{f: getattr(tr, "cn_" + f, None) for f in NearRecords._fields if f != "rays"})
        gathered += near_light(near, C, R_side + Le_gather if unsampled else R_side, rho_side, scene, emission,
                               light_scales(scene, light_scale), hit_albedo)[0]
        gathered += tr.csky[:, None] * scene.sky[None, :]
        if len(getattr(tr, "cc_w", ())):
            gathered += spmv(tr.cc_rows, tr.cc_tri, tr.cc_w, emission, C)
        x_albedo = tr.cX_albedo if hit_albedo else None
        cX_w = tr.cX_w
        # transports stored without the records' ray counts are read as they were made
        if len(cX_w) and getattr(tr, "cX_rays", None) is not None:
            unit = _first_bounce_unit(tr, patch_albedo, scene, emission, light_scale, x_albedo)
            def by_mean(corners_):
                return _brightest_by_mean(tr, corners_, D_side, tr.cg_albedo if hit_albedo else None, rho_side)
            cX_w = lone_rays_capped(Hc + gathered, tr.cX_rows, cX_w, unit, tr.cX_rays, by_mean)
        if len(cX_w):
            gathered += first_bounce(tr.cX_rows, tr.cX_src, cX_w, tr.cX_patch, patch_albedo, scene,
                                     emission, light_scale, C, x_albedo)
        del rho_side
        indirect[tr.cedge] = gathered[tr.cedge]
        del gathered
    Hc += indirect
    # pressed against another surface: no light reaches the corner (see common/contact.py)
    Hc[tr.cpressed] = 0
    indirect[tr.cpressed] = 0
    H, ind = _on_triangles(Hc, tr.corner_of), _on_triangles(indirect, tr.corner_of)
    L = np.multiply(corner_albedo, H, dtype=np.float32)
    L += emission[:, None, :]
    L[~scene.valid] = 0
    return H, L, ind


def _on_triangles(values, corner_of):
    """(T, 3, 3) each triangle corner's value (values (C, 3) by corner_of (T, 3); 0 where it
    is -1), float32 as BakeResult reports it: cast before the spread, since a (T, 3, 3)
    float64 temporary is 67 MiB at a million triangles."""
    missing = corner_of < 0
    if not len(values):
        return np.zeros(corner_of.shape + (3,), np.float32)
    out = values.astype(np.float32)[np.where(missing, 0, corner_of)]
    out[missing] = 0
    return out


def side_albedo(R_side, H_side):
    """(S, 3) the albedo each side reflects with, R / H, and 0 where no light reaches it (in
    R's type: float32 cannot hold the tiny floor a float64 division would take)."""
    out = np.zeros_like(R_side)
    np.divide(R_side, H_side, out=out, where=H_side > 0)
    return out


def crease_blocks(tr):
    """The crease corners' gather records (tr.cg_*) a block of about SPMV_BLOCK at a time, a
    corner's run never split: (first, end, each record's corner, the share of its corner's
    rays one hit is). The records are tens of millions at a million triangles: their corners
    are kept as runs, and each (records,) float64 temporary would be a quarter of a GiB."""
    ends = np.cumsum(tr.cg_run_len, dtype=np.int64)
    cuts = np.unique(np.searchsorted(ends, np.arange(SPMV_BLOCK, ends[-1] if len(ends) else 0, SPMV_BLOCK)))
    first = 0
    for r0, r1 in zip(np.concatenate([[0], cuts + 1]), np.concatenate([cuts + 1, [len(ends)]])):
        if r1 <= r0:
            continue
        end = int(ends[r1 - 1])
        corner = tr.cg_run_corner[r0:r1]
        rows = np.repeat(corner, tr.cg_run_len[r0:r1])
        yield first, end, rows, np.repeat(1.0 / tr.crease_k[corner], tr.cg_run_len[r0:r1])
        first = end


def _brightest_by_mean(tr, corners_, D_side, albedo, rho_side):
    """(len(corners_),) the brightest of each crease corner's rays that take their side's mean
    direct light (cg_dir_hits), as light per ray summed over colours, for the corners corners_."""
    out = np.zeros(len(corners_))
    asked = np.zeros(len(tr.cpoint), bool)  # a mask, not np.isin's sort of tens of millions of rows
    asked[corners_] = True
    for a, b, rows, per_hit in crease_blocks(tr):
        sel = np.flatnonzero(asked[rows] & (tr.cg_dir_hits[a:b] > 0))
        if not len(sel):
            continue
        cols = tr.cg_cols[a + sel]
        per_ray = np.zeros(len(sel))
        for c in range(3):  # a channel at a time: no (records, 3) temporaries
            per_ray += D_side[cols, c] * (albedo[a + sel, c] if albedo is not None else rho_side[cols, c])
        per_ray *= per_hit[sel]
        np.maximum.at(out, np.searchsorted(corners_, rows[sel]), per_ray)
    return out


def lone_rays_capped(others, rows, w, unit, rays, by_mean=None):
    """The crease corners' first-bounce weights w with each corner's lone bright ray capped.
    A ray that lands on a bright spot almost no other ray can reach (the ceiling inside a
    lamp's sub-millimetre gap, lit by the lamp's back) brings a corner tens of percent, while
    the spot is worth under one percent of it: about one ray in 100,000 lands there. So a
    corner's brightest ray, when it is LONE_RATIO times brighter than its next and brings
    more than LONE_SHARE of the rest of the corner's light, brings that much and no more.
    Rays of similar brightness are never capped (a crevice whose few escaping rays bring
    all its light).

    others (C, 3): the corners' light but the first bounce's; per record: rows its corner,
    w its weight, unit (R,) its light per unit weight, rays the corner's rays it sums.
    by_mean(corners) (sorted, unique): the brightest of those corners' rays whose direct
    light is their side's mean (no first-bounce record of their own), which can be the next
    after the first as well."""
    C = len(others)
    lum = w * unit
    per_ray = lum / np.maximum(rays, 1)
    total = others.sum(1) + np.bincount(rows, weights=lum, minlength=C)
    first = np.zeros(C)
    np.maximum.at(first, rows, per_ray)
    top = per_ray >= first[rows]
    # the next brightest ray: the best record below the first, or a second as bright
    second = np.zeros(C)
    np.maximum.at(second, rows[~top], per_ray[~top])
    tied = np.bincount(rows[top], weights=rays[top], minlength=C) > 1
    second[tied] = first[tied]
    r = np.flatnonzero(top & (rays == 1))
    c = rows[r]
    allowed = np.maximum(LONE_SHARE * (total[c] - lum[r]), LONE_RATIO * second[c])
    capped = lum[r] > allowed
    if capped.any() and by_mean is not None:
        at = np.unique(c[capped])
        second[at] = np.maximum(second[at], by_mean(at))
        allowed = np.maximum(LONE_SHARE * (total[c] - lum[r]), LONE_RATIO * second[c])
        capped = lum[r] > allowed
    if not capped.any():
        return w
    w = w.copy()
    r, allowed = r[capped], allowed[capped]
    w[r] *= (allowed / lum[r]).astype(w.dtype)
    return w


def _first_bounce_unit(tr, patch_albedo, scene, emission, light_scale, x_albedo):
    """(R,) light per unit weight of each crease first-bounce record (summed over colours)."""
    unit = np.zeros(len(tr.cX_w), np.float32)
    ones = np.broadcast_to(np.float32(1), unit.shape)  # a weight of 1 each, without an array of them
    for a, b, _, amount in record_amounts(tr.cX_src, ones, tr.cX_patch, patch_albedo, scene, emission, light_scale,
                                          x_albedo):
        unit[a:b] += amount
    return unit


def per_vertex(scene, corner_values):
    """(V, 3): each vertex's corners averaged, weighted by their triangle's area."""
    V = len(scene.vertices)
    w = np.repeat(scene.area, 3)
    vid = scene.triangles.reshape(-1)
    vals = corner_values.reshape(-1, 3)
    acc = np.stack([np.bincount(vid, weights=w * vals[:, c], minlength=V) for c in range(3)], 1)
    tot = np.bincount(vid, weights=w, minlength=V)
    return acc / np.maximum(tot, 1e-300)[:, None]
