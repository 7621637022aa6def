"""Build the diagram (scene + HOM controller), run it, and time it."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from hom.commands import Timeline
from hom.errors import HomError
from hom.hands.config import HandConfig
from hom.objects.cylinder import CylinderSpec
from hom.planner import PlannerWeights
from hom.sim.controller import ControllerGains, HomController
from hom.sim.scene import ContactSettings, SceneInfo, build_scene, object_pose_on_table


@dataclass
class Run:
    """A built, ready-to-simulate run."""

    diagram: object
    simulator: Simulator
    sim: SceneInfo
    controller: HomController
    cameras: list

    def close(self) -> None:
        """Drop the estimator's surfaces (libigl trees) now rather than at interpreter exit."""
        self.controller.surfaces = None


def palm_start_pose(config: HandConfig, cylinder: CylinderSpec) -> RigidTransform:
    """The palm's world pose at the pregrasp (the cylinder standing on the table)."""
    if config.pregrasp is None:
        raise HomError(f"{config.path}: no 'pregrasp' section; generate one with "
                       f"`hom hand init` or `hom hand pregrasp {config.path}`")
    X_OP = RigidTransform(RollPitchYaw(config.pregrasp.palm_rpy), config.pregrasp.palm_xyz)
    return object_pose_on_table(cylinder).multiply(X_OP)


def build_run(config: HandConfig, timeline: Timeline, *, cylinder: CylinderSpec | None = None,
              settings: ContactSettings | None = None, weights: PlannerWeights | None = None,
              gains: ControllerGains | None = None, watch_fingers: tuple[int, ...] = (),
              hand_path: list[str] | None = None, cameras=(),
              align_object_to_pinch: tuple[int, int] | None = None,
              estimate_contact: bool = True, extra=None) -> Run:
    """The simulation diagram for one hand, object and timeline.

    ``extra(builder, sim)``, if given, is called just before ``builder.Build()`` (to add,
    e.g., a Meshcat visualizer).
    """
    from hom.hands.search import require_description
    from hom.sim.render import add_camera
    from hom.sim.scene import set_initial_state

    require_description(config, hand_path)
    cylinder = cylinder or CylinderSpec()
    X_WP0 = palm_start_pose(config, cylinder)
    builder = DiagramBuilder()
    sim = build_scene(builder, config, X_WP0, cylinder, settings, hand_path)
    plant = sim.plant
    q_start_ctx = plant.CreateDefaultContext()
    q_hand = dict(config.healthy)
    q_hand.update(config.pregrasp.joints)
    for name, val in q_hand.items():
        if plant.HasJointNamed(name, sim.hand):
            j = plant.GetJointByName(name, sim.hand)
            lo, hi = j.position_lower_limits()[0], j.position_upper_limits()[0]
            q = plant.GetPositions(q_start_ctx)
            q[j.position_start()] = float(np.clip(val, lo, hi))
            plant.SetPositions(q_start_ctx, q)
    plant.SetFreeBodyPose(q_start_ctx, sim.object_body, object_pose_on_table(cylinder))
    q_start = plant.GetPositions(q_start_ctx)
    ctrl = builder.AddSystem(HomController(sim, timeline, q_start, weights, gains,
                                           watch_fingers))
    ctrl.set_name("hom_controller")
    if estimate_contact:
        from hom.sim.surfaces import ContactEstimator

        ctrl.surfaces = ContactEstimator(sim, list(range(1, len(sim.fingers) + 1)))
    builder.Connect(plant.get_state_output_port(), ctrl.GetInputPort("plant_state"))
    builder.Connect(sim.scene_graph.get_query_output_port(), ctrl.GetInputPort("query"))
    builder.Connect(plant.get_contact_results_output_port(),
                    ctrl.GetInputPort("contact_results"))
    builder.Connect(ctrl.GetOutputPort("actuation"), plant.get_actuation_input_port())
    builder.Connect(ctrl.GetOutputPort("palm_desired_state"),
                    plant.get_desired_state_input_port(sim.palm_base))
    cams = [add_camera(builder, sim.scene_graph, X) for X in cameras]
    if extra is not None:
        extra(builder, sim)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ctx = simulator.get_mutable_context()
    set_initial_state(sim, ctx, q_hand)
    if align_object_to_pinch is not None:
        _align_object(sim, ctx, align_object_to_pinch, cylinder)
    simulator.Initialize()
    return Run(diagram, simulator, sim, ctrl, cams)


def advance(run: Run, t_end: float, *, progress: bool = True, label: str = "",
            on_chunk=None, chunk: float = 0.1) -> float:
    """Simulate until ``t_end`` or the timeline's end; return the wall time spent."""
    sim = run.simulator
    t0 = time.perf_counter()
    show = progress and sys.stderr.isatty()
    while sim.get_context().get_time() < t_end - 1e-9:
        t_next = min(t_end, sim.get_context().get_time() + chunk)
        sim.AdvanceTo(t_next)
        if on_chunk is not None:
            on_chunk(run)
        if show:
            frac = t_next / t_end
            bar = "#" * int(30 * frac)
            rtf = t_next / max(time.perf_counter() - t0, 1e-9)
            sys.stderr.write(f"\r{label} [{bar:<30}] {t_next:5.2f}/{t_end:.2f} s  rtf {rtf:4.2f}")
            sys.stderr.flush()
        if run.controller.timeline.finished:
            break
    if show:
        sys.stderr.write("\n")
    return time.perf_counter() - t0


def _align_object(sim: SceneInfo, root_ctx, pair: tuple[int, int], cylinder) -> None:
    """Turn the (symmetric) cylinder about its axis so its body y-axis lies along the pinch.

    As in the paper (Results B): the cylinder frame's y-axis nearly parallel to the pinch
    axis, z its longitudinal axis.
    """
    from hom.sim.queries import witness_pair
    from hom.sim.scene import finger_geometries

    plant, sg = sim.plant, sim.scene_graph
    query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(root_ctx))
    obj_id = plant.GetCollisionGeometriesForBody(sim.object_body)[0]
    pts = [witness_pair(query, finger_geometries(sim, sim.fingers[k - 1].body_name), obj_id).p_W0
           for k in pair]
    d = pts[1] - pts[0]
    yaw = float(np.arctan2(d[1], d[0])) - np.pi / 2
    X = object_pose_on_table(cylinder)
    pc = plant.GetMyMutableContextFromRoot(root_ctx)
    plant.SetFreeBodyPose(pc, sim.object_body,
                          RigidTransform(RollPitchYaw(0.0, 0.0, yaw), X.translation()))
