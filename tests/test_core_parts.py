"""The core's inner parts against independent answers: the solver against a dense solve, the
patch lookup against the patches' own corners, the distinct-key count against np.unique,
the cosine directions against their distribution, the thread pool's error handling."""
import os
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

import core
import core.common.memory
import core.radiosity.reconstruct as reconstruct_module
import core.radiosity.solve as solve_module
from core.common.arrays import distinct_keys, distinct_per_row, row_ids
from core.common.emitters import _points_around, point_triangle_distance
from core.common.memory import PeakMemory, release_free
from core.common.parallel import run_chunks
from core.common.progress import Tracker
from core.common.sequences import OffsetLattice, _kronecker_alpha, lattice_points
from core.common.topology import border_vertices
from core.common.warps import cosine_directions
from core.radiosity.patches import Patches
from core.radiosity.reconstruct import LONE_RATIO, LONE_SHARE, crease_blocks, lone_rays_capped, side_albedo
from core.radiosity.solve import CSR, PiecesCSR, SideWeights, _krylov
from core.radiosity.transport import _gather_tables
from tests.support.shapes import box

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def random_transport(n=300, seed=0, radius=0.9):
    """A sparse non-negative A = F diag(rho) with spectral radius `radius`, as CSR rows."""
    rng = np.random.default_rng(seed)
    rows = np.repeat(np.arange(n), 12)
    cols = rng.integers(0, n, len(rows))
    w = rng.random(len(rows))
    dense = np.zeros((n, n))
    np.add.at(dense, (rows, cols), w)
    dense *= radius / np.max(np.abs(np.linalg.eigvals(dense)))
    r, c = np.nonzero(dense)
    return CSR([r.astype(np.int32), c.astype(np.int32), dense[r, c].astype(np.float32)], n), dense, rng


@pytest.mark.parametrize("radius", [0.5, 0.9, 0.99])
def test_krylov_solves_the_radiosity_system(radius):
    F, dense, rng = random_transport(radius=radius)
    n = len(dense)
    c = rng.random((n, 3))
    c[:, 2] = 0.0  # a black channel stays black
    weights = SideWeights(np.ones(n), np.ones((3, n)))
    x, products, residual = _krylov(lambda v: F @ v, c, weights, 1e-7, 1000)
    exact = np.linalg.solve(np.eye(n) - dense.astype(np.float32).astype(np.float64), c)
    assert residual <= 1e-7
    np.testing.assert_allclose(x, exact, rtol=1e-5, atol=1e-12)
    assert np.all(x[:, 2] == 0)
    # far fewer products than the Neumann series would need to reach the same residual
    assert products < np.log(1e-7) / np.log(radius)


def test_krylov_respects_the_iteration_cap():
    F, dense, rng = random_transport(radius=0.99)
    c = rng.random((len(dense), 3))
    weights = SideWeights(np.ones(len(c)), np.ones((3, len(c))))
    x, products, residual = _krylov(lambda v: F @ v, c, weights, 1e-12, 5)
    assert products <= 6 and residual > 1e-12


@pytest.mark.parametrize("basis_bytes", [None, 1])
def test_krylov_in_float32_reaches_the_tolerance(monkeypatch, basis_bytes):
    # the presets' iteration: float32 vectors and products, and with a basis capped by
    # bytes (1 byte: the fewest vectors, KRYLOV_FEWEST) as at a million patches
    if basis_bytes is not None:
        monkeypatch.setattr(solve_module, "KRYLOV_BYTES", basis_bytes)
    F, dense, rng = random_transport(radius=0.9)
    n = len(dense)
    c = rng.random((n, 3)).astype(np.float32)
    weights = SideWeights(np.ones(n, np.float32), np.ones((3, n), np.float32))
    x, products, residual = _krylov(lambda v: F.product(v, np.float32), c, weights, 1e-5, 1000)
    exact = np.linalg.solve(np.eye(n) - dense.astype(np.float32).astype(np.float64), c.astype(np.float64))
    assert x.dtype == np.float32
    assert residual <= 1e-5
    np.testing.assert_allclose(x, exact, rtol=1e-4)
    # the float32 iterate is as close as the float64 one at the same tolerance
    x64, _, _ = _krylov(lambda v: F @ v, c.astype(np.float64), weights, 1e-5, 1000)
    assert np.max(np.abs(x - exact)) <= 4 * np.max(np.abs(x64 - exact)) + 1e-5 * np.max(np.abs(exact))


def test_pieces_product_in_float32_agrees_with_float64(monkeypatch):
    # the products on two threads, each summing into its own float32 result
    monkeypatch.setattr(PiecesCSR, "PARALLEL_MIN", 0)
    rng = np.random.default_rng(5)
    n, pieces = 2000, []
    for _ in range(4):  # rows repeat across pieces, as the gather's chunks make them
        rows = np.sort(rng.integers(0, n, 20000))
        pieces.append(CSR([rows.astype(np.int32), rng.integers(0, n, 20000).astype(np.int32),
                           rng.integers(1, 5, 20000).astype(np.float64)], n, unit=1 / 64))
    F = PiecesCSR(pieces, n, threads=2)
    x = rng.random((n, 3))
    y32, y64 = F.product(x, np.float32), F @ x
    assert y32.dtype == np.float32 and y64.dtype == np.float64
    dense = np.zeros((n, n))
    for p in pieces:
        rows = np.repeat(p.rows_present, np.diff(np.append(p.starts, len(p.w))))
        np.add.at(dense, (rows, p.cols), p.w / 64)
    np.testing.assert_allclose(y64, dense @ x.astype(np.float32), rtol=1e-5)
    np.testing.assert_allclose(y32, y64, rtol=1e-6)


def test_crease_blocks_cover_every_record_in_whole_runs(monkeypatch):
    monkeypatch.setattr(reconstruct_module, "SPMV_BLOCK", 50)
    rng = np.random.default_rng(2)
    corners = rng.permutation(400)[:150].astype(np.int32)  # runs in any corner order
    lengths = rng.integers(0, 40, len(corners)).astype(np.int32)  # empty runs too
    k = np.zeros(400, np.int32)
    k[corners] = rng.choice([128, 341], len(corners))
    tr = SimpleNamespace(cg_run_corner=corners, cg_run_len=lengths, crease_k=k)
    ends = np.cumsum(lengths)
    got_rows, got_share, last = [], [], 0
    for a, b, rows, per_hit in crease_blocks(tr):
        assert a == last and b > a and len(rows) == b - a == len(per_hit)
        assert b in ends  # a block ends where a run does
        assert b - a <= 50 + lengths.max()
        got_rows.append(rows)
        got_share.append(per_hit)
        last = b
    assert last == ends[-1]
    rows = np.repeat(corners, lengths)
    np.testing.assert_array_equal(np.concatenate(got_rows), rows)
    np.testing.assert_allclose(np.concatenate(got_share), 1.0 / k[rows])
    assert list(crease_blocks(SimpleNamespace(cg_run_corner=corners[:0], cg_run_len=lengths[:0], crease_k=k))) == []


def test_side_albedo_is_zero_where_no_light_arrives():
    H = np.array([[1.0, 0.0, 1e-30], [0.0, 0.0, 0.0]], np.float32)
    R = np.array([[0.5, 0.0, 2e-31], [0.0, 0.0, 0.0]], np.float32)
    rho = side_albedo(R, H)
    assert rho.dtype == np.float32 and np.all(np.isfinite(rho))
    np.testing.assert_allclose(rho, [[0.5, 0.0, 0.2], [0.0, 0.0, 0.0]], rtol=1e-6)


def test_patch_lookup_finds_the_patch_that_holds_the_point():
    v, t = box((0, 0, 0), (1, 2, 3), n=1)
    emission = np.zeros((len(t), 3))
    emission[0] = 1.0
    scene = core.Scene(v, t, np.full((len(t), 3), 0.5), emission)
    patches = Patches(scene, 0.23)
    rng = np.random.default_rng(1)
    m = 20000
    tri = rng.integers(0, len(t), m)
    uv = rng.random((m, 2)).astype(np.float32)
    fold = uv.sum(1) > 1
    uv[fold] = 1 - uv[fold]
    uv[:50] = 0  # triangle corners and edges, where rounding decides
    uv[50:100, 1] = 1 - uv[50:100, 0]
    p = patches.locate(tri, uv[:, 0], uv[:, 1])
    assert np.all(patches.tri[p] == tri)
    # barycentric coordinates of each point within its patch's (u, v) triangle: all >= 0
    a, b, c = (patches.uv[p, k].astype(np.float64) for k in range(3))
    e1, e2, d = b - a, c - a, uv - a
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    s = (d[:, 0] * e2[:, 1] - d[:, 1] * e2[:, 0]) / det
    r = (e1[:, 0] * d[:, 1] - e1[:, 1] * d[:, 0]) / det
    assert np.all(s >= -1e-5) and np.all(r >= -1e-5) and np.all(s + r <= 1 + 1e-5)


def test_distinct_keys_match_numpy_unique():
    key = np.random.default_rng(2).integers(0, 500, 10000)
    uk, counts, inv = distinct_keys(key, True)
    ref_uk, ref_inv, ref_counts = np.unique(key, return_inverse=True, return_counts=True)
    np.testing.assert_array_equal(uk, ref_uk)
    np.testing.assert_array_equal(counts, ref_counts)
    np.testing.assert_array_equal(inv, ref_inv)
    some = np.arange(0, 10000, 7)
    np.testing.assert_array_equal(distinct_keys(key, some)[2], ref_inv[some])


def test_distinct_per_row_matches_numpy_unique_row_by_row():
    a = np.random.default_rng(5).integers(0, 40, (30, 64)).astype(np.int32)
    a[3] = 7  # a row of one value
    row, value, count = distinct_per_row(a)
    for r in range(len(a)):
        ref_v, ref_c = np.unique(a[r], return_counts=True)
        np.testing.assert_array_equal(value[row == r], ref_v)
        np.testing.assert_array_equal(count[row == r], ref_c)
    assert np.all(np.diff(row) >= 0)


@pytest.mark.parametrize("spans", [(3_000_000, 20001, 20001, 20001, 2, 2), (10, 2 ** 41, 2 ** 41), (1,),
                                   (3, 2 ** 63 - 1)])
def test_row_ids_match_numpy_unique_over_rows(spans):
    # columns whose ranges overflow one int64 key when packed together, and one of one value
    rng = np.random.default_rng(8)
    rows = np.stack([rng.integers(-(s // 2), s - s // 2, 5000) for s in spans], 1)
    rows[100:200] = rows[0]  # repeated rows
    ref = np.unique(rows, axis=0, return_inverse=True)[1].reshape(-1)
    np.testing.assert_array_equal(row_ids(rows), ref)


def test_border_vertices_are_those_of_edges_one_triangle_has():
    # a sheet of 4 x 4 quads: its rim is open, its inside closed; then a random soup
    ij = np.arange(25).reshape(5, 5)
    a, b, c, d = ij[:-1, :-1].ravel(), ij[:-1, 1:].ravel(), ij[1:, :-1].ravel(), ij[1:, 1:].ravel()
    sheet = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    rim = np.zeros((5, 5), bool)
    rim[[0, -1], :] = rim[:, [0, -1]] = True
    np.testing.assert_array_equal(border_vertices(sheet, 25), rim.ravel())
    tris = np.random.default_rng(4).integers(0, 60, (200, 3))
    e = np.sort(np.stack([tris, np.roll(tris, -1, axis=1)], -1).reshape(-1, 2), axis=1)
    edges, count = np.unique(e, axis=0, return_counts=True)
    ref = np.zeros(70, bool)
    ref[edges[count == 1].reshape(-1)] = True
    np.testing.assert_array_equal(border_vertices(tris, 70), ref)


def test_points_around_an_emitter_are_those_within_their_own_reach_of_its_box():
    # reaches over four octaves: each point is held to its own, whatever the largest is
    rng = np.random.default_rng(6)
    s = SimpleNamespace(vertices=rng.random((30, 3)) * 10, triangles=rng.integers(0, 30, (10, 3)))  # what it reads
    centre = rng.random((4000, 3)) * 12 - 1
    reach = 0.05 * 2.0 ** rng.integers(0, 4, 4000) * (1 + rng.random(4000))
    tris = np.arange(10)
    found = dict((int(t), k) for t, k in _points_around(s, centre, tris, reach))
    for t in tris:
        p = s.vertices[s.triangles[t]]
        off = np.maximum(np.maximum(p.min(0) - centre, centre - p.max(0)), 0)
        ref = np.flatnonzero(np.all(off <= reach[:, None], axis=1))
        np.testing.assert_array_equal(found.get(int(t), np.zeros(0, np.int64)), ref)
        # every point within its reach of the triangle itself is among them
        close = np.flatnonzero(point_triangle_distance(centre, *p) < reach)
        assert np.isin(close, ref).all()
    assert sum(len(k) for k in found.values()) > 0


def test_emitter_plane_samples_are_uniform_over_the_emitters():
    """Emitters.sample_plane: a triangle picked by its share of the power, a point uniform
    over it (mean barycentric 1/3, inside), that triangle's normal and area pdf."""
    from core.common.emitters import Emitters
    v, t = box((0, 0, 0), (1, 2, 3), n=1)
    emission = np.zeros((len(t), 3))
    emission[0], emission[5], emission[7] = 1.0, 3.0, (0.5, 2.0, 0.0)
    scene = core.Scene(v, t, np.full((len(t), 3), 0.5), emission)
    em = Emitters(scene)
    u = np.random.default_rng(6).random((200000, 2))
    k, y, nT, apdf = em.sample_plane(scene, u)
    tri = em.tris[k]
    share = np.bincount(k, minlength=len(em)) / len(k)
    np.testing.assert_allclose(share, em.prob[em.tris], atol=4e-3)
    np.testing.assert_allclose(nT.T, scene.normal[tri], atol=1e-6)
    np.testing.assert_allclose(apdf, em.area_pdf[tri], rtol=1e-6)
    p = scene.vertices[scene.triangles[tri]]
    e1, e2, d = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], y.T - p[:, 0]
    # barycentric (s, r) of each point: inside, and 1/3 on average per triangle
    g11, g12, g22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    d1, d2 = (d * e1).sum(1), (d * e2).sum(1)
    det = g11 * g22 - g12 * g12
    sb, rb = (g22 * d1 - g12 * d2) / det, (g11 * d2 - g12 * d1) / det
    assert sb.min() > -1e-5 and rb.min() > -1e-5 and (sb + rb).max() < 1 + 1e-5
    assert np.abs((d * scene.normal[tri]).sum(1)).max() < 1e-5  # in the plane
    for j in range(len(em)):
        assert abs(sb[k == j].mean() - 1 / 3) < 0.01 and abs(rb[k == j].mean() - 1 / 3) < 0.01


def test_cosine_directions_are_cosine_distributed():
    rng = np.random.default_rng(3)
    n = rng.normal(size=(200000, 3))
    n[:3] = [(0, 0, 1), (0, 0, -1), (0, -1, 0)]  # the frame's special cases
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    d, cz = cosine_directions(n, rng.random(len(n)), rng.random(len(n)))
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1, atol=1e-5)
    np.testing.assert_allclose(np.einsum("ij,ij->i", d, n), cz, atol=1e-5)
    assert cz.min() >= 0
    # E[cos] = 2/3 and E[cos^2] = 1/2 for a cosine-weighted hemisphere
    assert abs(cz.mean() - 2 / 3) < 3e-3 and abs((cz ** 2).mean() - 0.5) < 3e-3
    # no preferred azimuth: the tangential part averages out
    assert np.abs((d - cz[:, None] * n).mean(0)).max() < 5e-3


def test_offset_lattice_runs_are_shifted_lattices():
    """A group's run of table rows is its samples m0..m1-1 of the R_d lattice shifted by
    frac(offset alpha), whichever layout the table has."""
    lat = OffsetLattice(40, np.random.default_rng(4))
    assert lat.offset.min() >= 0 and lat.offset.max() < OffsetLattice.PERIOD
    table = lattice_points(10, OffsetLattice.length(64))
    groups = np.array([0, 7, 39, 7])
    got = lat.runs(table, groups, 5, 37)
    alpha = _kronecker_alpha(10)
    shift = (lat.offset[groups, None] * alpha) % 1.0
    want = (shift[:, None, :] + (np.arange(5, 37)[:, None] * alpha) % 1.0) % 1.0
    wrap = np.abs(got - want)
    np.testing.assert_allclose(np.minimum(wrap, 1 - wrap), 0, atol=1e-8)
    np.testing.assert_array_equal(lat.runs(np.ascontiguousarray(table.T), groups, 5, 37, axis=1),
                                  got.transpose(2, 0, 1))


def test_gather_tables_start_on_the_triangle_and_point_cosine_weighted():
    start, way = _gather_tables(OffsetLattice.length(768))
    r1, r2 = start[:, 0], start[:, 1]
    assert r1.min() >= 0 and r2.min() >= 0 and (r1 + r2).max() <= 1 + 1e-6
    np.testing.assert_array_equal(start[:, 2], 1)
    # uniform over the triangle: mean barycentric 1/3 each
    assert abs(r1.mean() - 1 / 3) < 1e-3 and abs(r2.mean() - 1 / 3) < 1e-3
    np.testing.assert_allclose(np.linalg.norm(way, axis=1), 1, atol=1e-5)
    cz = way[:, 2]
    assert cz.min() >= 0 and abs(cz.mean() - 2 / 3) < 1e-3 and abs((cz ** 2).mean() - 0.5) < 1e-3
    assert np.abs(way[:, :2].mean(0)).max() < 1e-3


def test_run_chunks_returns_in_order_and_passes_errors_on():
    tracker = Tracker()
    assert run_chunks(list(range(20)), lambda k: k * k, 2, tracker, "x") == [k * k for k in range(20)]

    def fails(k):
        if k == 7:
            raise ValueError("chunk 7")
        return k

    with pytest.raises(ValueError, match="chunk 7"):
        run_chunks(list(range(20)), fails, 2, tracker, "x")


def test_peak_memory_sees_a_freed_allocation_of_known_size():
    with PeakMemory() as m:
        block = np.ones(25_000_000)  # 200 MB, every page written
        del block
    assert 190e6 <= m.bytes <= 260e6
    with PeakMemory() as m:
        pass
    assert m.bytes < 30e6  # the mark was reset: the block above is not counted again


FRAGMENTS = """
import sys
import numpy as np
from core.common.memory import _status_kib, release_free
warm = np.ones(400_000); del warm  # glibc now serves pieces this size from its heap
(start,) = _status_kib("VmRSS")
parts, keep = [], []
for _ in range(250):
    parts.append(np.ones(390_000))  # 780 MB in 3.1 MB pieces
    keep.append(np.ones(2000))      # small survivors pin the heap above each piece
del parts
if sys.argv[1] == "trim":
    release_free()
(now,) = _status_kib("VmRSS")
print((now - start) * 1024)
"""


@pytest.mark.slow
def test_freed_chunks_go_back_to_the_system():
    # the bake's merge frees many chunk results while it fills their merged copy
    if core.common.memory._trim is None:
        pytest.skip("not glibc: no malloc_trim")
    kept = {}
    for how in ("keep", "trim"):
        out = subprocess.run([sys.executable, "-c", FRAGMENTS, how], cwd=ROOT, capture_output=True, text=True,
                             check=True)
        kept[how] = int(out.stdout.split()[-1])
    if kept["keep"] < 500e6:
        pytest.skip("this malloc returns such pieces by itself")
    assert kept["trim"] < 50e6


def test_bake_peak_stays_under_its_estimate():
    v, t = box((0, 0, 0), (1, 1, 1))
    scene = core.Scene(v, t, np.full((len(t), 3), 0.5), np.ones((len(t), 3)))
    release_free()  # what earlier tests freed would otherwise be reused uncounted
    r = core.bake(scene, "medium", target_patches=4000)
    need = core.estimate_bytes(r.stats["patches"], len(t), 0, core.BakeSettings.from_quality("medium"))
    assert 0 < r.stats["peak_bytes"] < need


def test_stats_count_every_ray_embree_traces(monkeypatch):
    # the bench's rays/s divides this count by wall time: it must be the rays really cast
    import core.common.rays
    cast = []
    for name in ("intersect", "visible"):
        real = getattr(core.common.rays.RayCaster, name)

        def counted(self, origins, *a, _real=real, **k):
            cast.append(len(origins))
            return _real(self, origins, *a, **k)
        monkeypatch.setattr(core.common.rays.RayCaster, name, counted)
    v, t = box((0, 0, 0), (1, 1, 1))
    albedo = np.full((len(t), 3), 0.6)
    emission = np.zeros((len(t), 3))
    emission[:2] = 5.0  # one face glows, so every kind of ray is cast
    lights = [core.PointLight((0.5, 0.5, 0.8), 20.0), core.AreaLight((0.3, 0.5, 0.9), (0.2, 0, 0), (0, 0.2, 0), 30.0)]
    r = core.bake(core.Scene(v, t, albedo, emission, lights=lights), "draft")
    assert r.stats["rays"] == sum(cast) > 0


@pytest.mark.parametrize("parallel", [False, True])
@pytest.mark.parametrize("counts", [None, 200, 700])
def test_pieces_product_matches_a_dense_product(parallel, counts, monkeypatch):
    # the gather's chunks stay separate pieces, sorted by row, whose rows repeat across them
    # (the probe pass and the rest); the product adds them up, on two threads when large.
    # counts: the entries are whole hit counts of rays worth 1 / counts each, as the gather
    # makes them, kept in one byte up to 255 and two above
    from core.radiosity.solve import PiecesCSR
    monkeypatch.setattr(CSR, "BLOCK", 1000)  # several blocks per piece
    monkeypatch.setattr(PiecesCSR, "PARALLEL_MIN", 0 if parallel else 1 << 40)
    rng = np.random.default_rng(3)
    n = 500
    dense = np.zeros((n, n))
    pieces = []
    for _ in range(7):
        rows = np.sort(rng.integers(0, n, 4000))
        cols = rng.integers(0, n, 4000)
        if counts is None:
            w = rng.random(4000).astype(np.float32)
            np.add.at(dense, (rows, cols), w.astype(np.float64))
            pieces.append(CSR([rows.astype(np.int32), cols.astype(np.int32), w], n))
        else:
            hits = rng.integers(1, counts + 1, 4000)
            np.add.at(dense, (rows, cols), hits / counts)
            pieces.append(CSR([rows.astype(np.int32), cols.astype(np.int32), hits], n, unit=1 / counts))
            assert pieces[-1].w.dtype == (np.uint8 if counts < 256 else np.uint16)
    F = PiecesCSR(pieces, n)
    assert len(F.blocks) > len(pieces)
    x = rng.random((n, 3))
    np.testing.assert_allclose(F @ x, dense @ x.astype(np.float32).astype(np.float64), rtol=2e-5)


def test_form_factors_are_hit_counts_whose_rows_add_up_to_the_rays():
    """A draft bake keeps its form factors as one-byte hit counts over the rays a side casts:
    with no mirror every ray lands on a patch or escapes, so each active side's row of F and
    its sky share add up to exactly 1 (to float32 rounding)."""
    from tests.support.shapes import merge, solid_box
    v, t = merge(box((0, 0, 0), (2, 2, 2), n=3), solid_box((0.5, 0.5, 0), (1.0, 1.0, 0.7)))
    scene = core.Scene(v, t, np.full((len(t), 3), 0.6), np.zeros((len(t), 3)),
                       lights=[core.PointLight((1.4, 1.4, 1.6), 50.0)])
    res = core.bake(scene, "draft", seed=0)
    tr = res.gather_inputs().transport
    assert all(p.w.dtype == np.uint8 for p in tr.F_csr.pieces)
    active = np.flatnonzero(tr.active)
    rows = (tr.F_csr @ np.ones((len(tr.active), 1)))[:, 0] + tr.sky
    np.testing.assert_allclose(rows[active], 1.0, atol=1e-5)


def test_peak_memory_by_sampling_sees_a_held_allocation():
    """The way Windows and macOS measure (the resident size sampled on a thread), run here on
    Linux's own figures: a block held for a few samples is seen."""
    import time

    from core.common.memory import available_memory, resident_bytes
    assert resident_bytes() > 10e6 and available_memory() > 100e6
    with PeakMemory(sampled=True) as m:
        block = np.ones(25_000_000)  # 200 MB, every page written
        time.sleep(0.1)
        del block
    assert 150e6 <= m.bytes <= 260e6


def test_a_side_pressed_in_part_collects_no_more_than_its_rays_bring():
    """Two plates 1 cm apart and a stack of boxes standing on a floor: the sides pressed in
    part are scaled up to their free part, but never past what all their rays reach (a
    scaled row that gathers more than its rays bring lets two such sides feed each other;
    in the Sponza atrium that left sides negative). Uncapped, this scene's draft bake has
    a side at 1.65 x its rays."""
    from tests.support.shapes import merge, quad, solid_box
    v, t = merge(quad((-1, -1, 0), (2, 0, 0), (0, 2, 0), 40, 40),
                 solid_box((-0.25, -0.025, 0), (0.25, -0.005, 0.5)), solid_box((-0.25, 0.005, 0), (0.25, 0.025, 0.5)),
                 solid_box((0.4, 0.4, 0), (0.6, 0.6, 0.2)), solid_box((0.45, 0.45, 0.2), (0.55, 0.55, 0.3)))
    scene = core.Scene(v, t, np.full((len(t), 3), 0.9), sky=(0.3, 0.3, 0.3),
                       lights=[core.SunLight((0.45, 0.2, -0.87), 3.0)])
    res = core.bake(scene, "draft", seed=0)
    tr = res.gather_inputs().transport
    assert (tr.scale > 1).sum() > 50  # the footprints are there
    reach = (tr.F_csr @ tr.active[:, None].astype(float))[:, 0] + tr.sky
    assert np.all(tr.scale * reach <= 1 + 1e-6)
    assert res.patch_irradiance.min() >= 0


def test_a_corners_lone_bright_ray_is_capped_and_even_rays_are_not():
    # corner 0: 100 dim rays and one a thousand times as bright as any of them; corner 1:
    # five equally bright rays bring all its light (a crevice's opening); corner 2: one
    # record of 50 rays, the brightest by far, but not a lone ray
    rows = np.array([0] * 101 + [1] * 5 + [2, 2])
    unit = np.array([1.0] * 100 + [1000.0] + [10.0] * 5 + [100.0, 1.0])
    rays = np.array([1] * 101 + [1] * 5 + [50, 1])
    w = np.full(len(rows), 0.01)
    others = np.zeros((3, 3))
    capped = lone_rays_capped(others, rows, w, unit, rays)
    rest = (w * unit)[:100].sum()
    assert capped[100] * unit[100] == pytest.approx(max(LONE_SHARE * rest, LONE_RATIO * 0.01), rel=1e-6)
    np.testing.assert_array_equal(capped[:100], w[:100])
    np.testing.assert_array_equal(capped[101:], w[101:])
    # the rest of the corner's light counts: with the corner well lit otherwise, no cap
    lit = np.array([[1e3, 1e3, 1e3], [0, 0, 0], [0, 0, 0]])
    np.testing.assert_array_equal(lone_rays_capped(lit, rows, w, unit, rays), w)
