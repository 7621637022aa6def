"""``hom hand check``: load a hand in the simulation scene and run a short self-test.

The scene is the experiments' own (:func:`hom.sim.scene.build_scene`), with the palm held
in the air far from the table and the cylinder. The test checks, and reports:

* **masses and inertias**: every body a joint moves has positive mass and a physically
  valid spatial inertia (positive definite, triangle inequality), the total mass and the
  hand's size are those of a hand (a 1000x error means wrong mesh or mass units);
* **rest**: at q = 0 and at the healthy pose, no contact forces between hand bodies (the
  scene's self-collision filter) and none with anything else;
* **each finger moves**: a joint-space PD law (torques within the config's effort limit)
  drives one finger at a time from the healthy pose toward the middle of its remaining
  range and back; the finger must get there, without any contact.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from hom.hands.config import HandConfig
from hom.hands.description import prepare_description
from hom.hands.search import require_description
from hom.sim.lifetime import release, weak_callback
from hom.sim.scene import SceneInfo, build_scene

PALM_HEIGHT = 0.6  # m above the table: nothing but the hand itself within reach
MOVE_S = 0.3  # s per finger motion (out, then back)
REACH_TOL = 0.05  # rad: a finger "got there" within this of its target, per joint
MASS_RANGE = (0.02, 10.0)  # kg: the total mass of a hand
SIZE_RANGE = (0.03, 1.0)  # m: palm origin to the farthest fingertip


@dataclass
class CheckItem:
    """One line of the report."""

    name: str
    ok: bool
    detail: str


@dataclass
class CheckReport:
    """The self-test's findings for one hand."""

    hand: str
    config_path: str
    items: list[CheckItem] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return all(i.ok for i in self.items)

    def add(self, name: str, ok: bool, detail: str) -> None:
        self.items.append(CheckItem(name, bool(ok), detail))

    def text(self) -> str:
        lines = [f"hand check: {self.hand} ({self.config_path})"]
        for i in self.items:
            lines.append(f"  [{'ok' if i.ok else 'FAIL':>4}] {i.name}: {i.detail}")
        verdict = "all checks passed" if self.ok else \
            f"{sum(not i.ok for i in self.items)} check(s) FAILED"
        lines.append(f"  {verdict} in {self.seconds:.1f} s")
        return "\n".join(lines)


class JointPd(LeafSystem):
    """Finger torques ``Kp (q_d - q) - Kd v`` (palm actuators zero: their PD holds it)."""

    def __init__(self, info: SceneInfo, kp: float, kd: float):
        super().__init__()
        plant = info.plant
        # Indices only, no Drake object, and a weak callback (hom.sim.lifetime): the
        # diagram's C++ side holds this system, so a reference back would keep the whole
        # diagram alive to the end of the process.
        self.nq = plant.num_positions()
        self.q_idx = np.asarray(info.hand_q_idx)
        self.v_idx = self.nq + np.asarray(info.hand_v_idx)
        self.act_idx = np.asarray(info.hand_actuator_idx)
        self.kp, self.kd = kp, kd
        self.q_d = np.zeros(len(self.q_idx))
        self.state = self.DeclareVectorInputPort(
            "plant_state", plant.num_positions() + plant.num_velocities())
        self.DeclareVectorOutputPort("actuation", plant.num_actuators(),
                                     weak_callback(self, "_calc"))

    def release(self) -> None:
        """Let the diagram go (:func:`hom.sim.lifetime.release`)."""
        release(self)

    def _calc(self, context, out: BasicVector) -> None:
        x = self.state.Eval(context)
        u = np.zeros(out.size())
        u[self.act_idx] = self.kp * (self.q_d - x[self.q_idx]) - self.kd * x[self.v_idx]
        out.SetFromVector(u)


def _contacts(info: SceneInfo, plant_ctx):
    """(body A name, body B name, |force| N) of every contact, hydroelastic or point."""
    plant = info.plant
    res = plant.get_contact_results_output_port().Eval(plant_ctx)
    inspector = info.scene_graph.model_inspector()
    out = []
    for k in range(res.num_hydroelastic_contacts()):
        c = res.hydroelastic_contact_info(k)
        s = c.contact_surface()
        a = plant.GetBodyFromFrameId(inspector.GetFrameId(s.id_M()))
        b = plant.GetBodyFromFrameId(inspector.GetFrameId(s.id_N()))
        out.append((a, b, float(np.linalg.norm(c.F_Ac_W().translational()))))
    for k in range(res.num_point_pair_contacts()):
        c = res.point_pair_contact_info(k)
        a, b = plant.get_body(c.bodyA_index()), plant.get_body(c.bodyB_index())
        out.append((a, b, float(np.linalg.norm(c.contact_force()))))
    return out


def _check_inertias(info: SceneInfo, report: CheckReport, ctx) -> None:
    plant = info.plant
    bad, total = [], 0.0
    moved = {b for f in info.fingers for b in f.bodies}
    for bi in plant.GetBodyIndices(info.hand):
        body = plant.get_body(bi)
        M = body.CalcSpatialInertiaInBodyFrame(ctx)
        m = M.get_mass()
        total += m
        composite = sum(plant.get_body(w.index()).CalcSpatialInertiaInBodyFrame(ctx).get_mass()
                        for w in plant.GetBodiesWeldedTo(body))
        if body.name() in moved and not composite > 0:
            bad.append(f"{body.name()} (mass {m:g})")
        elif m > 0 and not M.IsPhysicallyValid():
            bad.append(f"{body.name()} (inertia not physical)")
        elif m < 0:
            bad.append(f"{body.name()} (mass {m:g})")
    ok_mass = MASS_RANGE[0] <= total <= MASS_RANGE[1]
    detail = f"total {total * 1e3:.0f} g"
    if bad:
        detail += f"; not physical: {', '.join(bad)}"
    if not ok_mass:
        detail += f"; a hand weighs {MASS_RANGE[0]}-{MASS_RANGE[1]} kg (units?)"
    report.add("masses and inertias", not bad and ok_mass, detail)


def _check_size(info: SceneInfo, report: CheckReport, plant_ctx) -> None:
    plant = info.plant
    X_PW = info.palm_body.EvalPoseInWorld(plant_ctx).inverse()
    reach = max(float(np.linalg.norm(X_PW.multiply(
        plant.GetBodyByName(f.body_name, info.hand).EvalPoseInWorld(plant_ctx).translation())))
        for f in info.fingers)
    ok = SIZE_RANGE[0] <= reach <= SIZE_RANGE[1]
    report.add("size", ok, f"palm to farthest finger body {reach * 1e3:.0f} mm"
               + ("" if ok else f"; expected {SIZE_RANGE[0]}-{SIZE_RANGE[1]} m (mesh_units?)"))


def _check_mesh_units(config: HandConfig, hand_path, report: CheckReport) -> None:
    """The scene prepares the description with ``mesh_units: auto``; flag a config that differs.

    (Until the scene passes the config's ``mesh_units`` on, a manual override has no effect.)
    """
    declared = config.extra.get("mesh_units")
    loc = require_description(config, hand_path)
    if declared is None or loc.generated:
        return
    used = prepare_description(loc.path, config.palm).mesh_units
    ok = str(declared) == used
    report.add("mesh units", ok, f"config {declared}, scene uses {used} (auto-detected)"
               + ("" if ok else "; the scene ignores the config's mesh_units for now"))


def _set_hand(info: SceneInfo, plant_ctx, q_hand: np.ndarray) -> None:
    plant = info.plant
    q = plant.GetPositions(plant_ctx).copy()
    q[info.hand_q_idx] = q_hand
    plant.SetPositions(plant_ctx, q)
    plant.SetVelocities(plant_ctx, np.zeros(plant.num_velocities()))


def check_hand(config: HandConfig, hand_path: list[str] | None = None,
               move_s: float = MOVE_S) -> CheckReport:
    """Load ``config``'s hand in the scene and run the self-test (module docstring)."""
    t0 = time.perf_counter()
    report = CheckReport(config.name, str(config.path))
    builder = DiagramBuilder()
    info = build_scene(builder, config, RigidTransform([0.0, 0.0, PALM_HEIGHT]),
                       hand_path=hand_path)
    plant = info.plant
    n_dof = len(info.hand_q_idx)
    report.add("loads", True, f"{plant.num_bodies()} bodies, {n_dof} hand joints, "
               f"{len(info.fingers)} fingers, {plant.num_actuators() - 6} finger actuators")
    _check_mesh_units(config, hand_path, report)
    armature = config.armature + 1e-4
    kp = config.effort_limit / 0.25
    pd = builder.AddSystem(JointPd(info, kp, 2.0 * np.sqrt(kp * armature)))
    try:
        _self_test(config, info, builder, pd, report, move_s)
    finally:
        pd.release()  # the diagram goes with this call
    report.seconds = time.perf_counter() - t0
    return report


def _self_test(config: HandConfig, info: SceneInfo, builder: DiagramBuilder, pd: JointPd,
               report: CheckReport, move_s: float) -> None:
    """:func:`check_hand` once the joint PD is in the builder: rest contacts, moves."""
    plant = info.plant
    n_dof = len(info.hand_q_idx)
    palm_hold = builder.AddSystem(ConstantVectorSource(np.zeros(12)))
    builder.Connect(plant.get_state_output_port(), pd.state)
    builder.Connect(pd.get_output_port(), plant.get_actuation_input_port())
    builder.Connect(palm_hold.get_output_port(), plant.get_desired_state_input_port(
        info.palm_base))
    diagram = builder.Build()
    sim = Simulator(diagram)
    root = sim.get_mutable_context()
    pctx = plant.GetMyMutableContextFromRoot(root)
    from hom.sim.scene import set_initial_state

    set_initial_state(info, root, {})
    _check_inertias(info, report, pctx)
    _check_size(info, report, pctx)

    names = info.hand_joint_names
    lo = np.array([plant.GetJointByName(n, info.hand).position_lower_limits()[0] for n in names])
    hi = np.array([plant.GetJointByName(n, info.hand).position_upper_limits()[0] for n in names])
    healthy = np.clip([config.healthy.get(n, 0.0) for n in names], lo, hi)
    zero = np.clip(np.zeros(n_dof), lo, hi)
    for label, q in (("q = 0", zero), ("healthy pose", healthy)):
        _set_hand(info, pctx, q)
        cs = _contacts(info, pctx)
        self_c = [(a, b, f) for a, b, f in cs
                  if a.model_instance() == info.hand and b.model_instance() == info.hand]
        other = [(a, b, f) for a, b, f in cs if (a, b, f) not in self_c]
        detail = (f"{len(self_c)} self-contacts, max {max((f for *_, f in self_c), default=0):.3g}"
                  f" N; {len(other)} other contacts")
        if self_c or other:
            detail += ": " + ", ".join(f"{a.name()}-{b.name()} {f:.3g} N" for a, b, f in
                                       (self_c + other)[:4])
        report.add(f"no contact forces at rest ({label})", not self_c and not other, detail)

    _set_hand(info, pctx, healthy)
    pd.q_d = healthy.copy()
    sim.Initialize()
    t = root.get_time() + 0.1
    sim.AdvanceTo(t)
    pos = {n: i for i, n in enumerate(names)}
    for f in info.fingers:
        idx = np.array([pos[j] for j in f.joint_names])
        target = healthy.copy()
        target[idx] = healthy[idx] + 0.5 * (hi[idx] - healthy[idx])
        touched, worst = set(), 0.0
        reached = []
        for goal in (target, healthy):
            pd.q_d = goal
            for _ in range(3):
                t += move_s / 3
                sim.AdvanceTo(t)
                for a, b, _force in _contacts(info, pctx):
                    if a.name() in f.bodies or b.name() in f.bodies:
                        touched.add(f"{a.name()}-{b.name()}")
            q = plant.GetPositions(pctx)[info.hand_q_idx]
            err = float(np.abs(q[idx] - goal[idx]).max())
            worst = max(worst, err)
            reached.append(err < REACH_TOL and np.all(np.isfinite(q)))
        travel = float(np.abs(target[idx] - healthy[idx]).max())
        ok = all(reached) and not touched
        detail = (f"{len(idx)} joints moved {travel:.2f} rad out and back, worst error "
                  f"{worst:.3f} rad")
        if touched:
            detail += f"; contact {', '.join(sorted(touched))}"
        report.add(f"finger {f.name} moves without contact", ok, detail)


__all__ = ["CheckItem", "CheckReport", "check_hand"]
