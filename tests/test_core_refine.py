"""Patches split again where surfaces nearly touch: the arithmetic that finds a hit's patch,
and what the probes refine."""
import numpy as np

import core
from core.common.rays import RayCaster
from core.common.topology import interior_backs
from core.radiosity.patches import Patches
from core.radiosity.refine import gap_splits
from tests.support.shapes import merge, quad, uv_sphere


def test_a_point_in_a_sub_patch_is_located_in_it():
    v, t = merge(quad((0, 0, 0), (1, 0, 0), (0, 1, 0)), quad((0, 0, 1), (0, 1, 0), (1, 0, 0)))
    scene = core.Scene(v, t, sky=1.0)
    base = Patches(scene, 0.3)
    rng = np.random.default_rng(1)
    sub = rng.integers(1, 5, base.count)
    p = Patches(scene, 0.3, sub=sub)
    assert p.count == int(np.sum(sub ** 2))
    np.testing.assert_allclose(np.bincount(p.tri, weights=p.area), scene.area)
    # random points inside every patch, back to barycentric (u, v) of its triangle
    k = np.repeat(np.arange(p.count), 20)
    r1, r2 = rng.random(len(k)), rng.random(len(k))
    flip = r1 + r2 > 1
    r1[flip], r2[flip] = 1 - r1[flip], 1 - r2[flip]
    r1, r2 = 0.02 + 0.96 * r1, 0.02 + 0.96 * r2 * (1 - r1) / np.maximum(1 - r1, 1e-9)
    uv = p.uv[k, 0] + r1[:, None] * (p.uv[k, 1] - p.uv[k, 0]) + r2[:, None] * (p.uv[k, 2] - p.uv[k, 0])
    found = p.locate(p.tri[k], uv[:, 0], uv[:, 1])
    assert np.mean(found == k) > 0.999
    # each triangle's corner patches touch its corners
    for c in range(3):
        corner_uv = np.array([[0, 0], [1, 0], [0, 1]][c], float)
        cp = p.corner_patch[:, c]
        assert np.all(np.min(np.abs(p.uv[cp] - corner_uv).sum(-1), axis=1) < 1e-12)


def test_patch_corners_let_go_come_back_the_same():
    # a bake lets the patches' corners go once its rays are placed; asked again (a result's
    # patch_corners), they are made afresh from the same split, with and without sub-splits
    sv, st = uv_sphere(0.3, 6, 8, inward=False)
    v, t = merge(quad((0, 0, 0), (1, 0, 0), (0, 1, 0)), (sv + [0.5, 0.5, 0.4], st))
    scene = core.Scene(v, t, sky=1.0)
    base = Patches(scene, 0.2)
    sub = np.random.default_rng(2).integers(1, 4, base.cells)
    for p in (base, Patches(scene, 0.2, sub=sub)):
        held = p.corners.copy()
        # the corners lie inside their triangles, at the barycentric uv kept beside them
        tri = scene.vertices[scene.triangles[p.tri]]
        uv = p.uv.astype(np.float64)
        w = np.stack([1 - uv[..., 0] - uv[..., 1], uv[..., 0], uv[..., 1]], -1)
        np.testing.assert_allclose(held, np.einsum("pck,pkx->pcx", w, tri), atol=1e-6)
        p.forget_corners()
        assert np.array_equal(p.corners, held)
        o, e1, _ = p.edges()
        assert np.array_equal(o, held[:, 0]) and np.array_equal(e1, held[:, 1] - held[:, 0])
    r = core.bake(scene, "draft", target_patches=200)
    assert r.patch_corners.shape == (r.stats["patches"], 3, 3)
    np.testing.assert_allclose(np.sum(0.5 * np.linalg.norm(np.cross(r.patch_corners[:, 1] - r.patch_corners[:, 0],
                                                                     r.patch_corners[:, 2] - r.patch_corners[:, 0]),
                                                            axis=1)), scene.total_area, rtol=1e-9)


def test_only_the_patches_by_a_gap_are_refined():
    """A floor with a plate 2 mm above part of it (facing down) and a ball resting on it:
    the floor's patches under the plate and the plate's are split; the ones far from both
    are not."""
    floor = quad((-2, -2, 0), (4, 0, 0), (0, 4, 0), 8, 8)
    plate = quad((0.5, 0.5, 0.002), (0, 1, 0), (1, 0, 0), 2, 2)  # faces down
    bv, bt = uv_sphere(0.4, 12, 24, inward=False)
    ball = (bv + [-1, -1, 0.4], bt)
    v, t = merge(floor, plate, ball)
    scene = core.Scene(v, t, sky=1.0)
    patches = Patches(scene, 0.25)
    caster = RayCaster(scene)
    sub, rays = gap_splits(scene, caster, patches, ~interior_backs(scene), np.random.default_rng(0))
    assert rays > 0
    centre = patches.corners.mean(1)
    under_plate = (np.all(np.abs(centre[:, :2] - 1.0) < 0.4, axis=1)) & (np.abs(centre[:, 2]) < 1e-9)
    far = np.all(np.abs(centre[:, :2] - [1.5, -1.5]) < 0.4, axis=1)
    assert np.all(sub[under_plate] > 1)
    assert np.all(sub[far] == 1)
    on_plate = np.abs(centre[:, 2] - 0.002) < 1e-9
    assert np.all(sub[on_plate] > 1)
    # the bake with the refinement keeps every ray's energy: the scene's reflected power is
    # about the uniform split's
    a = core.bake(scene, "draft", patch_size=0.25, refine_gaps=False)
    b = core.bake(scene, "draft", patch_size=0.25)
    assert b.stats["refined_patches"] > 0
    np.testing.assert_allclose(b.stats["absorbed_power"], a.stats["absorbed_power"], rtol=0.03)
