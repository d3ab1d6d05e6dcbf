"""Texels of a lightmap: which triangle each one samples, and where on it.

A texel is "touched" by every triangle whose UV footprint overlaps its square (conservative
rasterisation), so the texels along a chart's border, which bilinear filtering reads, get
light of their own. A texel whose centre falls inside a triangle samples that point; one
only touched samples the triangle's point nearest to its centre, a hair inside.
"""
import numpy as np

PAIRS_PER_CHUNK = 1 << 22


def _pairs(uv, W, H, first, last):
    """(triangle, x, y) for every texel in the bounding box of triangles first..last-1."""
    p = uv[first:last]
    lo = np.clip(np.floor(p.min(1)), 0, [W - 1, H - 1]).astype(np.int64)
    hi = np.clip(np.floor(p.max(1)), 0, [W - 1, H - 1]).astype(np.int64)
    nx, ny = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
    count = nx * ny
    tri = np.repeat(np.arange(first, last), count)
    k = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    x = lo[tri - first, 0] + k % nx[tri - first]
    y = lo[tri - first, 1] + k // nx[tri - first]
    return tri, x, y


def _chunks(uv, W, H):
    p = uv
    size = (np.floor(p.max(1)) - np.floor(p.min(1)) + 1).prod(1)
    ends = np.searchsorted(np.cumsum(size), np.arange(PAIRS_PER_CHUNK, size.sum() + PAIRS_PER_CHUNK, PAIRS_PER_CHUNK))
    bounds = np.unique(np.concatenate([[0], np.minimum(ends + 1, len(uv)), [len(uv)]]))
    return list(zip(bounds[:-1], bounds[1:]))


def _overlaps(p, x, y, tol=1e-6):
    """Whether triangles p (n, 3, 2) overlap the unit squares at (x, y) by more than tol
    (separating axes: the square's two and the triangle's three edge normals)."""
    sq = np.stack([x, y], 1).astype(np.float64)
    lo, hi = p.min(1), p.max(1)
    ok = np.all((hi > sq + tol) & (lo < sq + 1 - tol), axis=1)
    corners = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], np.float64)
    for a in range(3):
        e = p[:, (a + 1) % 3] - p[:, a]
        nrm = np.stack([-e[:, 1], e[:, 0]], 1)
        tp = np.einsum("nkj,nj->nk", p, nrm)
        sp = np.einsum("nkj,nj->nk", sq[:, None, :] + corners[None], nrm)
        length = np.linalg.norm(nrm, axis=1)
        gap = tol * length
        ok &= (tp.max(1) > sp.min(1) + gap) & (tp.min(1) < sp.max(1) - gap)
    return ok


def uv_area(uv):
    """Area of each UV triangle (k, 3, 2), in the units of uv."""
    e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    return 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


def _barycentric(p, q):
    """(u, v) of points q (n, 2) in triangles p (n, 3, 2): q = p0 + u (p1 - p0) + v (p2 - p0)."""
    e1, e2, d = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], q - p[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    det = np.where(np.abs(det) > 1e-300, det, 1e-300)
    u = (d[:, 0] * e2[:, 1] - d[:, 1] * e2[:, 0]) / det
    v = (e1[:, 0] * d[:, 1] - e1[:, 1] * d[:, 0]) / det
    return u, v


def _nearest_inside(u, v, inset=1e-3):
    """The barycentric point of the triangle nearest to (u, v) (in barycentric space, close
    enough for a point at most one texel away), pulled a hair towards the centroid."""
    w = 1 - u - v
    b = np.stack([w, u, v], 1)
    b = np.maximum(b, 0)
    b /= np.maximum(b.sum(1, keepdims=True), 1e-300)
    b = (1 - inset) * b + inset / 3
    return b[:, 1], b[:, 2]


class Texels:
    """The rasterised atlas. For the n sampled texels: x, y (pixel column and row, row 0 at
    the bottom like Blender's images), tri (index into the lightmap's triangles), u, v (the
    sample point's barycentric coordinates), chart. touched_chart (H, W): the chart touching
    each texel, -1 for none; shared (H, W): texels touched by more than one chart."""

    def __init__(self, uv, chart, W, H):
        uv = np.asarray(uv, np.float64) * np.array([W, H], np.float64)  # texel units
        chart = np.asarray(chart, np.int64)
        self.W, self.H = int(W), int(H)
        best_d = np.full(W * H, np.inf)
        best_t = np.full(W * H, -1, np.int64)
        best_u = np.zeros(W * H)
        best_v = np.zeros(W * H)
        touched = np.full(W * H, -1, np.int64)
        shared = np.zeros(W * H, bool)
        for a, b in _chunks(uv, W, H):
            tri, x, y = _pairs(uv, W, H, a, b)
            p = uv[tri]
            # a texel whose centre is inside the triangle overlaps it: only the rest need the
            # full separating-axis test
            cu, cv = _barycentric(p, np.stack([x + 0.5, y + 0.5], 1))
            keep = (cu >= 0) & (cv >= 0) & (cu + cv <= 1)
            rest = np.flatnonzero(~keep)
            keep[rest] = _overlaps(p[rest], x[rest], y[rest])
            tri, x, y, p = tri[keep], x[keep], y[keep], p[keep]
            if len(tri) == 0:
                continue
            pix = y * W + x
            c = chart[tri]
            # a texel touched by two charts (xatlas should never pack them so)
            prev = touched[pix]
            shared[pix[(prev >= 0) & (prev != c)]] = True
            order = np.argsort(pix, kind="stable")
            sp, sc = pix[order], c[order]
            diff = np.flatnonzero((sp[1:] == sp[:-1]) & (sc[1:] != sc[:-1]))
            shared[sp[diff]] = True
            touched[pix] = c
            u, v = _barycentric(p, np.stack([x + 0.5, y + 0.5], 1))
            # distance outside the triangle, in barycentric units (0 inside)
            out = np.maximum(0, -np.minimum(np.minimum(u, v), 1 - u - v))
            # keep, per texel, the triangle nearest to its centre
            order = np.lexsort((out, pix))
            first = np.r_[True, pix[order][1:] != pix[order][:-1]]
            sel = order[first]
            better = out[sel] < best_d[pix[sel]]
            s = sel[better]
            best_d[pix[s]] = out[s]
            best_t[pix[s]] = tri[s]
            best_u[pix[s]], best_v[pix[s]] = u[s], v[s]
        self.touched_chart = touched.reshape(H, W)
        self.shared = shared.reshape(H, W)
        idx = np.flatnonzero(best_t >= 0)
        self.pixel = idx
        self.x, self.y = idx % W, idx // W
        self.tri = best_t[idx]
        u, v = best_u[idx], best_v[idx]
        inside = best_d[idx] == 0
        nu, nv = _nearest_inside(u[~inside], v[~inside])
        u[~inside], v[~inside] = nu, nv
        self.u, self.v = u, v
        self.centre_inside = inside
        self.chart = chart[self.tri]

    def __len__(self):
        return len(self.pixel)

    def image(self, values, fill=0.0):
        """(H, W, c) image with values (n, c) at the sampled texels."""
        values = np.asarray(values)
        out = np.full((self.H * self.W,) + values.shape[1:], fill, values.dtype)
        out[self.pixel] = values
        return out.reshape((self.H, self.W) + values.shape[1:])


def neighbour_slices(H, W, radius=1):
    """(src, dst) slice pairs that line each texel of an H x W image up with its neighbour at
    every offset within radius (the texel itself left out)."""
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            if dx or dy:
                yield ((slice(max(dy, 0), H + min(dy, 0)), slice(max(dx, 0), W + min(dx, 0))),
                       (slice(max(-dy, 0), H + min(-dy, 0)), slice(max(-dx, 0), W + min(-dx, 0))))


def dilate(image, valid, passes, region=None):
    """Fill invalid texels from their valid neighbours, one ring per pass, so bilinear
    filtering at chart borders and mip levels read light, not black. With a region (H, W)
    only texels in it are filled, for as many passes as that takes (up to `passes`)."""
    img = image.copy()
    ok = valid.copy()
    H, W = ok.shape
    for _ in range(int(passes)):
        todo = ~ok if region is None else region & ~ok
        if not todo.any():
            break
        acc = np.zeros_like(img)
        cnt = np.zeros((H, W))
        for src, dst in neighbour_slices(H, W):
            m = ok[src]
            acc[dst] += img[src] * m[..., None]
            cnt[dst] += m
        grow = todo & (cnt > 0)
        if not grow.any():
            break
        img[grow] = acc[grow] / cnt[grow][:, None]
        ok |= grow
    return img, ok


def grow(mask, valid, chart):
    """mask (H, W) widened by one texel (8-neighbours) over valid texels of the same chart."""
    H, W = mask.shape
    out = mask & valid
    for src, dst in neighbour_slices(H, W):
        out[dst] |= mask[src] & valid[src] & valid[dst] & (chart[src] == chart[dst])
    return out


def smooth(image, valid, chart, sigma, max_radius=6, tolerance=0.5, guide=None, confidence=None):
    """Gaussian mean of each valid texel's neighbours in its own chart, with a width per
    texel (sigma, in texels; a pair uses the smaller of its two), out to max_radius.
    Neighbours whose value differs by more than about `tolerance` (relative) weigh little,
    so a step, like the two sides of a thin wall, is not smeared across; the value compared
    is the channels' mean, or guide (H, W) when given (so that other channels are averaged
    with the same weights). confidence (H, W) in [0, 1]: each texel's value weighs by it
    (None: 1 each)."""
    H, W = valid.shape
    sig = np.where(valid, np.clip(sigma, 0.0, max_radius / 2.0), 0.0).astype(np.float32)
    image = image.astype(np.float32)
    lum = image.mean(-1) if guide is None else np.asarray(guide, np.float32)
    conf = valid.astype(np.float32)
    if confidence is not None:
        conf *= np.asarray(confidence, np.float32)
    acc = image * conf[..., None]
    tot = conf.copy()
    for dy in range(-max_radius, max_radius + 1):
        for dx in range(-max_radius, max_radius + 1):
            d2 = dx * dx + dy * dy
            if d2 == 0 or d2 > max_radius * max_radius:
                continue
            src = (slice(max(dy, 0), H + min(dy, 0)), slice(max(dx, 0), W + min(dx, 0)))
            dst = (slice(max(-dy, 0), H + min(-dy, 0)), slice(max(-dx, 0), W + min(-dx, 0)))
            s = np.minimum(sig[dst], sig[src])
            ok = valid[src] & valid[dst] & (chart[src] == chart[dst]) & (4 * s * s >= d2)
            if not ok.any():
                continue
            a, b = lum[dst], lum[src]
            rel = np.abs(a - b) / (np.float32(tolerance * 0.5) * (a + b) + np.float32(1e-30))
            w = np.where(ok, np.exp(-d2 / (2 * np.maximum(s, 1e-6) ** 2) - rel * rel), np.float32(0))
            if confidence is not None:
                w *= conf[src]
            acc[dst] += w[..., None] * image[src]
            tot[dst] += w
    return (acc / np.maximum(tot, 1e-30)[..., None]).astype(np.float64)


def neighbour_median(values, valid, chart, radius=2):
    """Median of each texel's valid neighbours in its own chart (itself left out), within
    `radius` texels; NaN where it has none. values (H, W)."""
    H, W = valid.shape
    stack = []
    for src, dst in neighbour_slices(H, W, radius):
        layer = np.full((H, W), np.nan, np.float32)
        ok = valid[src] & valid[dst] & (chart[src] == chart[dst])
        layer[dst] = np.where(ok, values[src], np.nan)
        stack.append(layer[valid])
    # NaNs sort last: the median of each row's first `count` values
    v = np.sort(np.stack(stack, 1), axis=1)
    count = np.sum(~np.isnan(v), axis=1)
    rows = np.arange(len(v))
    lo, hi = np.maximum((count - 1) // 2, 0), np.maximum(count // 2, 0)
    med = np.where(count > 0, 0.5 * (v[rows, lo] + v[rows, hi]), np.nan)
    out = np.full((H, W), np.nan)
    out[valid] = med
    return out
