"""Body surfaces: shape meshes (analytic primitives, Drake mesh hulls), even remeshing, body-frame
poses, welded bodies, the mesh cache, and a real vendor fingertip."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, Mesh, SceneGraph, Sphere
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.framework import DiagramBuilder
from scipy.spatial import ConvexHull

from hom.errors import HomError
from hom.estimation.surface import Surface
from hom.geometry import body_surface as bs
from hom.geometry.body_surface import body_surface, body_surface_parts, cache_stats, shape_mesh
from hom.geometry.remesh import mesh_quality, remesh_convex

H = 0.002  # target edge

# ---------------------------------------------------------------- helpers


def _check_closed_outward(V: np.ndarray, F: np.ndarray) -> trimesh.Trimesh:
    tm = trimesh.Trimesh(V, F, process=False)
    assert tm.is_watertight
    assert tm.is_winding_consistent
    assert tm.volume > 0.0  # outward faces
    # every face normal points away from the (convex) solid's centroid
    c = V.mean(axis=0)
    assert (np.einsum("ij,ij->i", tm.triangles_center - c, tm.face_normals) > 0.0).all()
    return tm


def _check_quality(V, F, h, max_ratio=2.5, min_ratio=0.3, min_angle_deg=10.0):
    q = mesh_quality(V, F)
    assert q.closed
    assert q.max_edge / h < max_ratio
    assert q.min_edge / h > min_ratio
    assert 0.75 < q.mean_edge / h < 1.35
    assert math.degrees(q.min_angle) > min_angle_deg
    return q


def _write_obj(path: Path, V: np.ndarray, F: np.ndarray) -> Path:
    lines = [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in V]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in F]
    path.write_text("\n".join(lines) + "\n")
    return path


def _cube_with_dent(side: float) -> tuple[np.ndarray, np.ndarray]:
    """A cube whose +z face has a center vertex pushed inward (non-convex; hull = cube)."""
    s = side / 2.0
    V = np.array([[x, y, z] for z in (-s, s) for y in (-s, s) for x in (-s, s)])
    V = np.vstack([V, [0.0, 0.0, 0.3 * s]])  # dent apex, index 8
    # vertices: 0..3 bottom (z=-s), 4..7 top; index = 4*(z) + 2*(y) + x
    F = [[0, 2, 1], [1, 2, 3],  # bottom (-z)
         [0, 1, 5], [0, 5, 4], [2, 6, 7], [2, 7, 3],  # -y, +y
         [0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5],  # -x, +x
         [4, 5, 8], [5, 7, 8], [7, 6, 8], [6, 4, 8]]  # top, dented
    return V, np.array(F)


def _icosahedron(r: float) -> tuple[np.ndarray, np.ndarray]:
    t = (1.0 + 5.0**0.5) / 2.0
    V = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
                 dtype=float)
    V *= r / np.linalg.norm(V[0])
    return V, ConvexHull(V).simplices


# ------------------------------------------------------------- primitives


PRIMITIVES = [
    (Sphere(0.01), lambda V: np.linalg.norm(V, axis=1) / 0.01 - 1.0),
    (Ellipsoid(0.02, 0.012, 0.008),
     lambda V: np.sqrt(((V / [0.02, 0.012, 0.008]) ** 2).sum(axis=1)) - 1.0),
    (Cylinder(0.01, 0.04),
     lambda V: np.minimum(np.abs(np.linalg.norm(V[:, :2], axis=1) / 0.01 - 1.0),
                          np.abs(np.abs(V[:, 2]) / 0.02 - 1.0))),
    (Capsule(0.008, 0.03),
     lambda V: np.linalg.norm(V - np.column_stack(
         (0 * V[:, 0], 0 * V[:, 1], np.clip(V[:, 2], -0.015, 0.015))), axis=1) / 0.008 - 1.0),
    (Box(0.03, 0.02, 0.01), lambda V: (np.abs(V) / [0.015, 0.01, 0.005]).max(axis=1) - 1.0),
]


@pytest.mark.parametrize("shape,residual", PRIMITIVES, ids=lambda s: type(s).__name__)
def test_primitive_meshes_closed_outward_even_and_on_the_surface(shape, residual):
    V, F = shape_mesh(shape, H)
    _check_closed_outward(V, F)
    _check_quality(V, F, H)
    assert np.abs(residual(V)).max() < 1e-9


def test_box_area_and_volume_exact():
    V, F = shape_mesh(Box(0.03, 0.02, 0.01), H)
    q = mesh_quality(V, F)
    assert q.volume == pytest.approx(0.03 * 0.02 * 0.01, rel=1e-12)
    assert q.area == pytest.approx(2 * (0.03 * 0.02 + 0.03 * 0.01 + 0.02 * 0.01), rel=1e-12)


def test_sphere_and_cylinder_volumes_close_to_analytic():
    V, F = shape_mesh(Sphere(0.02), H)
    assert mesh_quality(V, F).volume == pytest.approx(4 / 3 * math.pi * 0.02**3, rel=0.01)
    V, F = shape_mesh(Cylinder(0.01, 0.04), H)
    assert mesh_quality(V, F).volume == pytest.approx(math.pi * 0.01**2 * 0.04, rel=0.01)


def test_sphere_surface_curvature_is_one_over_r():
    r = 0.02
    S = Surface(*shape_mesh(Sphere(r), H))
    rng = np.random.default_rng(3)
    for _ in range(50):
        d = rng.normal(size=3)
        sp = S.closest_point(0.05 * d / np.linalg.norm(d))
        c = S.curvature_at(sp.point, sp.face)
        assert c.k1 == pytest.approx(1 / r, rel=0.05)
        assert c.k2 == pytest.approx(1 / r, rel=0.05)
        assert sp.normal @ (sp.point / np.linalg.norm(sp.point)) > 0.999


def test_cylinder_surface_curvature_across_and_along():
    r = 0.01
    S = Surface(*shape_mesh(Cylinder(r, 0.06), H))
    rng = np.random.default_rng(4)
    for _ in range(50):
        a = rng.uniform(0, 2 * math.pi)
        p = np.array([0.05 * math.cos(a), 0.05 * math.sin(a), rng.uniform(-0.015, 0.015)])
        sp = S.closest_point(p)
        c = S.curvature_at(sp.point, sp.face)
        assert c.k1 == pytest.approx(1 / r, rel=0.06)  # across the axis
        assert abs(c.k2) < 0.03 / r  # along the axis
        assert abs(c.d2[2]) > 0.98  # the flat direction is the axis
        assert abs(c.d1[2]) < 0.2


def test_capsule_curvature_on_the_cap():
    r = 0.008
    S = Surface(*shape_mesh(Capsule(r, 0.03), H))
    sp = S.closest_point([0.001, 0.002, 0.1])
    c = S.curvature_at(sp.point, sp.face)
    assert c.k1 == pytest.approx(1 / r, rel=0.08)
    assert c.k2 == pytest.approx(1 / r, rel=0.08)


# ------------------------------------------------------------- Drake meshes


def test_mesh_is_its_convex_hull_with_scale(tmp_path):
    side = 0.02
    obj = _write_obj(tmp_path / "dented.obj", *_cube_with_dent(side))
    for scale in (1.0, 1.5):
        V, F = shape_mesh(Mesh(str(obj), scale), H)
        tm = _check_closed_outward(V, F)
        assert tm.volume == pytest.approx((side * scale) ** 3, rel=1e-9)
        assert np.abs(V).max() == pytest.approx(side * scale / 2, rel=1e-12)
        _check_quality(V, F, H)
    # Convex is the same hull
    V, F = shape_mesh(Convex(str(obj), 1.0), H)
    assert mesh_quality(V, F).volume == pytest.approx(side**3, rel=1e-9)


def test_icosahedron_mesh_hull_volume_and_vertices_on_hull(tmp_path):
    r = 0.012
    Vi, Fi = _icosahedron(r)
    obj = _write_obj(tmp_path / "ico.obj", Vi, Fi)
    V, F = shape_mesh(Mesh(str(obj), 1.0), H)
    _check_closed_outward(V, F)
    _check_quality(V, F, H)
    Vfile = trimesh.load(str(obj), process=False).vertices  # as written (9 decimals)
    hull = ConvexHull(Vfile)
    assert mesh_quality(V, F).volume == pytest.approx(hull.volume, rel=1e-9)
    # every vertex lies on the hull's surface (on some facet plane, inside all)
    s = V @ hull.equations[:, :3].T + hull.equations[:, 3]
    assert s.max() < 1e-12
    assert np.abs(s.max(axis=1)).max() < 1e-12


def test_remesh_of_sliver_hull_is_even():
    """A hull made only of long slivers (a fine polygonal cylinder's hull) is rebuilt evenly:
    no triangle much longer than the target, and libigl curvature is right again."""
    n, r, L = 90, 0.01, 0.04  # 90 strips 0.7 mm wide, 40 mm long
    ang = np.arange(n) * 2 * math.pi / n
    ring = np.column_stack((r * np.cos(ang), r * np.sin(ang)))
    P = np.vstack([np.column_stack((ring, np.full(n, z))) for z in (-L / 2, L / 2)])
    hull_e = mesh_quality(*_hull_mesh(P))
    assert hull_e.max_edge / H > 10  # the raw hull is made of slivers
    V, F = remesh_convex(P, H)
    _check_closed_outward(V, F)
    _check_quality(V, F, H)
    S = Surface(V, F)
    sp = S.closest_point([0.05, 0.01, 0.003])
    c = S.curvature_at(sp.point, sp.face)
    assert c.k1 == pytest.approx(1 / r, rel=0.08)
    assert abs(c.k2) < 0.05 / r


def _hull_mesh(P):
    from hom.geometry.remesh import hull

    Hh = hull(P)
    return Hh.vertices, Hh.faces


# ------------------------------------------------------------- plant, poses, welds


def _plant_with(geoms_by_body, welds=()):
    """A finalized plant + SceneGraph: ``geoms_by_body`` maps a body name to a list of
    (X_BG, shape); ``welds`` lists (parent, child, X_PC)."""
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 0.0)
    M = SpatialInertia(0.1, np.zeros(3), UnitInertia.SolidSphere(0.01))
    bodies = {}
    for name, geoms in geoms_by_body.items():
        bodies[name] = plant.AddRigidBody(name, M)
        for k, (X, shape) in enumerate(geoms):
            plant.RegisterCollisionGeometry(bodies[name], X, shape, f"{name}_{k}",
                                            CoulombFriction(1.0, 1.0))
    for parent, child, X in welds:
        plant.WeldFrames(bodies[parent].body_frame(), bodies[child].body_frame(), X)
    plant.Finalize()
    assert isinstance(sg, SceneGraph)
    return plant, sg.model_inspector(), bodies


def test_geometry_pose_in_body_frame():
    X_BG = RigidTransform(RollPitchYaw(0.3, -0.2, 0.9), [0.05, -0.02, 0.01])
    box = Box(0.03, 0.02, 0.01)
    plant, insp, bodies = _plant_with({"b": [(X_BG, box), (RigidTransform(), Sphere(0.01))]})
    parts = body_surface_parts(plant, insp, bodies["b"], H)
    assert len(parts) == 2
    VG, FG = shape_mesh(box, H)
    Vb = {len(F): V for V, F in parts}
    expected = VG @ X_BG.rotation().matrix().T + X_BG.translation()
    assert np.allclose(Vb[len(FG)], expected, atol=1e-12)
    assert np.allclose(Vb[len(FG)].mean(axis=0), X_BG.translation(), atol=1e-3)


def test_welded_bodies_expressed_in_one_frame():
    r = 0.01
    X_AB = RigidTransform(RollPitchYaw(0.0, 0.0, 0.5), [0.0, 0.0, 0.05])
    plant, insp, bodies = _plant_with(
        {"a": [(RigidTransform(), Sphere(r))], "b": [(RigidTransform([0.01, 0, 0]), Sphere(r))],
         "free": [(RigidTransform(), Sphere(r))]},
        welds=[("a", "b", X_AB)])
    S = body_surface(plant, insp, [bodies["a"], bodies["b"]], bodies["a"], H)
    assert S.part_count == 2
    c_b = X_AB.multiply(np.array([0.01, 0.0, 0.0]))  # B's sphere center in A
    sp = S.closest_point(c_b + [0.0, 0.0, 0.1])
    assert np.linalg.norm(sp.point - c_b) == pytest.approx(r, rel=1e-3)
    assert sp.part == 1
    curv = S.curvature_at(sp.point, sp.face)
    assert curv.k1 == pytest.approx(1 / r, rel=0.08)
    with pytest.raises(HomError, match="not welded"):
        body_surface(plant, insp, [bodies["a"], bodies["free"]], bodies["a"], H)


# ------------------------------------------------------------- cache


def test_cache_hit_and_invalidation(tmp_path, monkeypatch):
    monkeypatch.setenv("HOM_CACHE_DIR", str(tmp_path / "cache"))
    obj = _write_obj(tmp_path / "ico.obj", *_icosahedron(0.012))
    shape = Mesh(str(obj), 1.0)
    h0, m0 = cache_stats.hits, cache_stats.misses
    V1, F1 = bs.cached_shape_mesh(shape, H)
    assert (cache_stats.hits, cache_stats.misses) == (h0, m0 + 1)
    V2, F2 = bs.cached_shape_mesh(shape, H)
    assert (cache_stats.hits, cache_stats.misses) == (h0 + 1, m0 + 1)
    assert np.array_equal(V1, V2) and np.array_equal(F1, F2)
    # other target edge or scale: other entries
    bs.cached_shape_mesh(shape, 0.003)
    bs.cached_shape_mesh(Mesh(str(obj), 2.0), H)
    assert cache_stats.misses == m0 + 3
    # new file content at the same path: a miss, and the new hull
    _write_obj(obj, *_cube_with_dent(0.02))
    V3, F3 = bs.cached_shape_mesh(Mesh(str(obj), 1.0), H)
    assert cache_stats.misses == m0 + 4
    assert mesh_quality(V3, F3).volume == pytest.approx(0.02**3, rel=1e-9)
    # stored as npz, loadable without pickle
    files = list((tmp_path / "cache" / "body_surface").glob("*/mesh.npz"))
    assert len(files) == 4
    with np.load(files[0], allow_pickle=False) as z:
        assert set(z.files) == {"V", "F"}


# ------------------------------------------------------------- vendor fingertip


def test_wuji_fingertip_surface(hands_dir, tmp_path, monkeypatch):
    from hom.hands.description import prepare_urdf

    urdf = prepare_urdf(hands_dir / "wuji" / "right.urdf", "palm_link")
    monkeypatch.setenv("HOM_CACHE_DIR", str(tmp_path / "cache"))  # a cold mesh cache
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 1e-3)
    Parser(plant, sg).AddModels(str(urdf))
    plant.Finalize()
    insp = sg.model_inspector()
    link4 = plant.GetBodyByName("finger2_link4")
    tip = plant.GetBodyByName("finger2_tip_link")
    t0 = time.perf_counter()
    S = body_surface(plant, insp, [link4, tip], link4, H)
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    S2 = body_surface(plant, insp, [link4, tip], link4, H)
    t_cached = time.perf_counter() - t0
    print(f"\nwuji finger2 link4+tip surface: first {t_first:.3f} s, cached {t_cached:.3f} s, "
          f"{len(S.faces)} faces")
    assert np.array_equal(S.vertices, S2.vertices)
    assert S.part_count == 2
    for body in (link4, tip):
        for V, F in body_surface_parts(plant, insp, body, H):
            _check_closed_outward(V, F)
            _check_quality(V, F, H, max_ratio=3.0, min_angle_deg=5.0)
    assert np.isfinite(S.vertex_shape_tensors).all()
    assert np.isfinite(S.vertex_normals).all()
    # the fingertip is curved: at the far end of the tip the surface is convex with finite
    # curvature of a few mm radius
    X_4T = plant.CalcRelativeTransform(plant.CreateDefaultContext(), link4.body_frame(),
                                       tip.body_frame())
    far = X_4T.multiply(np.array([0.0, 0.0, -0.1]))
    sp = S.closest_point(far)
    c = S.curvature_at(sp.point, sp.face)
    assert np.isfinite([c.k1, c.k2]).all()
    assert 20.0 < c.k1 < 1000.0
