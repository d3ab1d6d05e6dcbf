"""The radiosity solve: with R the reflected radiance of every patch side,

    R = rho * (D + F (R + Le_g) + F_sky * L_sky)                       (B = E + rho F B)

D is the light arriving straight from light objects and sampled emitters (next-event
estimation); Le_g is the emission of triangles outside the sampled set, which reaches the
other patches through F. Jacobi iteration from R = 0 is the Neumann series of the bounces.
"""
import numpy as np


def spmv(rows, cols, w, x, n):
    """y = A x for sparse triples A (duplicates add up), x of shape (m, 3)."""
    if len(rows) == 0:
        return np.zeros((n, x.shape[1]))
    return np.stack([np.bincount(rows, weights=w * x[cols, c], minlength=n) for c in range(x.shape[1])], 1)


def solve(tr, patches, scene, albedo, emission, light_scale, tolerance, max_iterations, tracker=None):
    S = 2 * patches.count
    tri_of_side = np.repeat(patches.tri, 2)
    area_side = np.repeat(patches.area, 2) * tr.active
    rho = albedo[tri_of_side] * tr.active[:, None]
    # direct light at the sides
    D = np.zeros((S, 3))
    for l, light in enumerate(scene.lights):
        D += tr.light_side[l][:, None] * (light.scale * light_scale[l])[None, :]
    D += spmv(tr.emit_rows, tr.emit_tri, tr.emit_w, emission, S)
    in_nee = np.zeros(len(scene.triangles), bool)
    in_nee[tr.emitter_tris] = True
    Le_g = emission[tri_of_side] * (~in_nee[tri_of_side])[:, None]
    fixed = D + tr.sky[:, None] * scene.sky[None, :]
    if np.any(Le_g > 0):
        fixed = fixed + spmv(tr.F_rows, tr.F_cols, tr.F_w, Le_g, S)
    b = rho * fixed
    R = b.copy()
    residual = 0.0 if not np.any(b) else 1.0
    it = 0
    weight = area_side[:, None]
    while residual > tolerance and it < max_iterations:
        new = b + rho * spmv(tr.F_rows, tr.F_cols, tr.F_w, R, S)
        denom = float(np.sum(weight * np.abs(new)))
        residual = float(np.sum(weight * np.abs(new - R))) / denom if denom > 0 else 0.0
        R = new
        it += 1
        if tracker is not None:
            tracker.update("solve", min(1.0, np.log(max(residual, 1e-300)) / np.log(tolerance)))
            tracker.check("solve")
    H = fixed + spmv(tr.F_rows, tr.F_cols, tr.F_w, R, S)
    return R, H, D, it, residual
