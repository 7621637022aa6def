"""hom.geometry.convex_distance: the compiled signed distance (GJK + EPA) of convex shapes.

Analytic cases (spheres, a point in a box, a capsule beside and inside a cylinder), a capsule
against a box and a cylinder by exact point distances along the capsule's segment, convex
hulls against Drake's query (exact for polytopes), the gradient of the distance (finite
differences along the normal), and the cases it leaves to Drake.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pydrake")

from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, Sphere  # noqa: E402

from hom.geometry.convex_distance import (  # noqa: E402
    KIND_CYLINDER,
    KIND_POLYTOPE,
    STATUS_FAILED,
    STATUS_OK,
    shape_from_drake,
    signed_distance,
)

I4 = np.eye(4)


def _pose(rng, scale=0.02) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    X = np.eye(4)
    X[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    X[:3, 3] = rng.normal(size=3) * scale
    return X


def _at(p) -> np.ndarray:
    X = np.eye(4)
    X[:3, 3] = p
    return X


def sd(shape_a, X_a, shape_b, X_b, X_BG_a=I4, X_BG_b=I4):
    """(status, d, p_A, p_B, nhat_BA) of two Drake shapes at world poses."""
    a, b = shape_from_drake(shape_a), shape_from_drake(shape_b)
    out = np.empty(10)
    st = signed_distance(a.kind, a.V, a.params, X_a, X_BG_a, b.kind, b.V, b.params, X_b,
                         X_BG_b, out)
    return st, out[0], out[1:4].copy(), out[4:7].copy(), out[7:10].copy()


def _point_cylinder(p, R, h) -> float:
    """Signed distance from a point (cylinder frame) to a solid cylinder (axis z)."""
    rho = np.hypot(p[0], p[1])
    dr, dz = rho - R, abs(p[2]) - h
    if dr <= 0 and dz <= 0:
        return max(dr, dz)
    return float(np.hypot(max(dr, 0.0), max(dz, 0.0)))


def _point_box(p, half) -> float:
    q = np.abs(p) - half
    return float(np.linalg.norm(np.maximum(q, 0.0)) + min(q.max(), 0.0))


def _segment_min(fun, P0, P1) -> float:
    """min over the segment of a convex function of the point: dense samples, then refined."""
    s = np.linspace(0.0, 1.0, 401)
    v = [fun(P0 + t * (P1 - P0)) for t in s]
    i = int(np.argmin(v))
    lo, hi = s[max(i - 1, 0)], s[min(i + 1, 400)]
    for _ in range(100):  # golden-section on the bracket
        m1, m2 = lo + (hi - lo) * 0.382, lo + (hi - lo) * 0.618
        if fun(P0 + m1 * (P1 - P0)) < fun(P0 + m2 * (P1 - P0)):
            hi = m2
        else:
            lo = m1
    return min(min(v), fun(P0 + 0.5 * (lo + hi) * (P1 - P0)))


def test_shapes_as_cores_swept_by_balls():
    s = shape_from_drake(Sphere(0.01))
    assert s.kind == KIND_POLYTOPE and s.V.shape == (1, 3) and s.r == 0.01
    c = shape_from_drake(Capsule(0.008, 0.03))
    assert c.kind == KIND_POLYTOPE and c.r == 0.008
    np.testing.assert_allclose(c.V, [[0, 0, -0.015], [0, 0, 0.015]])
    y = shape_from_drake(Cylinder(0.02, 0.1))
    assert y.kind == KIND_CYLINDER and (y.R, y.h, y.r) == (0.02, 0.05, 0.0)
    b = shape_from_drake(Box(0.02, 0.04, 0.06))
    assert b.V.shape == (8, 3) and np.allclose(np.abs(b.V), [0.01, 0.02, 0.03])
    assert shape_from_drake(Ellipsoid(0.01, 0.02, 0.03)) is None


def test_spheres_apart_and_overlapping():
    for gap in (0.01, 0.0, -0.004):
        X_b = _at([0.02 + gap, 0.0, 0.0])
        st, d, pA, pB, nh = sd(Sphere(0.01), I4, Sphere(0.01), X_b)
        assert st == STATUS_OK
        assert d == pytest.approx(gap, abs=1e-12)
        np.testing.assert_allclose(nh, [-1.0, 0, 0], atol=1e-9)  # moving A along -x separates
        np.testing.assert_allclose(pA, [0.01, 0, 0], atol=1e-9)
        np.testing.assert_allclose(pB, [0.01 + gap, 0, 0], atol=1e-9)


def test_point_inside_a_box_is_as_deep_as_its_nearest_face():
    half = np.array([0.01, 0.02, 0.03])
    rng = np.random.default_rng(0)
    for _ in range(50):
        p = rng.uniform(-1, 1, 3) * half * 0.95
        st, d, pA, pB, nh = sd(Sphere(1e-9), _at(p), Box(*(2 * half)), I4)
        assert st == STATUS_OK
        assert d == pytest.approx(_point_box(p, half) - 1e-9, abs=1e-9)
        axis = int(np.argmin(half - np.abs(p)))
        np.testing.assert_allclose(np.abs(nh[axis]), 1.0, atol=1e-9)
        assert pB[axis] == pytest.approx(np.sign(p[axis]) * half[axis], abs=1e-9)


def test_capsule_beside_and_inside_a_cylinder():
    cap, cyl = Capsule(0.005, 0.02), Cylinder(0.02, 0.1)
    # parallel to the axis, beside it: distance = centre distance - R - r
    st, d, pA, pB, nh = sd(cap, _at([0.03, 0.0, 0.01]), cyl, I4)
    assert st == STATUS_OK and d == pytest.approx(0.03 - 0.025, abs=1e-10)
    np.testing.assert_allclose(nh, [1.0, 0, 0], atol=1e-7)
    # the same, overlapping by 2 mm: the depth of the swept core
    st, d, pA, pB, nh = sd(cap, _at([0.023, 0.0, 0.01]), cyl, I4)
    assert st == STATUS_OK and d == pytest.approx(-0.002, abs=1e-9)
    np.testing.assert_allclose(nh, [1.0, 0, 0], atol=1e-6)
    np.testing.assert_allclose(pA, [0.018, 0, pA[2]], atol=1e-8)
    assert abs(pA[2] - 0.01) <= 0.01 + 1e-9  # somewhere along the capsule's side
    # standing on the cap, inside by 3 mm
    st, d, pA, pB, nh = sd(cap, _at([0.0, 0.0, 0.05 + 0.015 - 0.003]), cyl, I4)
    assert st == STATUS_OK and d == pytest.approx(-0.003, abs=1e-9)
    np.testing.assert_allclose(nh, [0, 0, 1.0], atol=1e-7)


@pytest.mark.parametrize("other", ["cylinder", "box"])
def test_capsule_against_exact_point_distances(other):
    """Random poses: the capsule's distance is the least exact point distance along its
    segment, less its radius (separated pairs; Drake's query is off by up to ~50 um here)."""
    rng = np.random.default_rng(1)
    r, L = 0.008, 0.03
    R, H, half = 0.02, 0.1, np.array([0.015, 0.01, 0.025])
    shape = Cylinder(R, H) if other == "cylinder" else Box(*(2 * half))
    fun = (lambda p: _point_cylinder(p, R, H / 2)) if other == "cylinder" \
        else (lambda p: _point_box(p, half))
    checked = 0
    for _ in range(120):
        X = _pose(rng, 0.03)
        st, d, pA, pB, nh = sd(Capsule(r, L), X, shape, I4)
        assert st == STATUS_OK
        P0, P1 = X[:3, :3] @ [0, 0, -L / 2] + X[:3, 3], X[:3, :3] @ [0, 0, L / 2] + X[:3, 3]
        truth = _segment_min(fun, P0, P1) - r
        if truth > 1e-4:
            assert d == pytest.approx(truth, abs=1e-9)
            assert fun(pB) == pytest.approx(0.0, abs=1e-9)  # on the other's surface
            checked += 1
        # Drake's convention p_A - p_B = d nhat_BA: exact apart; overlapping, EPA's witness
        # points come from barycentric coordinates on a thin face (~1e-9 m)
        np.testing.assert_allclose(pA - pB, d * nh, atol=1e-12 if d > 0 else 1e-8)
    assert checked > 30


def _hull(rng, n, scale, path) -> Convex:
    import trimesh

    trimesh.convex.convex_hull(rng.normal(size=(n, 3)) * scale).export(path)
    return Convex(str(path))


def _drake_pair(shape_a, X_a, shape_b, X_b):
    """Drake's signed distance, witness points (world) and nhat_BA for two shapes."""
    from pydrake.geometry import (
        FramePoseVector,
        GeometryFrame,
        GeometryInstance,
        ProximityProperties,
        SceneGraph,
    )
    from pydrake.math import RigidTransform
    from pydrake.systems.framework import DiagramBuilder

    b = DiagramBuilder()
    sg = b.AddSystem(SceneGraph())
    src = sg.RegisterSource("t")
    frames, ids = [], []
    for i, s in enumerate((shape_a, shape_b)):
        fr = sg.RegisterFrame(src, GeometryFrame(f"f{i}"))
        g = sg.RegisterGeometry(src, fr, GeometryInstance(RigidTransform(), s, f"g{i}"))
        sg.AssignRole(src, g, ProximityProperties())
        frames.append(fr)
        ids.append(g)
    d = b.Build()
    ctx = d.CreateDefaultContext()
    sgc = sg.GetMyContextFromRoot(ctx)
    fpv = FramePoseVector()
    fpv.set_value(frames[0], RigidTransform(X_a))
    fpv.set_value(frames[1], RigidTransform(X_b))
    sg.get_source_pose_port(src).FixValue(sgc, fpv)
    q = sg.get_query_output_port().Eval(sgc)
    r = q.ComputeSignedDistancePairClosestPoints(ids[0], ids[1])
    pA = q.GetPoseInWorld(r.id_A).multiply(r.p_ACa)
    pB = q.GetPoseInWorld(r.id_B).multiply(r.p_BCb)
    nh = np.asarray(r.nhat_BA_W)
    if r.id_A != ids[0]:
        pA, pB, nh = pB, pA, -nh
    return r.distance, pA, pB, nh


def test_convex_hulls_equal_drakes_query(tmp_path):
    """Polytopes (a 64- and a 200-point hull): GJK / EPA are exact, as Drake's; apart and
    overlapping, with the shapes placed in bodies (X_BG) as the controller does."""
    rng = np.random.default_rng(2)
    A = _hull(rng, 64, 0.01, tmp_path / "a.obj")
    B = _hull(rng, 200, 0.015, tmp_path / "b.obj")
    seen = {"apart": 0, "overlapping": 0}
    for _ in range(40):
        X_WBa, X_BG_a, X_WBb, X_BG_b = (_pose(rng, 0.015) for _ in range(4))
        st, d, pA, pB, nh = sd(A, X_WBa, B, X_WBb, X_BG_a, X_BG_b)
        assert st == STATUS_OK
        dr, pAr, pBr, nhr = _drake_pair(A, X_WBa @ X_BG_a, B, X_WBb @ X_BG_b)
        assert d == pytest.approx(dr, abs=1e-12)
        np.testing.assert_allclose(nh, nhr, atol=1e-9)
        np.testing.assert_allclose(pA, pAr, atol=1e-9)
        np.testing.assert_allclose(pB, pBr, atol=1e-9)
        seen["apart" if d > 0 else "overlapping"] += 1
    assert min(seen.values()) >= 5


def test_the_normal_is_the_distance_gradient(tmp_path):
    """Moving A by e along nhat_BA changes the distance by e (central differences), apart and
    overlapping, for a hull and a capsule against a cylinder."""
    rng = np.random.default_rng(4)
    hull = _hull(rng, 64, 0.01, tmp_path / "h.obj")
    e = 1e-6
    for shape_a in (hull, Capsule(0.008, 0.03)):
        for _ in range(30):
            X = _pose(rng, 0.025)
            st, d, _, _, nh = sd(shape_a, X, Cylinder(0.02, 0.1), I4)
            assert st == STATUS_OK
            Xp, Xm = X.copy(), X.copy()
            Xp[:3, 3] += e * nh
            Xm[:3, 3] -= e * nh
            dp = sd(shape_a, Xp, Cylinder(0.02, 0.1), I4)[1]
            dm = sd(shape_a, Xm, Cylinder(0.02, 0.1), I4)[1]
            assert (dp - dm) / (2 * e) == pytest.approx(1.0, abs=1e-3)
            # and across it, to first order, nothing
            t = np.cross(nh, rng.normal(size=3))
            t /= np.linalg.norm(t)
            Xp, Xm = X.copy(), X.copy()
            Xp[:3, 3] += e * t
            Xm[:3, 3] -= e * t
            dp = sd(shape_a, Xp, Cylinder(0.02, 0.1), I4)[1]
            dm = sd(shape_a, Xm, Cylinder(0.02, 0.1), I4)[1]
            assert abs((dp - dm) / (2 * e)) < 1e-3


def test_overlapping_flat_cores_are_left_to_drake():
    """Two capsules whose segments cross: the cores' Minkowski difference is flat, EPA has no
    volume to expand, and the kernel says so (the controller then asks Drake)."""
    X = np.eye(4)
    X[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]  # the second capsule along y
    st, *_ = sd(Capsule(0.005, 0.03), I4, Capsule(0.005, 0.03), X)
    assert st == STATUS_FAILED
    # apart, the same pair is settled exactly
    X[:3, 3] = [0.02, 0.0, 0.0]
    st, d, *_ = sd(Capsule(0.005, 0.03), I4, Capsule(0.005, 0.03), X)
    assert st == STATUS_OK and d == pytest.approx(0.01, abs=1e-12)


@pytest.mark.parametrize("shape_a", ["box", "hull", "capsule"])
def test_the_depth_is_the_least_separating_translation(shape_a, tmp_path):
    """Overlapping: moving A by the depth (and 10 um more) along nhat_BA separates the pair
    by 10 um; along any other direction, Drake's normal included, 99.9 % of it does not."""
    rng = np.random.default_rng(5)
    a = {"box": Box(0.03, 0.02, 0.05), "capsule": Capsule(0.008, 0.03),
         "hull": _hull(rng, 64, 0.01, tmp_path / "h.obj")}[shape_a]
    cyl = Cylinder(0.02, 0.1)
    checked = 0
    for _ in range(60):
        X = _pose(rng, 0.02)
        st, d, _, _, nh = sd(a, X, cyl, I4)
        assert st == STATUS_OK
        if d > -1e-4:
            continue
        moved = X.copy()
        moved[:3, 3] += (-d + 1e-5) * nh
        st, d_moved, *_ = sd(a, moved, cyl, I4)
        assert st == STATUS_OK and d_moved == pytest.approx(1e-5, abs=1e-9)
        dirs = [rng.normal(size=3) for _ in range(20)] + [_drake_pair(a, X, cyl, I4)[3]]
        for u in dirs:
            u = u / np.linalg.norm(u)
            moved = X.copy()
            moved[:3, 3] += 0.999 * (-d) * u
            st, d_moved, *_ = sd(a, moved, cyl, I4)
            assert st == STATUS_OK and d_moved < 0.0
        checked += 1
    assert checked >= 15


def test_near_touching_is_exact_or_left_to_drake(tmp_path):
    """0.1 um apart, a box's face or a hull beside the cylinder's side: where GJK's bounds do
    not close (a flat face along a curved one) the kernel says so; what it returns is exact."""
    rng = np.random.default_rng(6)
    shapes = (Box(0.03, 0.02, 0.05), _hull(rng, 64, 0.01, tmp_path / "h.obj"),
              Capsule(0.008, 0.03))
    cyl = Cylinder(0.02, 0.1)
    settled = left = 0
    for a in shapes:
        for _ in range(40):
            X = _pose(rng, 0.02)
            st, d, _, _, nh = sd(a, X, cyl, I4)
            if d > -1e-4:
                continue
            X[:3, 3] += (-d + 1e-7) * nh
            st, d_moved, *_ = sd(a, X, cyl, I4)
            if st == STATUS_OK:
                assert d_moved == pytest.approx(1e-7, abs=1e-9)
                settled += 1
            else:
                left += 1
    assert settled > 5 * left
