"""The scene's contact set-up: the discrete approximation; finger-cylinder contact is
hydroelastic (compliant finger, rigid cylinder), cylinder-table contact is a point pair (both
rigid) unless the cylinder is compliant."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.geometry import HydroelasticContactRepresentation
from pydrake.math import RigidTransform
from pydrake.multibody.plant import DiscreteContactApproximation
from pydrake.systems.framework import DiagramBuilder

from hom.errors import HomError
from hom.hands.search import load_hand
from hom.objects.cylinder import CylinderSpec
from hom.sim.runner import palm_start_pose
from hom.sim.scene import ContactSettings, build_scene, finger_geometries, set_initial_state


def _scene(settings: ContactSettings | None = None, obj: CylinderSpec | None = None):
    cfg = load_hand("custom_a")
    b = DiagramBuilder()
    info = build_scene(b, cfg, palm_start_pose(cfg, CylinderSpec()), obj, settings=settings)
    diagram = b.Build()
    ctx = diagram.CreateDefaultContext()
    set_initial_state(info, ctx, dict(cfg.healthy) | dict(cfg.pregrasp.joints))
    # Settled: 0.1 mm into the table (at exactly zero depth there is no contact to report).
    pc = info.plant.GetMyMutableContextFromRoot(ctx)
    X = info.plant.EvalBodyPoseInWorld(pc, info.object_body)
    info.plant.SetFreeBodyPose(pc, info.object_body,
                               RigidTransform(X.rotation(), X.translation() - [0, 0, 1e-4]))
    return cfg, info, ctx


def _contacts(info, ctx):
    """Contact pairs as sets of geometry ids: hydroelastic surfaces and point pairs."""
    query = info.scene_graph.get_query_output_port().Eval(
        info.scene_graph.GetMyContextFromRoot(ctx))
    surfaces, points = query.ComputeContactSurfacesWithFallback(
        HydroelasticContactRepresentation.kPolygon)
    return ([{s.id_M(), s.id_N()} for s in surfaces], [{p.id_A, p.id_B} for p in points])


def test_default_contact_settings_are_the_readme_ones():
    s, c = ContactSettings(), CylinderSpec()
    assert (s.time_step, s.discrete_approximation, s.hand_modulus) == (1e-3, "sap", 1.0e6)
    assert (s.hand_resolution_hint, c.resolution_hint, c.compliant) == (0.005, 0.006, False)
    assert c.hydroelastic_modulus == 5.0e6


@pytest.mark.parametrize("name, expected", [
    ("lagged", DiscreteContactApproximation.kLagged),
    ("similar", DiscreteContactApproximation.kSimilar)])
def test_discrete_approximation_is_applied(name, expected):
    _, info, _ = _scene(ContactSettings(discrete_approximation=name))
    assert info.plant.get_discrete_contact_approximation() == expected


def test_unknown_discrete_approximation_names_the_setting():
    with pytest.raises(HomError, match="discrete_approximation 'tamsi'.*sap"):
        _scene(ContactSettings(discrete_approximation="tamsi"))


def _finger_pushed_into_cylinder(info, ctx, depth: float = 0.003) -> set:
    """Move the cylinder ``depth`` into finger 1's distal link (and 1 cm up, off the table);
    the finger's geometry ids."""
    from hom.sim.queries import witness_pair

    plant = info.plant
    pc = plant.GetMyMutableContextFromRoot(ctx)
    finger = finger_geometries(info, info.fingers[0].body_name)
    query = info.scene_graph.get_query_output_port().Eval(
        info.scene_graph.GetMyContextFromRoot(ctx))
    w = witness_pair(query, finger, info.object_ids)
    assert 0.0 < w.distance < 0.05  # the pregrasp: near, not touching
    X = plant.EvalBodyPoseInWorld(pc, info.object_body)
    shift = -w.n_W * (w.distance + depth) + np.array([0.0, 0.0, 0.01])
    plant.SetFreeBodyPose(pc, info.object_body,
                          RigidTransform(X.rotation(), X.translation() + shift))
    return set(finger)


def test_rigid_cylinder_point_contact_on_table_hydroelastic_with_finger():
    _, info, ctx = _scene()
    plant = info.plant
    obj = set(info.object_ids)
    table = set(plant.GetCollisionGeometriesForBody(plant.world_body()))
    hydro, points = _contacts(info, ctx)
    # At rest on the rigid table: a point pair (Drake's fallback for rigid-rigid), nothing else.
    assert [p for p in points if p & obj] == [obj | table]
    assert not any(p & obj for p in hydro)
    finger = _finger_pushed_into_cylinder(info, ctx)
    hydro, points = _contacts(info, ctx)
    assert any(p & obj and p & finger for p in hydro)
    assert not any(p & obj for p in points)  # off the table, and the finger is hydroelastic


def test_compliant_cylinder_is_hydroelastic_on_the_table_too():
    _, info, ctx = _scene(obj=CylinderSpec(compliant=True))
    plant = info.plant
    obj = set(info.object_ids)
    table = set(plant.GetCollisionGeometriesForBody(plant.world_body()))
    hydro, points = _contacts(info, ctx)
    assert any(p & obj and p & table for p in hydro)
    assert not any(p & obj for p in points)
    finger = _finger_pushed_into_cylinder(info, ctx)
    hydro, _ = _contacts(info, ctx)
    assert any(p & obj and p & finger for p in hydro)
