"""Build the diagram (scene + HOM controller), run it, and time it."""

from __future__ import annotations

import os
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
from hom.objects import ObjectSpec
from hom.objects.cylinder import CylinderSpec
from hom.planner import PlannerWeights
from hom.sim.contact_message import add_contact_message
from hom.sim.controller import ControllerGains, HomController
from hom.sim.lifetime import fresh_context
from hom.sim.scene import ContactSettings, SceneInfo, build_scene, object_pose_on_table
from hom.sweep import PROGRESS_ENV


@dataclass
class Run:
    """A built, ready-to-simulate run."""

    diagram: object
    simulator: Simulator
    sim: SceneInfo
    controller: HomController
    cameras: list

    closed: bool = False

    def close(self) -> None:
        """End the run: its record stays (``controller.log``, ``controller.timeline``, the
        simulator's context), its Drake objects can go.

        The controller lets go of the plant, its frames and ports and the estimator's
        surfaces (libigl trees; :meth:`HomController.release`): then, once nothing else holds
        this run, the collector frees its diagram. Without it a process running several
        simulations kept every one's diagram to its end."""
        self.controller.release()
        self.closed = True


def palm_start_pose(config: HandConfig, obj: ObjectSpec, pregrasp=None) -> RigidTransform:
    """The palm's world pose at the pregrasp (``palm_in_object``, the object at rest on the
    table); ``pregrasp`` defaults to the config's (the cylinder's)."""
    pregrasp = pregrasp or config.pregrasp
    if pregrasp is None:
        raise HomError(f"{config.path}: no 'pregrasp' section; generate one with "
                       f"`hom hand init` or `hom hand pregrasp {config.path}`")
    X_OP = RigidTransform(RollPitchYaw(pregrasp.palm_rpy), pregrasp.palm_xyz)
    return object_pose_on_table(obj).multiply(X_OP)


def build_run(config: HandConfig, timeline: Timeline, *, obj: ObjectSpec | None = None,
              settings: ContactSettings | None = None, weights: PlannerWeights | None = None,
              gains: ControllerGains | None = None, watch_fingers: tuple[int, ...] = (),
              hand_path: list[str] | None = None, cameras=(),
              align_object_to_pinch: tuple[int, int] | None = None,
              estimate_contact: bool = True, extra=None, pregrasp=None,
              observe_tool_axis: bool = False) -> Run:
    """The simulation diagram for one hand, object (the cylinder by default) and timeline.

    ``pregrasp`` (a :class:`hom.hands.config.Pregrasp`) overrides the config's: the start
    joints and the palm pose in the object frame.

    ``extra(builder, sim)``, if given, is called just before ``builder.Build()`` (to add,
    e.g., a Meshcat visualizer).
    """
    from hom.hands.search import require_description
    from hom.sim.render import add_camera
    from hom.sim.scene import set_initial_state

    require_description(config, hand_path)
    obj = obj or CylinderSpec()
    pregrasp = pregrasp or config.pregrasp
    X_WP0 = palm_start_pose(config, obj, pregrasp)
    builder = DiagramBuilder()
    sim = build_scene(builder, config, X_WP0, obj, settings, hand_path)
    plant = sim.plant
    q_start_ctx = fresh_context(plant)
    q_hand = dict(config.healthy)
    q_hand.update(pregrasp.joints)
    for name, val in q_hand.items():
        if plant.HasJointNamed(name, sim.hand):
            j = plant.GetJointByName(name, sim.hand)
            lo, hi = j.position_lower_limits()[0], j.position_upper_limits()[0]
            q = plant.GetPositions(q_start_ctx)
            q[j.position_start()] = float(np.clip(val, lo, hi))
            plant.SetPositions(q_start_ctx, q)
    plant.SetFreeBodyPose(q_start_ctx, sim.object_body, object_pose_on_table(obj))
    q_start = plant.GetPositions(q_start_ctx)
    ctrl = builder.AddSystem(HomController(sim, timeline, q_start, weights, gains,
                                           watch_fingers, observe_tool_axis))
    ctrl.set_name("hom_controller")
    if estimate_contact:
        from hom.sim.surfaces import ContactEstimator

        ctrl.surfaces = ContactEstimator(sim, list(range(1, len(sim.fingers) + 1)))
    builder.Connect(plant.get_state_output_port(), ctrl.GetInputPort("plant_state"))
    builder.Connect(sim.scene_graph.get_query_output_port(), ctrl.GetInputPort("query"))
    builder.Connect(add_contact_message(builder, plant).get_output_port(0),
                    ctrl.GetInputPort("contact_message"))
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
        _align_object(sim, ctx, align_object_to_pinch, obj)
    simulator.Initialize()
    return Run(diagram, simulator, sim, ctrl, cams)


def advance(run: Run, t_end: float, *, progress: bool = True, label: str = "",
            on_chunk=None, chunk: float = 0.1) -> float:
    """Simulate until ``t_end`` or the timeline's end; return the wall time spent.

    With ``HOM_PROGRESS_FILE`` set (by :mod:`hom.sweep`, which runs hands side by side),
    every chunk also writes ``"<simulated time> <t_end>"`` to that file."""
    if run.closed:
        raise HomError("this run was closed (Run.close): build a new one with build_run")
    sim = run.simulator
    t0 = time.perf_counter()
    show = progress and sys.stderr.isatty()
    progress_file = os.environ.get(PROGRESS_ENV)
    while sim.get_context().get_time() < t_end - 1e-9:
        t_next = min(t_end, sim.get_context().get_time() + chunk)
        sim.AdvanceTo(t_next)
        if on_chunk is not None:
            on_chunk(run)
        if progress_file:
            _write_progress(progress_file, t_next, t_end)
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


def _write_progress(path: str, t: float, t_end: float) -> None:
    """One line, moved into place whole so that a reader never sees half of it."""
    tmp = f"{path}.{os.getpid()}.tmp"
    try:
        with open(tmp, "w") as f:
            f.write(f"{t:.3f} {t_end:.3f}\n")
        os.replace(tmp, path)
    except OSError:
        pass  # progress is a courtesy: a full disk or a removed folder must not stop the run


def _align_object(sim: SceneInfo, root_ctx, pair: tuple[int, int], obj: ObjectSpec) -> None:
    """Turn the (symmetric) cylinder about its axis so its body y-axis lies along the pinch.

    As in the paper (Results B): the cylinder frame's y-axis nearly parallel to the pinch
    axis, z its longitudinal axis.
    """
    from hom.sim.queries import witness_pair
    from hom.sim.scene import finger_geometries

    plant, sg = sim.plant, sim.scene_graph
    query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(root_ctx))
    pts = [witness_pair(query, finger_geometries(sim, sim.fingers[k - 1].body_name),
                        sim.object_ids).p_W0
           for k in pair]
    d = pts[1] - pts[0]
    yaw = float(np.arctan2(d[1], d[0])) - np.pi / 2
    X = object_pose_on_table(obj)
    pc = plant.GetMyMutableContextFromRoot(root_ctx)
    plant.SetFreeBodyPose(pc, sim.object_body,
                          RigidTransform(RollPitchYaw(0.0, 0.0, yaw), X.translation()))
