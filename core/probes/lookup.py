"""Light from probes at points between them: what an engine does for a moving object."""
import numpy as np

from . import sh

NEAREST = 4   # probes blended per point
CHUNK = 4096  # points per distance block


def probe_irradiance(positions, coefficients, inside, points, normals, nearest=NEAREST):
    """(n, 3) irradiance E at points (n, 3) with unit normals (n, 3): the coefficients (N, 9,
    3) of the `nearest` probes at positions (N, 3) not flagged inside, blended by inverse
    squared distance; zero where no probe is valid."""
    x = np.asarray(points, np.float64).reshape(-1, 3)
    n = np.asarray(normals, np.float64).reshape(-1, 3)
    ok = np.flatnonzero(~np.asarray(inside, bool))
    out = np.zeros((len(x), 3))
    if not len(ok) or not len(x):
        return out
    pos = np.asarray(positions, np.float64)[ok]
    c = np.asarray(coefficients, np.float64)[ok]
    k = min(int(nearest), len(ok))
    for a in range(0, len(x), CHUNK):
        b = min(a + CHUNK, len(x))
        d2 = ((x[a:b, None, :] - pos[None]) ** 2).sum(-1)
        near = np.argpartition(d2, k - 1, axis=1)[:, :k] if k < len(ok) else np.broadcast_to(np.arange(k), (b - a, k))
        w = 1.0 / (np.take_along_axis(d2, near, 1) + 1e-12)
        w /= w.sum(1, keepdims=True)
        blended = np.einsum("pk,pkjc->pjc", w, c[near])
        out[a:b] = sh.irradiance(blended, n[a:b])
    return np.maximum(out, 0.0)
