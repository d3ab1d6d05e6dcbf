"""The radiosity solve (B = E + rho F B), split as a renderer splits it:

    H = D + I             incident light E/pi at each patch side
    I = c + F (rho I)     indirect part, solved by GMRES (restarted, per colour channel)

D is the light straight from light objects and emitters (next-event estimation, balanced
against gather rays that hit emitters). c is what reaches a side after exactly one bounce
(plus the sky), the hits on unevenly lit patches taking their own point's direct light. F is
estimated by the gather: F_ij = hits_ij / rays_i. The reflected radiance is R = rho H and the
outgoing L = Le + R. solve() gives the equations in full.
"""
import concurrent.futures as cf
import threading

import numpy as np

SPMV_BLOCK = 1 << 21  # triples per step: the crease corners' are tens of millions at 1M triangles


def spmv(rows, cols, w, x, n, out=None):
    """y (n, 3) = A x for sparse triples A (duplicates add up) and x (m, 3), a block of
    triples at a time (no (triples,) float64 temporaries); all zeros at once when x is.
    With out, added into it (in its type) and returned."""
    y = np.zeros((n, x.shape[1])) if out is None else out
    if len(rows) == 0 or not np.any(x):
        return y
    for a in range(0, len(rows), SPMV_BLOCK):
        b = a + SPMV_BLOCK
        for c in range(x.shape[1]):
            y[:, c] += np.bincount(rows[a:b], weights=w[a:b] * x[cols[a:b], c], minlength=n)
    return y


def count_type(largest):
    """The smallest unsigned integer type that holds counts up to largest."""
    for t in (np.uint8, np.uint16, np.uint32):
        if largest <= np.iinfo(t).max:
            return t
    return np.uint64


class CSR:
    """Sparse rows, sorted by row once, for the many products of the solve, which run over
    blocks of rows (each block a few NumPy calls on its entries)."""

    BLOCK = 1 << 20  # entries per block (the gather's pieces are smaller still)

    def __init__(self, triples, n, unit=None):
        """triples: a list [rows, cols, w], rows sorted (as the gather's chunks come out);
        emptied as the arrays are consumed. unit: w holds whole counts of it (the gather's
        hits, each worth 1 / its rays), kept in the smallest unsigned type that holds them:
        the 1M-triangle level's form factors take 0.9 GB so, 1.5 GB as float32 weights."""
        rows = triples.pop(0)
        if len(rows) > 1 and np.any(rows[1:] < rows[:-1]):
            raise ValueError("CSR wants its rows sorted")
        self.cols = triples.pop(0).astype(np.int32, copy=False)
        w = triples.pop(0)
        if unit is None:
            self.w, self.unit = w.astype(np.float32, copy=False), np.float32(1)
        else:
            self.w, self.unit = w.astype(count_type(w.max(initial=0)), copy=False), np.float32(unit)
        # each run of equal rows starts where the row changes
        self.starts = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]]) if len(rows) else np.zeros(0, np.int64)
        self.rows_present = rows[self.starts]
        del rows
        self.n = n
        self._split()

    @classmethod
    def from_arrays(cls, cols, w, starts, rows_present, unit, n):
        """A CSR from the arrays another one holds (core.radiosity.stored reads them back)."""
        out = cls.__new__(cls)
        out.cols, out.w, out.starts, out.rows_present, out.n = cols, w, starts, rows_present, n
        out.unit = np.float32(unit)
        out._split()
        return out

    def _split(self):
        k = len(self.starts)
        cuts = np.searchsorted(self.starts, np.arange(0, len(self.w), self.BLOCK)[1:])
        bounds = np.unique(np.concatenate([[0], cuts, [k]]))
        self.parts = [(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if a < b]

    def block_sums(self, x, a, b):
        """(b - a, channels): rows rows_present[a:b] of self @ x, for x channels first, (3, n)
        float32: every loop then runs along the entries (on (n, 3) the product with
        w[:, None] alone costs as much as all three steps on (3, n))."""
        lo = self.starts[a]
        hi = self.starts[b] if b < len(self.starts) else len(self.w)
        # take + in-place product + a float32 reduceat, a quarter of the time of fancy
        # indexing and a float64 reduction; a row's few hundred float32 terms keep 1e-7
        # relative error
        prod = np.take(x, self.cols[lo:hi], axis=1)
        prod *= self.w[lo:hi]
        sums = np.add.reduceat(prod, self.starts[a:b] - lo, axis=1)
        if self.unit != 1:
            sums *= self.unit
        return sums.T

    def add_block(self, x, a, b, y):
        """y += rows a..b-1 of self @ x (block_sums)."""
        y[self.rows_present[a:b]] += self.block_sums(x, a, b)

    def row_sums(self, x):
        """(rows_present, (len(rows_present), channels)): self @ x on the rows it has."""
        y = np.zeros((len(self.rows_present), x.shape[0]))
        for a, b in self.parts:
            y[a:b] = self.block_sums(x, a, b)
        return self.rows_present, y

    def __matmul__(self, x):
        return PiecesCSR([self], self.n) @ x

    def product(self, x, dtype=np.float64):
        return PiecesCSR([self], self.n).product(x, dtype)


class PiecesCSR:
    """A sparse matrix kept as the pieces it was made in, each sorted by row (the gather's
    chunks), so building it copies and sorts nothing: concatenating the chunks takes seconds
    at 100k patches, fresh memory being slow to touch. Products add up the pieces; rows may
    repeat across pieces."""

    # entries: two threads for larger products (at 71 M entries a product takes 0.3 s on two,
    # 0.5 s on one), one below (at 1.7 M two are no faster: a product is bound by memory
    # traffic and the reduceat holds the GIL)
    PARALLEL_MIN = 1 << 22

    def __init__(self, pieces, n, threads=2):
        self.pieces, self.n, self.threads = pieces, n, threads
        self.nnz = sum(len(p.w) for p in pieces)
        self.blocks = [(p, a, b) for p in pieces for a, b in p.parts]

    def __matmul__(self, x):
        return self.product(x)

    def product(self, x, dtype=np.float64):
        """self @ x (n, channels) in dtype: each row's sum is float32 already (CSR.block_sums),
        so float32 loses nothing but the sum over pieces, and halves the result and each
        thread's partial one."""
        xf = np.ascontiguousarray(x.T, dtype=np.float32)
        if self.nnz < self.PARALLEL_MIN or len(self.blocks) < 2 or self.threads < 2:
            y = np.zeros((self.n, x.shape[1]), dtype)
            for p, a, b in self.blocks:
                p.add_block(xf, a, b, y)
            return y
        # blocks handed out as threads come free; each thread sums into its own y
        mine, ys, lock = threading.local(), [], threading.Lock()

        def add(block):
            if not hasattr(mine, "y"):
                mine.y = np.zeros((self.n, x.shape[1]), dtype)
                with lock:
                    ys.append(mine.y)
            block[0].add_block(xf, block[1], block[2], mine.y)

        with cf.ThreadPoolExecutor(self.threads) as pool:
            list(pool.map(add, self.blocks))
        for y in ys[1:]:
            ys[0] += y
        return ys[0]


def light_scales(scene, light_scale):
    """(L, 3) power (or strength) x colour x relight factor of every light."""
    return np.array([l.scale * s for l, s in zip(scene.lights, light_scale)]).reshape(-1, 3)


def record_amounts(src, w, patch, patch_albedo, scene, emission, light_scale, record_albedo=None):
    """Yields (a, b, channel, amount) over first-bounce records a..b-1, a block and a channel
    at a time: amount (b - a,) float32 is each record's weight x albedo of the hit patch (or
    the record's own, record_albedo) x its source's power (a light) or emission (a
    triangle), in float32 since the records are as many as the gather's hits."""
    L = len(scene.lights)
    scales = light_scales(scene, light_scale)
    step = 1 << 21
    for a in range(0, len(w), step):
        b = min(a + step, len(w))
        sr = src[a:b]
        lt = sr < L
        for k in range(3):
            amount = np.empty(b - a, np.float32)
            if lt.any():
                amount[lt] = scales[sr[lt], k]
            amount[~lt] = emission[sr[~lt] - L, k]
            amount *= w[a:b]
            amount *= patch_albedo[patch[a:b], k] if record_albedo is None else record_albedo[a:b, k]
            yield a, b, k, amount


def record_light(src, w, patch, patch_albedo, scene, emission, light_scale, record_albedo=None):
    """(records, 3): each first-bounce record's own light (record_amounts), not summed."""
    out = np.empty((len(w), 3))
    for a, b, k, amount in record_amounts(src, w, patch, patch_albedo, scene, emission, light_scale, record_albedo):
        out[a:b, k] = amount
    return out


def first_bounce(rows, src, w, patch, patch_albedo, scene, emission, light_scale, n, record_albedo=None, out=None):
    """Sum over first-bounce records (record_amounts) into n rows: (n, 3); with out, added
    into it and returned."""
    out = np.zeros((n, 3)) if out is None else out
    for a, b, k, amount in record_amounts(src, w, patch, patch_albedo, scene, emission, light_scale, record_albedo):
        out[:, k] += np.bincount(rows[a:b], weights=amount, minlength=n)
    return out


def solve(tr, patches, scene, patch_albedo, emission, light_scale, tolerance, max_iterations, tracker=None):
    """The radiosity equation B = E + rho F B for every patch side, split as a renderer splits it.

    With S = 2 P sides (side i = 2 p + b, b = 1 the back), H_i = E_i / pi the light incident
    on side i and rho_i its albedo (rho_i and c_i are 0 on an inactive side, the inner face of
    a closed solid):

        H_i = D_i + I_i
        I_i = c_i + sum_j F_ij rho_j I_j                          (GMRES, _krylov)
        c_i = sky_i Le_sky + sum_j F_ij Le_j                      (emitters not sampled as lights)
              + emitters seen off mirrors and through glass       (tr.caustic_*)
              + sum_j F_ij rho_j D_j  over evenly lit sides j     (their mean direct light)
              + first bounce off uneven sides' hit points         (each point's own direct light)

    F_ij = hits_ij / rays_i is the fraction of side i's cosine-weighted gather rays that hit
    side j (tr.F_csr), sky_i the fraction that hit nothing (tr.sky). D_i is the direct light:
    the light objects (tr.light_side x power x colour x light_scale) and the sampled emitter
    triangles (tr.emit_*, next-event estimation balanced against the gather rays that hit
    them). Uneven sides (tr.uneven, partly shadowed or beside an emitter) pass on their hit
    points' own direct light (tr.X_*) instead of their mean D_j. Every row i of D_i, c_i and
    F is multiplied by tr.scale_i (1 / the part of side i no other surface presses).

    tr: Transport; patches: Patches; patch_albedo (P, 3); emission (T, 3); light_scale (L,);
    tolerance: the relative residual to stop at; tracker polled for cancel between products.
    Returns R (S, 3) reflected radiance rho H (the outgoing radiance is Le + R), H (S, 3),
    D (S, 3) (these three float32 where the iteration runs in it), Le_g (S, 3) the emission
    of triangles outside the sampled emitters, the number of products with F, and the
    residual reached."""
    S = 2 * patches.count
    F = tr.F_csr
    active = tr.active
    # direct light at the sides; every row of the transport scaled by tr.scale (a side
    # pressed in part against another surface takes its free part's mean)
    scale = tr.scale
    # the iteration's vectors, and the sums that make D and c, in float32 where the tolerance
    # is far above its rounding (every preset's): at the 1M-triangle level's 3.5 M sides each
    # is 40 MiB instead of 80
    work = np.float32 if tolerance >= FLOAT32_TOLERANCE else np.float64
    D = np.empty((S, 3), work)
    scales = light_scales(scene, light_scale)
    for k in range(3):
        D[:, k] = tr.light_side.T @ scales[:, k]
    spmv(tr.emit_rows, tr.emit_tri, tr.emit_w, emission, S, out=D)
    D *= scale[:, None]
    in_nee = np.zeros(len(scene.triangles), bool)
    in_nee[tr.emitter_tris] = True
    if np.any(emission[~in_nee] > 0):
        tri_of_side = np.repeat(patches.tri, 2)
        Le_g = emission[tri_of_side] * (~in_nee[tri_of_side])[:, None]
        del tri_of_side
    else:  # as in most scenes: a read-only view of zeros, not (sides, 3) of them
        Le_g = np.broadcast_to(np.zeros(3), (S, 3))
    # c: indirect light every side receives before any further bounce: the sky, emitters
    # outside the sampled set, and the first bounce off the gather rays' hit points, each hit
    # with its own direct light (a patch half over a lamp would otherwise leak its mean)
    c = np.empty((S, 3), work)
    np.multiply(tr.sky[:, None], scene.sky[None, :], out=c, casting="same_kind")
    if len(getattr(tr, "caustic_w", ())):
        # emitters seen off mirrors and through glass
        spmv(tr.caustic_rows, tr.caustic_tri, tr.caustic_w, emission, S, out=c)
    if np.any(Le_g > 0):
        c += F.product(Le_g, work)
    if len(tr.X_w):
        first_bounce(tr.X_rows, tr.X_src, tr.X_w, tr.X_patch, patch_albedo, scene, emission, light_scale, S, out=c)
    # evenly lit hit patches pass on their mean direct light
    even = np.repeat(patch_albedo.astype(work), 2, axis=0)
    even *= D
    even *= (~tr.uneven)[:, None]
    c += F.product(even, work)
    del even
    c *= (active * scale)[:, None]
    # I = c + F (rho I) by GMRES, then one Jacobi step whose change is the residual reported.
    # What the iteration keeps beside its vectors is float32 (the products with F run in
    # float32 already)
    area_side = (np.repeat(patches.area, 2) * active).astype(np.float32)
    # rho channels first, and one buffer for rho v, in the layout the products take
    rho_t = np.ascontiguousarray((np.repeat(patch_albedo, 2, axis=0) * active[:, None]).T, dtype=np.float32)
    scaled = np.empty_like(rho_t)
    weights = SideWeights(area_side, rho_t)

    def apply_A(v):
        if tracker is not None:  # a product at 100k patches takes 0.3 s: cancel between products
            tracker.check("solve")
        np.multiply(rho_t, v.T, out=scaled, casting="same_kind")
        out = F.product(scaled.T, work)
        out *= scale[:, None]
        return out

    I, it, residual = _krylov(apply_A, c, weights, tolerance, max_iterations, tracker)
    del c, weights
    # R, H and D come back in the iteration's type: they stay held until the corners are made
    H = I
    H += D
    del I
    R = np.repeat(patch_albedo.astype(work), 2, axis=0)
    R *= active[:, None]
    R *= H
    return R, H, D, Le_g, it, residual


# tolerances at least this run the iteration in float32 (solve)
FLOAT32_TOLERANCE = 1e-5
KRYLOV_RESTART = 20  # vectors kept per cycle, float32 (sides, 3) each
# ... and no more than fit in this many bytes, at least KRYLOV_FEWEST: at a million patches
# a vector is 40 MiB, and the 1M-triangle level's solve at draft takes 10 products with 4
# against 8 with 20, in about the same time
KRYLOV_BYTES, KRYLOV_FEWEST = 160 << 20, 4


class SideWeights:
    """The iteration's weights of each side and channel, made a channel at a time when asked
    rather than held ((sides, 3) each, 40 MiB at the 1M-triangle level): weight(k), area x
    albedo, weighs the residual; inner(k), the same but at least 1e-3 x area (a black side's
    light still counts), is the inner product's."""

    def __init__(self, area, albedo):
        """area (sides,), albedo (channels, sides)."""
        self.area, self.albedo = area, albedo
        self.channels = len(albedo)

    def weight(self, k):
        return self.area * self.albedo[k]

    def inner(self, k):
        return np.maximum(self.weight(k), 1e-3 * self.area)

    def weighted_sum(self, v):
        """sum over sides and channels of weight |v| (v (sides, channels)), in float64."""
        return float(sum(np.dot(self.weight(k), np.abs(v[:, k]).astype(np.float64)) for k in range(self.channels)))


def _weighted_dot(weights, u, v):
    """(channels,): sum over sides of inner u v per channel, summed in float64 whatever the
    vectors' type, a channel at a time (no (sides, 3) temporaries)."""
    return np.array([np.dot(np.multiply(weights.inner(k), u[:, k], dtype=np.float64), v[:, k].astype(np.float64))
                     for k in range(u.shape[1])])


def _add_scaled(z, a, v):
    """z += a v per channel, the product taken in float64 (a (channels,), v (sides, channels)
    float32): a channel at a time, without the (sides, 3) float64 product (2.5 x faster at
    878k sides)."""
    for k in range(z.shape[1]):
        z[:, k] += np.multiply(v[:, k], a[k], dtype=np.float64)


def _krylov(apply_A, c, weights, tolerance, max_iterations, tracker=None):
    """x = c + A x for a linear A with spectral radius < 1 (A v = F (rho v)).

    GMRES on (1 - A) x = c, one Krylov space per colour channel, the three sharing each
    product with A, in the inner product sum(inner * u * v) over sides. The Jacobi iteration
    x <- c + A x needs about log(tol) / log(rho_max) products (15 for the Cornell box at
    1e-4); GMRES picks the best combination of the same vectors, and needs 7 to 11 with the
    final step (and lands 7x closer to the exact answer). Each cycle ends with one Jacobi
    step, whose area x albedo weighted relative change is the residual reported: the
    stopping rule is the Jacobi iteration's, so a tolerance means the same for both.
    weights: SideWeights. Returns x, the number of products with A, the residual."""
    x = np.zeros_like(c)  # the iteration runs in c's type (float32 or float64)
    if not np.any(c):
        return x, 0, 0.0
    restart = min(KRYLOV_RESTART, max(KRYLOV_FEWEST, KRYLOV_BYTES // (4 * c.size)))
    r = c.copy()
    products = 0
    norm_c = np.sqrt(_weighted_dot(weights, c, c))
    while True:
        budget = max(1, min(restart, max_iterations - products - 1))
        # the cycle takes r over (its first basis vector) and adds its correction into x
        products += _gmres_cycle(apply_A, r, weights, tolerance * norm_c, budget, x)
        del r
        new = apply_A(x)
        new += c
        products += 1
        denom = weights.weighted_sum(new)
        x -= new
        residual = weights.weighted_sum(x) / denom if denom > 0 else 0.0
        x = new
        del new
        if tracker is not None:
            tracker.update("solve", min(1.0, np.log(max(residual, 1e-300)) / np.log(tolerance)))
            tracker.check("solve")
        if residual <= tolerance or products >= max_iterations:
            return x, products, residual
        # r = c - (x - A x)
        r = apply_A(x)
        r -= x
        r += c
        products += 1


def _gmres_cycle(apply_A, r, weights, tol_abs, m, x):
    """x += e with (1 - A) e ~ r from at most m products: Arnoldi (modified Gram-Schmidt)
    and Givens rotations, vectorised over the channels; stops once every channel's residual
    norm is below tol_abs. Returns the number of products. The basis is kept in float32:
    the products round to it anyway, and the cycle only has to reach the tolerance (1e-4 or
    so), far above its rounding. A float32 r becomes the first basis vector (its caller
    lets it go): each vector is 40 MiB at the 1M-triangle level."""
    C = r.shape[1]

    def dot(u, v):
        return _weighted_dot(weights, u, v)

    beta = np.sqrt(dot(r, r))
    if np.all(beta <= tol_abs):
        return 0

    def safe(v):
        return np.where(v > 0, v, 1.0)

    if r.dtype == np.float32:
        V = [np.divide(r, safe(beta), out=r, casting="same_kind")]
    else:
        V = [(r / safe(beta)).astype(np.float32)]
    del r
    H = np.zeros((C, m + 1, m))
    cs, sn = np.zeros((C, m)), np.zeros((C, m))
    g = np.zeros((C, m + 1))
    g[:, 0] = beta
    j = 0
    for j in range(m):
        z = apply_A(V[j])
        np.subtract(V[j], z, out=z)
        for i in range(j + 1):
            h = dot(z, V[i])
            H[:, i, j] = h
            _add_scaled(z, -h, V[i])
        hn = np.sqrt(dot(z, z))
        H[:, j + 1, j] = hn
        z /= safe(hn)
        V.append(z.astype(np.float32, copy=False))
        del z
        for i in range(j):  # the earlier rotations, on the new column
            a, b = H[:, i, j].copy(), H[:, i + 1, j].copy()
            H[:, i, j] = cs[:, i] * a + sn[:, i] * b
            H[:, i + 1, j] = -sn[:, i] * a + cs[:, i] * b
        a, b = H[:, j, j], H[:, j + 1, j]
        rr = np.hypot(a, b)
        cs[:, j] = np.where(rr > 0, a / safe(rr), 1.0)
        sn[:, j] = np.where(rr > 0, b / safe(rr), 0.0)
        H[:, j, j], H[:, j + 1, j] = rr, 0.0
        g[:, j + 1] = -sn[:, j] * g[:, j]
        g[:, j] = cs[:, j] * g[:, j]
        if np.all(np.abs(g[:, j + 1]) <= tol_abs):
            break
    k = j + 1
    y = np.zeros((C, k))
    for i in range(k - 1, -1, -1):  # back substitution, all channels at once
        d = H[:, i, i]
        rest = g[:, i] - np.sum(H[:, i, i + 1:k] * y[:, i + 1:k], 1)
        y[:, i] = np.where(d != 0, rest / np.where(d != 0, d, 1.0), 0.0)
    for i in range(k):
        _add_scaled(x, y[:, i], V[i])
    return k
