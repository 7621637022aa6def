"""The centre of pressure from list-gathered binding calls equals the per-face loop's."""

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

from hom.sim.queries import centre_of_pressure, centre_of_pressure_reference


@pytest.mark.parametrize("representation", ["polygon", "triangle"])
def test_centre_of_pressure_matches_the_per_face_loop(representation):
    rep = {"polygon": HydroelasticContactRepresentation.kPolygon,
           "triangle": HydroelasticContactRepresentation.kTriangle}[representation]
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 1e-3)
    ball = plant.AddRigidBody("ball", SpatialInertia.SolidSphereWithMass(0.1, 0.01))
    soft = ProximityProperties()
    AddCompliantHydroelasticProperties(0.004, 1e6, soft)
    soft.AddProperty("material", "coulomb_friction", CoulombFriction(0.5, 0.5))
    plant.RegisterCollisionGeometry(ball, RigidTransform(), Sphere(0.01), "ball", soft)
    hard = ProximityProperties()
    AddRigidHydroelasticProperties(0.005, hard)
    hard.AddProperty("material", "coulomb_friction", CoulombFriction(0.5, 0.5))
    plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform([0, 0, -0.05]),
                                    Box(0.1, 0.1, 0.1), "ground", hard)
    plant.Finalize()
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    checked = 0
    for z, tilt in ((0.009, 0.0), (0.0085, 0.3), (0.008, -0.7)):
        plant.SetFreeBodyPose(pc, ball, RigidTransform(
            RigidTransform.Identity().rotation().MakeXRotation(tilt), [0.001, -0.002, z]))
        query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(ctx))
        for s in query.ComputeContactSurfaces(rep):
            for side in (True, False):
                a, b = centre_of_pressure(s, side), centre_of_pressure_reference(s, side)
                np.testing.assert_array_equal(a.cop_W, b.cop_W)
                np.testing.assert_array_equal(a.normal_W, b.normal_W)
                assert (a.area, a.n_faces, a.force_index) == (b.area, b.n_faces, b.force_index)
                assert a.n_faces > 3
                checked += 1
    assert checked == 6
