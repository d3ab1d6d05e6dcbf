"""Where probes go: a grid over a box, or over a Blender Light Probe Volume's."""
import numpy as np


def box_points(lo, hi, resolution):
    """(nx ny nz, 3) cell centres of a resolution (nx, ny, nz) grid over the box lo..hi,
    x fastest."""
    res = _checked(resolution)
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite(lo)) or not np.all(np.isfinite(hi)) \
            or np.any(hi < lo):
        raise ValueError(f"a probe box needs finite corners with min <= max, got {lo.tolist()} and {hi.tolist()}")
    f = _unit_grid(res)
    return lo + f * (hi - lo)


def volume_points(matrix, resolution):
    """(nx ny nz, 3) world points of a probe volume: the cell centres of a resolution grid
    over the object's cube -1..1, through its 4 x 4 world matrix (location, rotation,
    scale)."""
    res = _checked(resolution)
    m = np.asarray(matrix, np.float64)
    if m.shape != (4, 4) or not np.all(np.isfinite(m)):
        raise ValueError("a probe volume's matrix must be a finite 4 x 4")
    local = 2 * _unit_grid(res) - 1
    return local @ m[:3, :3].T + m[:3, 3]


def _unit_grid(res):
    axes = [(np.arange(n) + 0.5) / n for n in res]
    z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    return np.stack([x.ravel(), y.ravel(), z.ravel()], 1)


MAX_PROBES = 1 << 20


def _checked(resolution):
    res = [int(n) for n in resolution]
    if len(res) != 3 or min(res) < 1:
        raise ValueError(f"a probe grid needs at least one probe along each axis, got {list(resolution)}")
    if np.prod(res) > MAX_PROBES:
        raise ValueError(f"{np.prod(res):,} probes is more than {MAX_PROBES:,}: lower the grid's resolution")
    return res
