"""Low-discrepancy sample sequences with a random shift per group (Cranley-Patterson)."""
import numpy as np
from numpy.lib.stride_tricks import sliding_window_view


def _kronecker_alpha(d):
    # R_d sequence: g is the positive root of x^(d+1) = x + 1; alpha_k = g^-k
    g = 2.0
    for _ in range(60):
        g -= (g ** (d + 1) - g - 1) / ((d + 1) * g ** d - 1)
    return np.array([g ** -(k + 1) for k in range(d)]) % 1.0


def lattice_points(dims, count, first=None):
    """The R_d lattice's points 0..count-1, unshifted, in its first `first` dimensions (all
    by default): (count, first) float64."""
    x = np.arange(count, dtype=np.float64)[:, None] * _kronecker_alpha(dims)[None, :first]
    x -= np.floor(x)  # what % 1.0 gives, without its costly fmod per number
    return x


class OffsetLattice:
    """Samples of group s are the lattice points offset[s] + m, m = 0, 1, ...: the same as a
    Cranley-Patterson shift by frac(offset[s] alpha), i.e. a shift drawn from PERIOD lattice
    points instead of from the whole cube. What a sample turns into (a point on a triangle,
    a direction) is then worked out once per lattice point, in a table every bake shares,
    and a group's samples are a run of that table's rows. The shift being one of 2^17
    evenly spread points leaves the estimate biased by the lattice's own error over that
    many points, far below the sampling noise of a few hundred samples. Give each block of
    dimensions with a purpose of its own (where a ray starts, its direction, a light
    sample) an OffsetLattice of its own: blocks read at one offset are tied to each other
    the same way in every group, so their errors no longer average out across groups."""

    PERIOD = 1 << 17

    def __init__(self, n_groups, rng):
        self.offset = rng.integers(0, self.PERIOD, n_groups).astype(np.int32)

    def runs(self, table, groups, m0, m1, axis=0):
        """The entries of a 2-d table for samples m0..m1-1 of every group, copied a run at a
        time (each group's rows are consecutive, so through a sliding window view the copy
        is one block per group, faster than a take of every row). axis 0: table
        (rows, c) gives (groups, m1 - m0, c); axis 1: table (c, rows) gives (c, groups, m1 - m0)."""
        first = self.offset[groups] + m0
        if axis == 0:
            return sliding_window_view(table, (m1 - m0, table.shape[1]))[:, 0][first]
        return sliding_window_view(table, m1 - m0, axis=1)[:, first]

    @classmethod
    def length(cls, m_max):
        """Rows a table needs for samples 0..m_max-1 (rounded up, so tables are shared)."""
        return cls.PERIOD + -(-max(int(m_max), 1) // 1024) * 1024


class ShiftedLattice:
    """Sample m of group s in [0, 1)^d: frac(shift[s] + m * alpha). Stratifies each group's
    samples like a lattice, while the random shift keeps the estimate unbiased."""

    def __init__(self, n_groups, dims, rng):
        self.alpha = _kronecker_alpha(dims)
        self.shift = rng.random((n_groups, dims)).astype(np.float32)
        self._base = np.zeros((0, dims), np.float32)

    def _table(self, m_max):
        # the table a caller gets holds its m_max even when another thread swaps in a smaller one
        base = self._base
        if len(base) <= m_max:
            base = lattice_points(len(self.alpha), max(m_max + 1, 2 * len(base))).astype(np.float32)
            self._base = base
        return base

    def prepare(self, m_max):
        """Make the unshifted samples 0..m_max-1 now, so that worker threads only read them."""
        self._table(m_max)

    def __call__(self, groups, m, dims=slice(None)):
        base = self._table(int(m.max()) if len(m) else 0)
        x = self.shift[groups, dims] + base[m, dims]
        x -= np.floor(x)
        return x


class PaddedLattice:
    """Like ShiftedLattice, but each block of dimensions (blocks: their sizes) is its own
    low-dimensional Kronecker lattice, the blocks joined by a fixed random permutation of
    the sample index (padding). The 2-d projections of one high-dimensional R_d lattice lie
    near a line (R_10's first pair is worse than random for a disk: RMS 0.051 vs 0.041 at 64
    points, R_2 0.015), so a direction or a point on a light wants a lattice of its own.
    Only samples 0..n-1 exist; the random shift per group and dimension keeps it unbiased."""

    def __init__(self, n_groups, blocks, n, rng):
        cols = []
        for k, d in enumerate(blocks):
            base = lattice_points(d, n)
            cols.append(base if k == 0 else base[rng.permutation(n)])
        self._base = np.concatenate(cols, 1).astype(np.float32)
        self.shift = rng.random((n_groups, self._base.shape[1])).astype(np.float32)

    def columns(self, groups, m1, cols):
        """Samples 0..m1-1 of every group, (groups, m1, len(cols)), of the dimensions cols
        (a list) only: what is not needed for every sample is not made for every sample."""
        x = self.shift[np.ix_(groups, cols)][:, None, :] + self._base[None, :m1][..., cols]
        x -= np.floor(x)
        return x

    def __call__(self, groups, m, dims=slice(None)):
        x = self.shift[groups, dims] + self._base[m, dims]
        x -= np.floor(x)
        return x


def hashed_uniform(key, stream):
    """(n,) numbers in [0, 1) from a 64-bit mix (splitmix64) of each integer key and the
    stream number: the same key and stream give the same number on any thread, in any
    chunk, for random choices that must not depend on how the work was split."""
    key = np.asarray(key).astype(np.uint64)
    with np.errstate(over="ignore"):
        z = key * np.uint64(0x9E3779B97F4A7C15) + np.uint64(stream + 1) * np.uint64(0xD1B54A32D192ED03)
        z ^= z >> np.uint64(30)
        z *= np.uint64(0xBF58476D1CE4E5B9)
        z ^= z >> np.uint64(27)
        z *= np.uint64(0x94D049BB133111EB)
        z ^= z >> np.uint64(31)
    return (z >> np.uint64(11)).astype(np.float64) * (1.0 / 2 ** 53)
