"""The centre of pressure from gathered binding calls equals the per-face loop's, and a finger's
single patch is merged as the general merge of several does it, to the bit."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddRigidHydroelasticProperties,
    Box,
    HydroelasticContactRepresentation,
    ProximityProperties,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from hom.sim.queries import (
    ContactPatch,
    centre_of_pressure,
    centre_of_pressure_reference,
    finger_contact_patches,
)


def _ball_on_ground(representation: str):
    """Contact surfaces of a compliant ball on a rigid box in three poses: (surfaces, the
    ball's geometry id, the box's)."""
    rep = {"polygon": HydroelasticContactRepresentation.kPolygon,
           "triangle": HydroelasticContactRepresentation.kTriangle}[representation]
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 1e-3)
    ball = plant.AddRigidBody("ball", SpatialInertia.SolidSphereWithMass(0.1, 0.01))
    soft = ProximityProperties()
    AddCompliantHydroelasticProperties(0.004, 1e6, soft)
    soft.AddProperty("material", "coulomb_friction", CoulombFriction(0.5, 0.5))
    ball_id = plant.RegisterCollisionGeometry(ball, RigidTransform(), Sphere(0.01), "ball", soft)
    hard = ProximityProperties()
    AddRigidHydroelasticProperties(0.005, hard)
    hard.AddProperty("material", "coulomb_friction", CoulombFriction(0.5, 0.5))
    ground_id = plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform([0, 0, -0.05]),
                                                Box(0.1, 0.1, 0.1), "ground", hard)
    plant.Finalize()
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    out = []
    for z, tilt in ((0.009, 0.0), (0.0085, 0.3), (0.008, -0.7)):
        plant.SetFreeBodyPose(pc, ball, RigidTransform(
            RigidTransform.Identity().rotation().MakeXRotation(tilt), [0.001, -0.002, z]))
        query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(ctx))
        out.extend(query.ComputeContactSurfaces(rep))
    return out, ball_id, ground_id


@pytest.mark.parametrize("representation", ["polygon", "triangle"])
def test_centre_of_pressure_matches_the_per_face_loop(representation):
    surfaces, _, _ = _ball_on_ground(representation)
    checked = 0
    for s in surfaces:
        for side in (True, False):
            a, b = centre_of_pressure(s, side), centre_of_pressure_reference(s, side)
            np.testing.assert_array_equal(a.cop_W, b.cop_W)
            np.testing.assert_array_equal(a.normal_W, b.normal_W)
            assert (a.area, a.n_faces, a.force_index) == (b.area, b.n_faces, b.force_index)
            assert a.n_faces > 3
            checked += 1
    assert checked == 6


def _merge_reference(patches: list[ContactPatch]) -> ContactPatch:
    """The merge of a finger's patches, weighted by their pressure integrals, for any count."""
    w = np.array([max(p.force_index, 1e-12) for p in patches])
    cop = sum(wi * p.cop_W for wi, p in zip(w, patches, strict=True)) / w.sum()
    nrm = sum(wi * p.normal_W for wi, p in zip(w, patches, strict=True))
    nrm = nrm / (np.linalg.norm(nrm) or 1.0)
    return ContactPatch(cop, nrm, sum(p.area for p in patches),
                        sum(p.n_faces for p in patches), float(w.sum()))


def test_a_single_patch_merges_as_several_do():
    surfaces, ball_id, ground_id = _ball_on_ground("polygon")
    for s in surfaces:
        got = finger_contact_patches([s], {1: {ball_id}}, ground_id)[1]
        finger_is_m = s.id_M() == ball_id
        ref = _merge_reference([centre_of_pressure_reference(s, finger_is_m)])
        np.testing.assert_array_equal(got.cop_W, ref.cop_W)
        np.testing.assert_array_equal(got.normal_W, ref.normal_W)
        assert (got.area, got.n_faces, got.force_index) == \
            (ref.area, ref.n_faces, ref.force_index)
        # the normal points out of the object (the box below), toward the finger
        assert got.normal_W[2] > 0.9
    # two geometries of one finger in contact: the general merge
    two = finger_contact_patches(surfaces[:2], {1: {ball_id}}, ground_id)[1]
    ref = _merge_reference([centre_of_pressure_reference(s, s.id_M() == ball_id)
                            for s in surfaces[:2]])
    np.testing.assert_array_equal(two.cop_W, ref.cop_W)
    assert two.n_faces == ref.n_faces
