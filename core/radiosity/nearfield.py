"""The near field of a final gather: rays that land close by a crease, followed on.

A gather ray that lands closer than a patch's width on a surface across from the point it
left (the other wall of a crease, the floor at a block's foot) cannot take its patch's mean
light: towards the crease the light falls off at every bounce, and the mean overstates it.
At the Cornell box's corner where two walls meet the ceiling, a path traced against one
that ends on the patch means after one more ray came out 21 % too bright, after four 5 %,
and within its noise when every close hit is followed until its ray lands a patch away.
So each close hit takes the direct light of its own point (a light sample, as every
gather hit does) and casts one more cosine ray; where that ray lands close again the path
goes on, up to the bake's near_hits close hits (BakeSettings; MAX_NEAR at "medium" and
"high", one at "draft", where it costs most: a draft's patches are large, so more hits are
close); elsewhere it ends on the side it reached. Lightmap texels follow it only more than
one close hit deep (core/lightmap/gather.py says why).

Records stay free of albedo, so a relight with new colours reuses them: each holds the
sides of its path's close hits, whose albedos the reconstruction multiplies in.
"""
from typing import NamedTuple

import numpy as np

from ..common import specular
from ..common.arrays import row_dot
from ..common.sequences import hashed_uniform
from ..common.warps import cosine_directions
from ..scene.textures import point_albedo

# close hits a path follows at most before it takes the mean of the side it reached
MAX_NEAR = 6
# a close hit on a surface whose normal is within about 25 degrees of the point's it left
# (|cos| above this) faces it across a gap rather than meeting it at a crease: there nearly
# every ray is close, and following them is noise, not light found, unless the side is
# unevenly lit
FACING = 0.9


def close_hits(patches, uneven, dist, side, n_from, n_hit, bent):
    """(n,) bool: which hits at distance dist on sides side are followed on: within a
    patch's width, across from the normal n_from they left (or on an unevenly lit side),
    and not reached off a mirror or through glass."""
    across = np.abs(row_dot(n_hit, n_from)) < FACING
    return (dist < np.take(patches.patch_width, side >> 1)) & (uneven[side] | across) & ~bent


class NearRecords(NamedTuple):
    """What the followed paths of one chunk found; weights over one ray.

    end_rows, end_path, end_side, end_albedo, end_w   paths that ended: the point they
        belong to, their close hits' sides (n, near_hits) int32, -1 past the path's length,
        the side the last ray reached (-1 the sky, -2 black: a ray a mirror took), the
        product of the close hits' albedos where they landed (n, 3) float32 (None without
        textures)
    x_rows, x_path, x_src, x_albedo, x_w              the light samples at close hits past
        the first (the first's are the gather's own): source x_src's light reflected at
        each of x_path's hits
    rays                                              rays cast
    end_slope, x_slope                                for a directional lightmap, the slopes
        (directional.slopes) of the gather rays the records came from, times their weight
        (n, 3) float32; None otherwise
    """
    end_rows: np.ndarray
    end_path: np.ndarray
    end_side: np.ndarray
    end_albedo: np.ndarray | None
    end_w: np.ndarray
    x_rows: np.ndarray
    x_path: np.ndarray
    x_src: np.ndarray
    x_albedo: np.ndarray | None
    x_w: np.ndarray
    rays: int
    end_slope: np.ndarray | None = None
    x_slope: np.ndarray | None = None


class NearField:
    """Follows close gather hits on (module docstring). One per bake pass; its follow() is
    called from run_chunks' worker threads."""

    def __init__(self, scene, patches, caster, sources, uneven, near_hits=MAX_NEAR):
        self.width = int(near_hits)
        self.scene, self.patches, self.caster = scene, patches, caster
        self.sources, self.uneven = sources, uneven
        self.normal32 = scene.normal.astype(np.float32)
        self.eps = np.float32(caster.eps)

    def follow(self, rows, y, ny, side, albedo, key, u_dir, slope=None):
        """Paths from close hits y (n, 3) float32 with normals ny facing the way the ray came,
        on sides side (n,): rows (n,) the point each belongs to, albedo (n, 3) where they
        landed (None without textures), key (n,) int64 unique to each ray of the bake (its
        random choices), u_dir (n, 2) the first further ray's direction numbers (a lattice's,
        so that the many crease rays stay stratified), slope (n, 3) the gather rays' slopes for
        a directional lightmap (or None). Returns NearRecords, unweighted (one ray each) and
        unmerged."""
        W = self.width
        textured, sloped = albedo is not None, slope is not None
        path = np.full((len(rows), W), -1, np.int32)
        path[:, 0] = side
        ends, xs = [], []
        rays = 0
        for level in range(1, W + 1):
            if not len(rows):
                break
            if level == 1:
                u = u_dir
            else:
                u = np.stack([hashed_uniform(key, 8 * level + i) for i in range(2)], 1)
            d, _ = cosine_directions(ny, u[:, 0], u[:, 1])
            # odd keys: the gather's first rays take even ones
            skey = (key * (W + 1) + level) * 2 + 1 if self.scene.specular_count else None
            p = specular.trace(self.caster, self.scene, y + self.eps * ny, d, skey)
            rays += len(rows)
            ok = np.flatnonzero(p.tri >= 0)
            side2 = np.full(len(rows), -1, np.int64)
            side2[ok] = 2 * self.patches.locate(p.tri[ok], p.u[ok], p.v[ok]) + (p.facing[ok] > 0)
            side2[p.lost] = -2
            n2 = np.take(self.normal32, p.tri[ok], 0)
            n2 *= -np.sign(p.facing[ok])[:, None]
            go = np.zeros(len(rows), bool)
            if level < W:
                go[ok] = close_hits(self.patches, self.uneven, p.dist[ok], side2[ok], np.take(ny, ok, 0), n2,
                                    p.bent[ok])
            stop = ~go
            ends.append((rows[stop], path[stop], side2[stop], None if albedo is None else albedo[stop],
                         None if slope is None else slope[stop]))
            if not go.any():
                break
            at = np.flatnonzero(go[ok])  # into ok
            cont = ok[at]
            y2 = np.take(p.origin, cont, 0)
            y2 += np.take(p.direction, cont, 0) * np.take(p.dist, cont)[:, None]
            ny2 = n2[at]
            alb2 = None
            if albedo is not None:
                alb2 = albedo[cont] * point_albedo(self.scene, p.tri[cont], np.stack([p.u[cont], p.v[cont]], 1))
            rows, key, y, ny = rows[cont], key[cont], y2, ny2
            slope = None if slope is None else slope[cont]
            path = path[cont]
            path[:, level] = side2[cont]
            albedo = alb2
            xs.append(self._light(rows, path, y, ny, albedo, key, level, slope))
            rays += xs[-1][5]
        return _joined(ends, xs, rays, textured, sloped, W)

    def _light(self, rows, path, y, ny, albedo, key, level, slope=None):
        """The light sample (and with emitters the continuation ray that balances it) at the
        close hits y: (rows, path, source, albedo, weight, rays cast, slope) of the live ones."""
        u = np.stack([hashed_uniform(key, 8 * level + 2 + i) for i in range(6)], 1)
        idx, src, w, rays = self.sources.next_event(self.caster, y, ny, u)
        return (rows[idx], path[idx], src, None if albedo is None else albedo[idx], w, rays,
                None if slope is None else slope[idx])


def _joined(ends, xs, rays, textured, sloped, W):
    def cat(parts, i, shape=(0,), dtype=np.int64):
        return np.concatenate([q[i] for q in parts]) if parts else np.zeros(shape, dtype)
    end_alb = cat(ends, 3, (0, 3), np.float32).astype(np.float32) if textured else None
    x_alb = cat(xs, 3, (0, 3), np.float32).astype(np.float32) if textured else None
    end_w = np.ones(sum(len(e[0]) for e in ends), np.float32)
    x_w = cat(xs, 4, dtype=np.float64)
    end_slope = x_slope = None
    if sloped:  # slopes times weights
        end_slope = cat(ends, 4, (0, 3), np.float32).astype(np.float32)
        x_slope = (cat(xs, 6, (0, 3), np.float32) * x_w[:, None]).astype(np.float32)
    return NearRecords(cat(ends, 0), cat(ends, 1, (0, W), np.int32), cat(ends, 2), end_alb, end_w,
                       cat(xs, 0), cat(xs, 1, (0, W), np.int32), cat(xs, 2), x_alb, x_w, rays, end_slope, x_slope)


def merged(groups, rec, n_src, K):
    """rec (NearRecords of one chunk of points groups, sorted) with the records that differ
    only in their ray summed, weights over K rays: untextured, a crease corner's paths run
    over few sides, so most of its records are one of a few."""
    def one(rows, cols, w, slope):
        if not len(rows):
            return rows, cols, w.astype(np.float32), slope
        # two columns to an int64 key each (every value is above -3 and below 2^31), then
        # equal records are runs in the keys' lexical order
        c = cols.astype(np.int64) + 2
        if c.shape[1] % 2:
            c = np.concatenate([c, np.zeros((len(c), 1), np.int64)], 1)
        keys = [c[:, j] << 32 | c[:, j + 1] for j in range(0, c.shape[1], 2)]
        keys.append(np.searchsorted(groups, rows).astype(np.int64))
        order = np.lexsort(keys)
        ks = [k[order] for k in keys]
        new = np.zeros(len(order), bool)
        new[0] = True
        for k in ks:
            new[1:] |= k[1:] != k[:-1]
        first = order[new]
        starts = np.flatnonzero(new)
        summed = np.add.reduceat(w[order].astype(np.float64), starts) / K
        if slope is not None:
            slope = (np.add.reduceat(slope[order].astype(np.float64), starts, axis=0) / K).astype(np.float32)
        return rows[first], cols[first], summed.astype(np.float32), slope
    if rec.end_albedo is not None:
        scaled = {k: (getattr(rec, k) / K).astype(np.float32) for k in ("end_w", "x_w", "end_slope", "x_slope")
                  if getattr(rec, k) is not None}
        return rec._replace(**scaled)
    W = rec.end_path.shape[1]
    er, ec, ew, es = one(rec.end_rows, np.concatenate([rec.end_path, rec.end_side[:, None]], 1), rec.end_w,
                         rec.end_slope)
    xr, xc, xw, xsl = one(rec.x_rows, np.concatenate([rec.x_path, rec.x_src[:, None]], 1), rec.x_w, rec.x_slope)
    return NearRecords(er, ec[:, :W].astype(np.int32), ec[:, W], None, ew,
                       xr, xc[:, :W].astype(np.int32), xc[:, W], None, xw, rec.rays, es, xsl)


def light(rec, n, ends, rho_side, scene, emission, light_scale, textured=False):
    """What records rec (weights as merged() leaves them) bring each of n rows: (n, 3), and
    with slopes in rec also the (n, 3, 3) L1 (else None). ends (S, 3): what a side sends
    back into a ray that reaches it (its reflected light and unsampled emission); the sky
    and black (-1, -2) past them; light_scale: the lights' scales (solve.light_scales).
    textured: the records' own albedo products, else the sides' albedo rho_side (S, 3).
    One channel and one block of records at a time, since they are as many as the hits."""
    out = np.zeros((n, 3))
    l1 = np.zeros((n, 3, 3)) if rec.end_slope is not None else None
    L = len(scene.lights)
    S = len(ends)
    step = 1 << 21
    for c in range(3):
        far = np.append(ends[:, c], [scene.sky[c], 0.0])
        for a in range(0, len(rec.end_w), step):
            b = a + step
            side, path = rec.end_side[a:b], rec.end_path[a:b]
            w = far[np.where(side >= 0, side, S + (side == -2))]
            alb = _albedos(rec.end_albedo, path, rho_side, c, a, b) if textured else reflected(path, rho_side, c)
            _add(out, l1, c, rec.end_rows[a:b], w * alb, rec.end_w[a:b], rec.end_slope, a, b)
        for a in range(0, len(rec.x_w), step):
            b = a + step
            src, path = rec.x_src[a:b], rec.x_path[a:b]
            lt = src < L
            w = np.empty(len(src))
            w[lt] = light_scale[src[lt], c]
            w[~lt] = emission[src[~lt] - L, c]
            w *= _albedos(rec.x_albedo, path, rho_side, c, a, b) if textured else reflected(path, rho_side, c)
            _add(out, l1, c, rec.x_rows[a:b], w, rec.x_w[a:b], rec.x_slope, a, b)
    return out, l1


def _add(out, l1, c, rows, value, w, slope, a, b):
    """Records a:b's value (per unit weight) into out's channel c, and into the L1's with
    their slopes (weights included)."""
    n = len(out)
    out[:, c] += np.bincount(rows, weights=value * w, minlength=n)
    if l1 is not None:
        for k in range(3):
            l1[:, c, k] += np.bincount(rows, weights=value * slope[a:b, k], minlength=n)


def _albedos(albedo, path, rho_side, c, a, b):
    """The textures' albedo product a record's close hits met (channel c, records a:b), where
    the first hit's side reflects at all."""
    return albedo[a:b, c] * (rho_side[path[:, 0], c] > 0)


def reflected(path, rho_side, c):
    """(n,) the product of the albedos (rho_side[:, c]) of each record's close hits."""
    out = np.ones(len(path), np.float32)
    for j in range(path.shape[1]):
        col = path[:, j]
        live = col >= 0
        if not live.any():
            break
        out[live] *= rho_side[col[live], c]
    return out
