"""Convex parts: exact corner-only hulls, slab cuts, long-part splitting, and CoACD's
decomposition of a small non-convex solid (exact pieces, coverage, cache, determinism)."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

from hom.errors import HomError
from hom.geometry import convex_parts as cp
from hom.geometry.convex_parts import (
    clip_to_slab,
    convex_decomposition,
    convex_hull,
    split_long_parts,
    weld_points,
)


def _closed_outward_convex(V, F) -> trimesh.Trimesh:
    tm = trimesh.Trimesh(V, F, process=False)
    assert tm.is_watertight and tm.is_winding_consistent
    assert tm.volume > 0.0
    c = V.mean(axis=0)
    assert (np.einsum("ij,ij->i", tm.triangles_center - c, tm.face_normals) > 0.0).all()
    return tm


def _box_points(lo, hi, n=5):
    """Points on a box's surface: corners, points along every edge and inside every face."""
    g = [np.linspace(a, b, n) for a, b in zip(lo, hi, strict=True)]
    P = np.array(list(itertools.product(*g)))
    on = ((np.isclose(P, lo) | np.isclose(P, hi)).sum(axis=1)) >= 1
    return P[on]


def _l_prism(size=0.01):
    """An L-shaped prism (closed, outward): the union of two boxes sharing a corner block."""
    P = np.array([[0, 0], [3, 0], [3, 1], [1, 1], [1, 3], [0, 3]], float) * size
    n = len(P)
    V = np.vstack([np.c_[P, np.zeros(n)], np.c_[P, np.full(n, size)]])
    top = [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]]
    F = [[n + a, n + b, n + c] for a, b, c in top] + [[c, b, a] for a, b, c in top]
    for i in range(n):
        j = (i + 1) % n
        F += [[i, j, n + j], [i, n + j, n + i]]
    return V, np.array(F, dtype=np.int64)


# ---------------------------------------------------------------- hulls


def test_hull_keeps_only_corners_and_faces_outward():
    # a rotated box sampled along its edges and inside its faces: the 8 corners, 12 triangles
    rng = np.random.default_rng(1)
    R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    P = _box_points([0, 0, 0], [0.03, 0.01, 0.02]) @ R.T + [0.1, 0.2, 0.3]
    V, F = convex_hull(P)
    assert len(V) == 8 and len(F) == 12
    tm = _closed_outward_convex(V, F)
    assert tm.volume == pytest.approx(6e-6, rel=1e-9)
    assert tm.area_faces.min() == pytest.approx(0.5 * 0.01 * 0.02, rel=1e-9)
    # near-duplicates are merged before the hull: no micrometre faces
    Q = np.vstack((P, P[:8] + 1e-8 * rng.normal(size=(8, 3))))
    V2, F2 = convex_hull(Q, weld=1e-6)
    assert len(V2) == 8
    assert trimesh.Trimesh(V2, F2, process=False).area_faces.min() > 1e-5
    # without the weld, the jittered points make faces Drake rejects (under 5e-11 m^2)
    V3, F3 = convex_hull(Q)
    assert trimesh.Trimesh(V3, F3, process=False).area_faces.min() < 5e-11


def test_hull_of_flat_points_is_an_error():
    P = np.random.default_rng(0).random((20, 3))
    P[:, 2] = 0.0
    with pytest.raises(HomError, match="flat or degenerate"):
        convex_hull(P)


def test_weld_merges_near_duplicates():
    P = np.array([[0, 0, 0], [1e-7, 0, 0], [1, 0, 0], [1, 5e-7, 0], [2, 0, 0]], float)
    Q = weld_points(P, 1e-6)
    np.testing.assert_array_equal(Q, P[[0, 2, 4]])
    np.testing.assert_array_equal(weld_points(P, 0.0), P)


# ---------------------------------------------------------------- slabs and splitting


def test_clip_to_slab_is_the_exact_sub_box():
    V, F = convex_hull(_box_points([0, 0, 0], [0.1, 0.02, 0.01], n=2))
    Vc, Fc = clip_to_slab(V, F, [1.0, 0.0, 0.0], 0.03, 0.07)
    tm = _closed_outward_convex(Vc, Fc)
    assert len(Vc) == 8
    assert tm.volume == pytest.approx(0.04 * 0.02 * 0.01, rel=1e-9)
    np.testing.assert_allclose(Vc.min(axis=0), [0.03, 0, 0], atol=1e-12)
    np.testing.assert_allclose(Vc.max(axis=0), [0.07, 0.02, 0.01], atol=1e-12)


def test_clip_of_a_tilted_prism_has_the_slab_volume():
    # a prism with a diagonal cross-section: cut planes cross face diagonals
    rng = np.random.default_rng(3)
    R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    tri = np.array([[0, 0], [0.02, 0], [0.0, 0.015]])
    P = np.array([[x, y, z] for x, y in tri for z in (0.0, 0.1)]) @ R.T
    V, F = convex_hull(P)
    axis = R[:, 2]
    Vc, Fc = clip_to_slab(V, F, axis, 0.025, 0.06)
    tm = _closed_outward_convex(Vc, Fc)
    assert tm.volume == pytest.approx(0.5 * 0.02 * 0.015 * 0.035, rel=1e-9)
    assert len(Vc) == 6


def test_split_long_parts_bounds_the_aspect_and_keeps_the_volume():
    V, F = convex_hull(_box_points([0, 0, 0], [0.1, 0.01, 0.01], n=2))
    short = convex_hull(_box_points([0, 0, 0], [0.015, 0.01, 0.01], n=2))
    parts = split_long_parts([(V, F), short], max_aspect=2.0)
    assert len(parts) == 5 + 1  # 100 mm / (2 x 10 mm) = 5 slabs; the short box untouched
    vols = [_closed_outward_convex(Vp, Fp).volume for Vp, Fp in parts]
    assert sum(vols[:5]) == pytest.approx(0.1 * 0.01 * 0.01, rel=1e-9)
    for Vp, _ in parts[:5]:
        ext = np.ptp(Vp, axis=0)
        assert ext[0] == pytest.approx(0.02, rel=1e-9)
    assert parts[5][0] is short[0]
    # along a given axis, as the PCA axis
    along = split_long_parts([(V, F)], max_aspect=2.0, axis=(1.0, 0.0, 0.0))
    assert len(along) == 5
    with pytest.raises(HomError, match="max_aspect"):
        split_long_parts([(V, F)], max_aspect=0.0)


# ---------------------------------------------------------------- CoACD


@pytest.fixture(scope="module")
def l_parts(tmp_path_factory):
    """One CoACD run per session on the L prism (~1 s), in the tests' cache folder."""
    V, F = _l_prism()
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HOM_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "hom-cache"))
        misses = cp.cache_stats.misses
        t0 = time.perf_counter()
        parts = convex_decomposition(V, F, threshold=0.02)
        dt = time.perf_counter() - t0
        ran = cp.cache_stats.misses - misses
    return V, F, parts, dt, ran


def test_l_prism_is_cut_into_exact_convex_pieces(l_parts):
    V, F, parts, _, _ = l_parts
    assert len(parts) == 2
    vol = trimesh.Trimesh(V, F, process=False).volume
    total = 0.0
    for Vp, Fp in parts:
        tm = _closed_outward_convex(Vp, Fp)
        total += tm.volume
        # an exact piece of the L: its corners are corners of the L or on its edges, and the
        # piece is one of the L's two arms (3 x 1 x 1 or 1 x 2..3 x 1 cells)
        ext = np.sort(np.ptp(Vp, axis=0))
        assert ext[0] == pytest.approx(0.01, abs=1e-4)
        assert ext[1] == pytest.approx(0.01, abs=1e-4)
        assert 0.02 - 1e-4 <= ext[2] <= 0.03 + 1e-4
    assert total == pytest.approx(vol, rel=0.02)  # the two arms overlap by <= one cell
    # every surface point of the L is inside some part (to the cut tolerance)
    P, _ = trimesh.sample.sample_surface(trimesh.Trimesh(V, F, process=False), 4000, seed=0)
    d = np.min([(P @ ConvexHull(Vp).equations[:, :3].T + ConvexHull(Vp).equations[:, 3]).max(1)
                for Vp, _ in parts], axis=0)
    assert d.max() < 1e-5


def test_decomposition_is_cached_and_deterministic(l_parts, tmp_path, monkeypatch):
    V, F, parts, _, _ = l_parts
    hits = cp.cache_stats.hits
    t0 = time.perf_counter()
    again = convex_decomposition(V, F, threshold=0.02)
    assert time.perf_counter() - t0 < 0.1
    assert cp.cache_stats.hits == hits + 1
    for (Va, Fa), (Vb, Fb) in zip(parts, again, strict=True):
        np.testing.assert_array_equal(Va, Vb)
        np.testing.assert_array_equal(Fa, Fb)
    # a fresh cache runs CoACD again (seeded) and gets the same parts
    monkeypatch.setenv("HOM_CACHE_DIR", str(tmp_path / "fresh"))
    misses = cp.cache_stats.misses
    fresh = convex_decomposition(V, F, threshold=0.02)
    assert cp.cache_stats.misses == misses + 1
    for (Va, Fa), (Vb, Fb) in zip(parts, fresh, strict=True):
        np.testing.assert_array_equal(Va, Vb)
        np.testing.assert_array_equal(Fa, Fb)
    # the cache is an npz readable without pickle
    files = list((tmp_path / "fresh" / "convex_parts").glob("*/parts.npz"))
    assert len(files) == 1
    with np.load(files[0], allow_pickle=False) as z:
        assert int(z["count"]) == len(parts)


def test_decomposition_rejects_bad_input():
    V, F = _l_prism()
    with pytest.raises(HomError, match="threshold"):
        convex_decomposition(V, F, threshold=0.0)
    with pytest.raises(HomError, match="max_parts"):
        convex_decomposition(V, F, max_parts=0)
    with pytest.raises(HomError, match="closed triangle mesh"):
        convex_decomposition(V, F[:2])
