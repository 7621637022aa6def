"""The parametric screwdriver: a closed outward mesh, volume and mass properties against the
analytic solids, curvature on the shaft and the flutes, convex parts (coverage, cache, faces
Drake accepts), the rest pose, parameter errors, and a hydroelastic drop on a table."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
import trimesh
from scipy.integrate import quad
from scipy.spatial import ConvexHull

from hom.errors import HomError
from hom.geometry import convex_parts as cp
from hom.geometry.remesh import mesh_quality
from hom.objects.screwdriver import ScrewdriverSpec

SPEC = ScrewdriverSpec()


@pytest.fixture(scope="module")
def parts(tmp_path_factory):
    """CoACD runs once per session (~8 s), into the tests' cache folder."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HOM_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "hom-cache"))
        t0 = time.perf_counter()
        P = SPEC.convex_parts()
        print(f"\nscrewdriver convex parts: {len(P)} in {time.perf_counter() - t0:.2f} s")
    return P


def _analytic_volume(s: ScrewdriverSpec) -> float:
    """The solids' volumes from their definitions (not from the mesh)."""
    rs, R, rn, rc = (s.shaft_diameter / 2, s.handle_diameter / 2, s.nose_diameter / 2,
                     s.cap_diameter / 2)
    d = s.flute_depth if s.n_flutes > 0 else 0.0

    def strip(h):  # area of the circle rs cut to |y| <= h
        h = min(h, rs)
        return 2 * (h * math.sqrt(rs * rs - h * h) + rs * rs * math.asin(h / rs))

    tip = quad(lambda z: strip(0.5 * (s.tip_thickness + (2 * rs - s.tip_thickness)
                                      * z / s.tip_length)), 0, s.tip_length)[0]
    shaft = math.pi * rs * rs * s.shaft_length

    def fluted(r_env, depth):  # 1/2 int (r_env - depth (1 - cos n th) / 2)^2 dth
        return math.pi * (r_env - depth / 2) ** 2 + math.pi * depth**2 / 8

    def nose_area(u):
        w = u * u * (3 - 2 * u)
        return fluted(rn + (R - rn) * u, d * w)

    nose = s.nose_length * quad(nose_area, 0, 1)[0]
    body = fluted(R, d) * (s.handle_length - s.nose_length)
    a, rho = rc - s.cap_fillet, s.cap_fillet
    cap = math.pi * rc * rc * (s.cap_length - rho) + math.pi * (
        a * a * rho + a * math.pi * rho * rho / 2 + 2 * rho**3 / 3)
    return tip + shaft + nose + body + cap


def _composite_cylinders(s: ScrewdriverSpec):
    """Mass, COM z and inertia (about the COM: transverse, axial) of plain cylinders."""
    rs, R, rc = s.shaft_diameter / 2, s.handle_diameter / 2, s.cap_diameter / 2
    R_eff = R - s.flute_depth / 2  # the flutes' mean radius
    ins = s.shaft_insert_length
    cyl = [  # (density, radius, z0, z1)
        (s.steel_density, rs, 0.0, s.z_handle),
        (s.plastic_density, R_eff, s.z_handle, s.z_cap),
        (s.steel_density - s.plastic_density, rs, s.z_handle, s.z_handle + ins),
        (s.plastic_density, rc, s.z_cap, s.length),
    ]
    ms = [rho * math.pi * r * r * (z1 - z0) for rho, r, z0, z1 in cyl]
    m = sum(ms)
    zc = sum(mi * (z0 + z1) / 2 for mi, (_, _, z0, z1) in zip(ms, cyl, strict=True)) / m
    It = sum(mi * (3 * r * r + (z1 - z0) ** 2) / 12 + mi * ((z0 + z1) / 2 - zc) ** 2
             for mi, (_, r, z0, z1) in zip(ms, cyl, strict=True))
    Ia = sum(mi * r * r / 2 for mi, (_, r, _, _) in zip(ms, cyl, strict=True))
    return m, zc, It, Ia


def _inside_distance(parts, P):
    """For each point, its largest plane distance outside the nearest part (<= 0: inside)."""
    d = np.full(len(P), np.inf)
    for Vp, _ in parts:
        eq = ConvexHull(Vp).equations
        d = np.minimum(d, (P @ eq[:, :3].T + eq[:, 3]).max(axis=1))
    return d


# ---------------------------------------------------------------- the mesh


@pytest.mark.parametrize("spec", [
    SPEC,
    ScrewdriverSpec(n_flutes=0),
    ScrewdriverSpec(n_flutes=8, flute_depth=0.0003, handle_diameter=0.014, cap_diameter=0.012),
    ScrewdriverSpec(n_flutes=7, edge_length=0.0015, tip_thickness=0.0004, nose_diameter=0.0045),
], ids=["default", "smooth", "8flutes", "7flutes-coarse"])
def test_mesh_is_closed_outward_and_even(spec):
    V, F = spec.mesh()
    tm = trimesh.Trimesh(V, F, process=False)
    assert tm.is_watertight and tm.is_winding_consistent
    assert tm.volume > 0.0  # outward
    assert tm.euler_number == 2  # one sphere-like surface
    q = mesh_quality(V, F)
    h = spec.edge_length
    assert q.max_edge < 1.6 * h
    assert 0.4 * h < q.mean_edge < 1.1 * h
    assert math.degrees(q.min_angle) > 8.0
    # the extent: the blade end at z = 0, the cap top at the full length, the handle widest
    np.testing.assert_allclose(V[:, 2].min(), 0.0, atol=1e-12)
    np.testing.assert_allclose(V[:, 2].max(), spec.length, atol=1e-12)
    assert np.linalg.norm(V[:, :2], axis=1).max() == pytest.approx(spec.handle_diameter / 2)
    # the blade end is a flat face tip_thickness thick and a shaft diameter wide
    end = V[np.abs(V[:, 2]) < 1e-12]
    assert np.ptp(end[:, 1]) == pytest.approx(spec.tip_thickness, rel=1e-9)
    assert np.ptp(end[:, 0]) == pytest.approx(spec.shaft_diameter, rel=1e-9)
    # every face normal of the mid-shaft points away from the axis (outward, locally)
    c = tm.triangles_center
    mid = (c[:, 2] > spec.tip_length + 0.005) & (c[:, 2] < spec.z_handle - 0.005)
    radial = np.c_[c[mid, :2], np.zeros(mid.sum())]
    assert (np.einsum("ij,ij->i", radial, tm.face_normals[mid]) > 0).all()


def test_volume_matches_the_analytic_solids():
    V, F = SPEC.mesh()
    vol = trimesh.Trimesh(V, F, process=False).volume
    expected = _analytic_volume(SPEC)
    # the mesh is inscribed in the smooth solid: a little smaller, by < 1.5 %
    assert 0.985 * expected < vol < expected
    # the check sees the flutes: the same solids without them are too big for the mesh
    assert vol < 0.985 * _analytic_volume(ScrewdriverSpec(n_flutes=0))
    smooth = ScrewdriverSpec(n_flutes=0)
    vs = trimesh.Trimesh(*smooth.mesh(), process=False).volume
    assert 0.985 * _analytic_volume(smooth) < vs < _analytic_volume(smooth)


def test_mass_properties_match_composite_cylinders():
    m, zc, It, Ia = _composite_cylinders(SPEC)
    assert 0.010 < SPEC.mass < 0.020
    assert SPEC.mass == pytest.approx(m, rel=0.05)  # the cylinders ignore the nose's taper
    com = SPEC.com
    assert abs(com[0]) < 1e-5 and abs(com[1]) < 1e-5
    assert SPEC.z_handle < com[2] < SPEC.z_cap  # inside the handle
    assert com[2] == pytest.approx(zc, abs=0.002)
    I = SPEC.inertia_about_com  # noqa: E741
    np.testing.assert_allclose(I, I.T)
    assert np.abs(I - np.diag(np.diag(I))).max() < 1e-3 * I.max()  # axes are principal
    assert I[0, 0] == pytest.approx(It, rel=0.15)
    assert I[1, 1] == pytest.approx(It, rel=0.15)
    assert I[2, 2] == pytest.approx(Ia, rel=0.15)
    # the steel insert inside the handle counts: without it the tool is lighter
    lighter = ScrewdriverSpec(shaft_insert_length=1e-9)
    dm = (SPEC.steel_density - SPEC.plastic_density) * math.pi * 0.0015**2 * 0.02
    assert SPEC.mass - lighter.mass == pytest.approx(dm, rel=1e-6)


def test_spatial_inertia_is_about_the_blade_end():
    M = SPEC.spatial_inertia()
    assert M.IsPhysicallyValid()
    assert M.get_mass() == pytest.approx(SPEC.mass)
    np.testing.assert_allclose(M.get_com(), SPEC.com, atol=1e-15)
    I_Bo = M.CalcRotationalInertia().CopyToFullMatrix3()
    c = SPEC.com
    expected = SPEC.inertia_about_com + SPEC.mass * (c @ c * np.eye(3) - np.outer(c, c))
    np.testing.assert_allclose(I_Bo, expected, rtol=1e-9, atol=1e-15)


# ---------------------------------------------------------------- curvature


def test_curvature_on_the_shaft_and_the_flutes():
    S = SPEC.surface()
    assert S is not SPEC.surface()  # each run owns (and drops) its own
    rs, R, d, n = (SPEC.shaft_diameter / 2, SPEC.handle_diameter / 2, SPEC.flute_depth,
                   SPEC.n_flutes)

    def at(th, r, z):
        q = S.closest_point([(r + 2e-5) * math.cos(th), (r + 2e-5) * math.sin(th), z])
        return q, S.curvature_at(q.point, q.face)

    for th in (0.1, 1.0, 2.5, 4.0):  # shaft: 1/r across, 0 along
        q, c = at(th, rs, 0.03)
        assert c.k1 == pytest.approx(1 / rs, rel=0.10)
        assert abs(c.k2) < 0.02 / rs
        assert abs(c.d1[2]) < 0.05  # the curved direction is around the axis
        np.testing.assert_allclose(c.normal[:2] / np.linalg.norm(c.normal[:2]),
                                   [math.cos(th), math.sin(th)], atol=0.02)

    def profile_curvature(th):  # the polar curve r = R - d (1 - cos n th) / 2
        r = R - d / 2 * (1 - math.cos(n * th))
        r1 = -d / 2 * n * math.sin(n * th)
        r2 = -d / 2 * n * n * math.cos(n * th)
        return (r * r + 2 * r1 * r1 - r * r2) / (r * r + r1 * r1) ** 1.5

    for k in range(n):
        crest = 2 * math.pi * k / n
        for th, tol in ((crest, 0.05), (crest + 0.1, 0.05), (crest + math.pi / (2 * n), 0.10)):
            r = R - d / 2 * (1 - math.cos(n * th))
            q, c = at(th, r, 0.095)
            assert abs(math.atan2(q.point[1], q.point[0]) - math.atan2(math.sin(th),
                                                                       math.cos(th))) < 0.01
            assert c.k1 == pytest.approx(profile_curvature(th), rel=tol)
            assert abs(c.k2) < 5.0  # straight along the axis
        # the groove is concave across, shallowly (|k| << 1/R)
        q, c = at(crest + math.pi / n, R - d, 0.095)
        assert profile_curvature(crest + math.pi / n) < 0.0
        assert c.k2 < 0.0 and abs(c.k2) < 0.25 / R and abs(c.k1) < 0.05 / R


# ---------------------------------------------------------------- convex parts


def test_convex_parts_cover_the_tool(parts):
    V, F = SPEC.mesh()
    vol = trimesh.Trimesh(V, F, process=False).volume
    assert 6 <= len(parts) <= 30
    for Vp, Fp in parts:
        tm = trimesh.Trimesh(Vp, Fp, process=False)
        assert tm.is_watertight and tm.is_winding_consistent and tm.volume > 0
        assert tm.is_convex
        # every face is well above Drake's 5e-11 m^2 limit for hydroelastic faces
        assert tm.area_faces.min() > 1e-9
        # no part is much longer than wide (Drake's pressure rises toward its centroid)
        ext = np.ptp(Vp, axis=0)
        assert ext[2] <= SPEC.part_aspect * ext[:2].max() * (1 + 1e-9)
    # the blade and the thin shaft are covered: surface samples lie in the parts (<= 0.5 mm)
    tm = trimesh.Trimesh(V, F, process=False)
    P, _ = trimesh.sample.sample_surface(tm, 5000, seed=2)
    P = np.vstack((P, V))
    assert _inside_distance(parts, P).max() < 5e-4
    tip = V[V[:, 2] < 1e-9]
    assert _inside_distance(parts, tip).max() < 1e-6
    # the union's volume (Monte Carlo, 60k points in the bounding box, ~0.5 % noise) is the
    # mesh's + <10 %
    rng = np.random.default_rng(0)
    lo, hi = V.min(axis=0), V.max(axis=0)
    Q = lo + (hi - lo) * rng.random((60_000, 3))
    union = (_inside_distance(parts, Q) <= 0).mean() * np.prod(hi - lo)
    assert vol * 0.97 < union < vol * 1.10
    # the steel parts are the ones in front of the handle
    steel = SPEC.part_is_steel()
    assert any(steel) and not all(steel)
    for (Vp, _), st in zip(parts, steel, strict=True):
        assert st == (Vp[:, 2].max() <= SPEC.z_handle + 1e-3)


def test_convex_parts_come_from_the_cache(parts):
    hits = cp.cache_stats.hits
    t0 = time.perf_counter()
    again = ScrewdriverSpec().convex_parts()  # a new spec: no in-memory copy
    assert time.perf_counter() - t0 < 1.0
    assert cp.cache_stats.hits == hits + 1
    assert len(again) == len(parts)
    for (Va, Fa), (Vb, Fb) in zip(parts, again, strict=True):
        np.testing.assert_array_equal(Va, Vb)
        np.testing.assert_array_equal(Fa, Fb)


def test_contact_parts_keep_the_surface_within_their_tolerance(parts):
    """Drake's parts: the convex parts with fewer faces, every vertex of each original part
    within ``contact_tolerance`` of its simplified hull (which lies inside the original)."""
    from hom.geometry.hull_simplify import distance_to_hull

    assert SPEC.contact_tolerance == 0.0  # the experiments' default: the parts as they are
    for (Vp, Fp), (Vc, Fc) in zip(parts, SPEC.contact_parts(), strict=True):
        np.testing.assert_array_equal(Vp, Vc)
        np.testing.assert_array_equal(Fp, Fc)
    tol = 5e-5
    simplified = ScrewdriverSpec(contact_tolerance=tol)
    contact = simplified.contact_parts()
    assert len(contact) == len(parts)
    faces = [0, 0]
    for (Vp, Fp), (Vc, Fc) in zip(parts, contact, strict=True):
        assert distance_to_hull(Vp, Vc).max() <= tol + 1e-12
        assert distance_to_hull(Vc, Vp).max() <= 1e-12  # inside: a subset of the vertices
        tm = trimesh.Trimesh(Vc, Fc, process=False)
        assert tm.is_watertight and tm.is_convex and tm.volume > 0
        assert tm.area_faces.min() > 1e-9
        faces[0] += len(Fp)
        faces[1] += len(Fc)
    print(f"\ncontact parts: {faces[0]} -> {faces[1]} faces at {tol * 1e6:.0f} um")
    assert faces[1] < 0.8 * faces[0]
    assert simplified.geometry_key() != SPEC.geometry_key()
    assert simplified.part_is_steel() == SPEC.part_is_steel()


# ---------------------------------------------------------------- poses, dict, errors


def test_rest_pose_lies_on_the_table_groove_down():
    for table_z in (0.0, 0.7):
        X = SPEC.rest_pose(table_z)
        R = X.rotation().matrix()
        np.testing.assert_allclose(R @ [0, 0, 1], [-1, 0, 0], atol=1e-12)  # tip at +x
        com = X.multiply(SPEC.com)
        np.testing.assert_allclose(com[:2], 0.0, atol=1e-12)
        V, _ = SPEC.mesh()
        Vw = V @ R.T + X.translation()
        assert Vw[:, 2].min() == pytest.approx(table_z, abs=1e-12)
        assert SPEC.lowest_point_z(X) == pytest.approx(table_z, abs=1e-12)
        assert SPEC.lowest_point_z(X.GetAsMatrix4()) == pytest.approx(table_z, abs=1e-12)
        # world down is a groove's direction in the body; the lowest points are on the handle
        down_B = R.T @ [0, 0, -1]
        th = math.atan2(down_B[1], down_B[0])
        assert math.cos(SPEC.n_flutes * th) == pytest.approx(-1.0)
        low = V[Vw[:, 2] < table_z + 1e-6]
        assert (low[:, 2] > SPEC.z_handle).all() and (low[:, 2] <= SPEC.z_cap + 1e-9).all()
    # lying groove-down is lower than crest-down: the stable way to lie
    V, _ = SPEC.mesh()
    assert -V[:, 0].min() > SPEC.rest_pose().translation()[2]


def test_to_dict_round_trips():
    d = SPEC.to_dict()
    assert d["name"] == "screwdriver"
    assert json.loads(json.dumps(d)) == d
    assert ScrewdriverSpec(**d) == SPEC
    assert d["n_flutes"] == 6 and d["handle_diameter"] == 0.012


@pytest.mark.parametrize("kwargs, param", [
    ({"shaft_diameter": 0.013}, "shaft_diameter"),
    ({"shaft_length": -0.01}, "shaft_length"),
    ({"handle_length": 0.0}, "handle_length"),
    ({"n_flutes": -1}, "n_flutes"),
    ({"cap_diameter": 0.012}, "cap_diameter"),
    ({"tip_thickness": 0.003}, "tip_thickness"),
    ({"flute_depth": 0.002}, "flute_depth"),
    ({"nose_diameter": 0.02}, "nose_diameter"),
    ({"shaft_insert_length": 0.07}, "shaft_insert_length"),
    ({"steel_density": float("nan")}, "steel_density"),
    ({"name": ""}, "name"),
    ({"contact_tolerance": -1e-5}, "contact_tolerance"),
    ({"contact_tolerance": float("nan")}, "contact_tolerance"),
])
def test_bad_parameters_name_the_parameter(kwargs, param):
    with pytest.raises(HomError, match=f"ScrewdriverSpec.{param}:"):
        ScrewdriverSpec(**kwargs)


# ---------------------------------------------------------------- Drake


def test_register_and_drop_on_the_table(parts, tmp_path):
    from pydrake.geometry import Box, Convex, Mesh, Role
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import (
        AddMultibodyPlantSceneGraph,
        ContactModel,
        DiscreteContactApproximation,
    )
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from hom.sim.materials import hydro_props

    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 1e-3)
    plant.set_discrete_contact_approximation(DiscreteContactApproximation.kSap)
    plant.set_contact_model(ContactModel.kHydroelastic)  # no fallback: a bad mesh is loud
    body = plant.AddRigidBody("screwdriver", plant.AddModelInstance("object"),
                              SPEC.spatial_inertia())
    ids = SPEC.register(plant, body, dissipation=5.0, relaxation_time=0.01)
    plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform([0, 0, -0.025]),
                                    Box(0.6, 0.6, 0.05), "table",
                                    hydro_props(0.0, 0.8, 5.0, 0.01, rigid=True))
    plant.Finalize()
    assert len(ids) == len(parts)
    inspector = sg.model_inspector()
    for gid, (Vc, _) in zip(ids, SPEC.contact_parts(), strict=True):  # the contact parts
        path = inspector.GetShape(gid).source().path()
        assert sum(ln.startswith("v ") for ln in open(path)) == len(Vc)
    for gid, steel in zip(ids, SPEC.part_is_steel(), strict=True):
        assert isinstance(inspector.GetShape(gid), Convex)
        props = inspector.GetProximityProperties(gid)
        E = props.GetProperty("hydroelastic", "hydroelastic_modulus")
        assert E == (SPEC.steel_hydroelastic_modulus if steel else SPEC.hydroelastic_modulus)
        assert props.GetProperty("material", "relaxation_time") == 0.01
    visuals = inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(body.index()), Role.kIllustration)
    assert len(visuals) == 1 and isinstance(inspector.GetShape(visuals[0]), Mesh)
    obj = inspector.GetShape(visuals[0]).source().path()
    lines = open(obj).read().splitlines()
    n_v = len(SPEC.mesh()[0])
    assert sum(ln.startswith("vn ") for ln in lines) == n_v  # normals for the renderer
    assert sum(ln.startswith("f ") for ln in lines) == len(SPEC.mesh()[1])

    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pctx = plant.GetMyContextFromRoot(ctx)
    X0 = SPEC.rest_pose()
    plant.SetFreeBodyPose(pctx, body, RigidTransform(X0.rotation(),
                                                     X0.translation() + [0, 0, 0.005]))
    sim = Simulator(diagram, ctx)
    sim.AdvanceTo(0.3)
    X = plant.GetFreeBodyPose(pctx, body)
    assert np.isfinite(X.GetAsMatrix4()).all()
    com0, com = X0.multiply(SPEC.com), X.multiply(SPEC.com)
    print(f"\ndrop: COM height {com[2] * 1e3:.4f} mm (rest {com0[2] * 1e3:.4f} mm), "
          f"drift {np.linalg.norm(com[:2] - com0[:2]) * 1e3:.4f} mm, lowest point "
          f"{SPEC.lowest_point_z(X) * 1e3:.4f} mm")
    assert abs(com[2] - com0[2]) < 1e-3  # resting on the table
    assert np.linalg.norm(com[:2] - com0[:2]) < 1e-3  # did not roll or slide away
    v = plant.GetVelocities(pctx)
    assert np.linalg.norm(v[3:]) < 1e-3 and np.linalg.norm(v[:3]) < 0.05
    assert -5e-4 < SPEC.lowest_point_z(X) < 1e-4  # touching, barely penetrating


def test_the_geometry_key_is_the_meshes_content():
    """Same parameters, same key; the same parameters with a mesh built otherwise (one vertex
    moved by 0.1 mm) give another."""
    import copy

    a, b = ScrewdriverSpec(), ScrewdriverSpec()
    assert a.geometry_key() == b.geometry_key()
    moved = copy.deepcopy(a._mesh)
    moved.V[0, 0] += 1e-4
    b.__dict__["_mesh"] = moved  # what a change in the mesh construction would give
    b.__dict__["_parts"] = a._parts
    assert b.to_dict() == a.to_dict() and b.geometry_key() != a.geometry_key()
