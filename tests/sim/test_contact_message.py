"""The contact message's centres of pressure equal the binding's per-face ones to rounding, with
the same faces, ids and normal orientation; bad bytes are refused."""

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
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from hom.sim.contact_message import (
    ROW,
    ContactMessageReader,
    ContactOwners,
    add_contact_message,
    surface_patches,
)
from hom.sim.queries import centre_of_pressure, contact_patches_by_owner, plant_contact_surfaces


def _friction(props: ProximityProperties) -> None:
    props.AddProperty("material", "coulomb_friction", CoulombFriction(0.5, 0.5))


def _balls_on_ground(representation: str):
    """Two compliant balls of one body pressed into a rigid box, tilted, and a third, rigid,
    box on top of one of them (the ball then is N of one surface and M of another): the
    plant's contact results after two steps, as surfaces and as the message."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 1e-3)
    plant.set_contact_surface_representation(
        {"polygon": HydroelasticContactRepresentation.kPolygon,
         "triangle": HydroelasticContactRepresentation.kTriangle}[representation])
    body = plant.AddRigidBody("balls", SpatialInertia.SolidSphereWithMass(0.1, 0.01))
    soft = ProximityProperties()
    AddCompliantHydroelasticProperties(0.003, 1e6, soft)
    _friction(soft)
    balls = [plant.RegisterCollisionGeometry(body, RigidTransform([x, 0, 0]), Sphere(0.01),
                                             f"ball{i}", soft)
             for i, x in enumerate((-0.015, 0.015))]
    hard = ProximityProperties()
    AddRigidHydroelasticProperties(0.005, hard)
    _friction(hard)
    ground = plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform([0, 0, -0.05]),
                                             Box(0.1, 0.1, 0.1), "ground", hard)
    lid = plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform([0.015, 0, 0.0675]),
                                          Box(0.02, 0.02, 0.1), "lid", hard)
    plant.Finalize()
    message = add_contact_message(builder, plant)
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    plant.SetFreeBodyPose(pc, body, RigidTransform(RollPitchYaw(0.2, -0.03, 0.3),
                                                   [0.001, -0.002, 0.0085]))
    Simulator(diagram, ctx).AdvanceTo(0.002)  # the plant's (sampled) results: its last step's
    surfaces = plant_contact_surfaces(plant.get_contact_results_output_port().Eval(pc))
    value = message.get_output_port(0).EvalAbstract(message.GetMyContextFromRoot(ctx))
    data = ContactMessageReader().serialize(value)  # (the value lives in ctx)
    return surfaces, data, balls, [ground, lid], (diagram, ctx)


@pytest.mark.parametrize("representation", ["polygon", "triangle"])
def test_rows_equal_the_per_face_centres_of_pressure(representation):
    surfaces, data, _, _, _keep = _balls_on_ground(representation)
    rows = ContactMessageReader().rows(data)
    assert len(rows) == len(surfaces) >= 3
    for r, s in zip(rows, surfaces, strict=True):
        assert (int(r[0]), int(r[1])) == (s.id_M().get_value(), s.id_N().get_value())
        ref = centre_of_pressure(s, finger_side_is_M=True)  # normal out of N into M
        assert int(r[9]) == ref.n_faces == s.num_faces() > 10
        np.testing.assert_allclose(r[2:5], ref.cop_W, rtol=0, atol=1e-15)
        np.testing.assert_allclose(r[5:8], ref.normal_W, rtol=0, atol=1e-12)
        assert r[8] == pytest.approx(ref.area, rel=1e-12)
        assert r[10] == pytest.approx(ref.force_index, rel=1e-12)
        assert ref.force_index > 0.0


def test_patches_merge_and_orient_as_the_binding_path():
    surfaces, data, balls, objects, _keep = _balls_on_ground("polygon")
    owner = {b: 1 for b in balls}
    want = contact_patches_by_owner(surfaces, owner, set(objects))
    got = ContactMessageReader(rows=1).patches(  # one row: it grows
        data, ContactOwners({b.get_value(): 1 for b in balls}, {o.get_value() for o in objects}))
    assert set(got) == set(want) == {1}
    g, w = got[1], want[1]
    assert g.n_faces == w.n_faces == sum(s.num_faces() for s in surfaces)
    assert g.area == pytest.approx(w.area, rel=1e-12)
    np.testing.assert_allclose(g.cop_W, w.cop_W, rtol=0, atol=1e-15)
    np.testing.assert_allclose(g.normal_W, w.normal_W, rtol=0, atol=1e-12)
    assert g.force_index == pytest.approx(w.force_index, rel=1e-12)
    # the lid presses down, the ground up: the merged normal is the ground's, out of it
    assert g.normal_W[2] > 0.5
    # one ball alone against the lid: its normal points down, out of the lid
    lid_only = ContactMessageReader().patches(
        data, ContactOwners({balls[1].get_value(): 2}, {objects[1].get_value()}))
    assert lid_only[2].normal_W[2] < -0.9


def test_bad_bytes_are_refused():
    _, message, _, _, _ = _balls_on_ground("polygon")
    data = bytearray(message)
    out = np.empty((8, ROW))
    assert surface_patches(np.frombuffer(bytes(data), np.uint8), out) >= 3
    for cut in range(0, len(data) - 1, 5):  # every length is checked before it is read
        assert surface_patches(np.frombuffer(bytes(data[:cut]), np.uint8), out) == -1
    assert surface_patches(np.frombuffer(bytes(data), np.uint8), out[:1]) <= -3
    renamed = bytes(data).replace(b"Id(", b"Xd(", 1)
    assert surface_patches(np.frombuffer(renamed, np.uint8), out) == -2
