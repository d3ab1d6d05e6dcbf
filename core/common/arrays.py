"""Small NumPy helpers for per-ray arrays, written for speed with two worker threads: their
copies and sums run in loops that release the GIL (np.repeat and einsum hold it), and none
goes through BLAS (OpenBLAS would start threads of its own beside the workers)."""
import numpy as np


def repeat_rows(a, k):
    """Each row of a repeated k times, like np.repeat(a, k, axis=0)."""
    return np.broadcast_to(a[:, None], (len(a), k) + a.shape[1:]).reshape((-1,) + a.shape[1:])


def tile_range(k, times):
    """0..k-1 repeated `times` times, like np.tile(np.arange(k), times)."""
    return np.broadcast_to(np.arange(k), (times, k)).reshape(-1)


def row_dot(a, b):
    """Row-wise dot products (n,) of two (n, 3) arrays (faster than einsum, which also
    holds the GIL)."""
    p = a * b
    out = p[:, 0] + p[:, 1]
    out += p[:, 2]
    return out


def distinct_keys(key, inverse=None):
    """(sorted distinct keys, how often each occurs), and with inverse (indices into key)
    each of those keys' position among the distinct ones. What np.unique returns, from a
    value sort and a binary search: NumPy's argsort, which np.unique uses for the inverse,
    is much slower than its sort."""
    sk = np.sort(key)
    first = np.empty(len(sk), bool)
    first[:1] = True
    np.not_equal(sk[1:], sk[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    uk = sk[starts]
    counts = np.diff(np.append(starts, len(sk)))
    if inverse is None:
        return uk, counts
    return uk, counts, np.searchsorted(uk, key if inverse is True else key[inverse])


def distinct_per_row(a):
    """For a 2-d array: (row, value, count) of each distinct value within each row, ordered
    by row and then value. Sorting each row on its own is O(n log row length), faster
    than sorting (row, value) keys of the whole array."""
    sk = np.sort(a, axis=1)
    first = np.empty(sk.shape, bool)
    first[:, :1] = True
    np.not_equal(sk[:, 1:], sk[:, :-1], out=first[:, 1:])
    starts = np.flatnonzero(first)
    counts = np.diff(np.append(starts, sk.size))
    return starts // a.shape[1], sk.reshape(-1)[starts], counts


def row_ids(rows):
    """Each row's index among the distinct rows of a 2-d integer array, in their
    lexicographic order: np.unique(rows, axis=0, return_inverse=True)'s inverse. The columns
    are packed into one int64 key while their ranges allow, and the key ranked down to its
    distinct values when they do not: at a million triangles np.unique's row sort takes
    seconds, this a fraction."""
    rows = np.asarray(rows)
    if not len(rows) or rows.shape[1] == 0:
        return np.zeros(len(rows), np.int64)
    key = np.zeros(len(rows), np.int64)
    span = 1
    for c in range(rows.shape[1]):
        col = rows[:, c].astype(np.int64)
        low = int(col.min())
        width = int(col.max()) - low + 1
        if span * width >= 2 ** 62:
            key = np.unique(key, return_inverse=True)[1].reshape(-1).astype(np.int64)
            span = int(key.max()) + 1
            if span * width >= 2 ** 62:  # a column too wide to pack beside any other
                return np.unique(rows, axis=0, return_inverse=True)[1].reshape(-1).astype(np.int64)
        key = key * width + (col - low)
        span *= width
    return np.unique(key, return_inverse=True)[1].reshape(-1).astype(np.int64)
