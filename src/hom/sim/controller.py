"""The HOM controller as a Drake system, updating at 500 Hz beside a 1 kHz simulation.

Per update (DESIGN "The pipeline"):

1. GCFs for each commanded finger from witness points (Methods B).
2. References from the finger's sub-assembly; the anti-windup clamp of ``v_sep,ref``.
3. The per-finger motion planner (eq. 2) gives ``u_ref``.
4. ``u_ref`` is integrated into ``θ_ref``; inverse dynamics tracks ``θ_ref, u_ref``:
   ``τ = M(q) (k_p (θ_ref − θ) + k_d (u_ref − u)) + C(q, v) − τ_g(q)`` on the finger joints.
5. The palm's desired pose integrates the commanded palm body twist; stiff implicit PD
   (SAP) tracks it, with gravity feed-forward.

Ports: ``plant_state`` (in), ``query`` (in, SceneGraph QueryObject), ``contact_results``
(in, the plant's, for the hydroelastic contact surfaces), ``actuation`` (out,
the plant's full actuation vector), ``palm_desired_state`` (out, for the palm base PD).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject
from pydrake.multibody.plant import ContactResults
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from hom.commands import Command, Observation, Timeline
from hom.gcf import SEP, gcf_from_witness
from hom.planner import FingerPlanner, PlannerWeights, clamp_separation
from hom.sim.queries import (
    finger_contact_patches,
    min_distance,
    plant_contact_surfaces,
    witness_pair,
)
from hom.sim.scene import SceneInfo, finger_geometries
from hom.spatial import adjoint, exp_twist, inv_T, log_so3, rpy_from_rotation
from hom.subassembly import (
    equal_pinch_force,
    fingers_in,
    pinch_frame,
    pusher_object_twist,
    shared_separation,
)

CONTROL_PERIOD = 0.002


@dataclass(frozen=True)
class ControllerGains:
    """Inverse-dynamics gains (1/s^2, 1/s) and the anti-windup distance (m)."""

    kp: float = 2500.0
    kd: float = 100.0
    antiwindup_distance: float = 0.003
    contact_query_distance: float = 0.002  # compute contact patches below this distance
    impedance_engage_distance: float = 0.006  # a force command acts below this distance
    k_impedance: float = 250.0  # N/m: force = k (reference penetration - penetration)


@dataclass
class _Finger:
    """Everything the loop needs about one finger, resolved once."""

    number: int
    name: str
    body: object
    frame: object
    hand_pos: np.ndarray  # positions of its joints in the hand arrays
    v_idx: np.ndarray  # its joints' columns in the plant's v
    q_idx: np.ndarray
    axis_B: np.ndarray
    geom_ids: list
    all_ids: list  # collision geometry of every link the finger moves
    planner: FingerPlanner
    healthy: np.ndarray


@dataclass
class StepLog:
    """One controller update's record (per finger arrays keyed by finger number)."""

    t: float
    phase: str
    q: np.ndarray
    v: np.ndarray
    theta_ref: np.ndarray
    u_ref: np.ndarray
    v_ref: dict[int, np.ndarray] = field(default_factory=dict)
    v_meas: dict[int, np.ndarray] = field(default_factory=dict)
    distance: dict[int, float] = field(default_factory=dict)
    clearance: dict[int, float] = field(default_factory=dict)
    contact: dict[int, bool] = field(default_factory=dict)
    force: dict[int, float] = field(default_factory=dict)
    normal: dict[int, np.ndarray] = field(default_factory=dict)  # L1.x in world
    action_point: dict[int, np.ndarray] = field(default_factory=dict)  # C1 in world
    object_ref: dict[int, np.ndarray] = field(default_factory=dict)  # V_PB0,ref per finger
    pinch_frame: np.ndarray | None = None  # T_B0M
    object_twist: np.ndarray = field(default_factory=lambda: np.zeros(6))
    object_pose: np.ndarray = field(default_factory=lambda: np.eye(4))
    solve_s: float = 0.0  # planner solves, all fingers
    gcf_s: float = 0.0  # GCF computation (witness / contact frames, estimation), all fingers
    update_s: float = 0.0  # the whole controller update
    wall: float = 0.0  # perf_counter at the start of the update
    n_solves: int = 0
    n_polygons: int = 0  # hydroelastic contact polygons between fingers and the object


class HomController(LeafSystem):
    """Relative-contact-velocity control of a hand-object mechanism (paper Methods B-D)."""

    def __init__(self, scene: SceneInfo, timeline: Timeline,
                 q_start: np.ndarray, weights: PlannerWeights | None = None,
                 gains: ControllerGains | None = None, watch_fingers: tuple[int, ...] = (),
                 observe_tool_axis: bool = False):
        super().__init__()
        # Observations about the object's long axis (its z) for free fingers, used by the
        # screwdriver's retract phases: off by default, they cost a frame per free finger.
        self.observe_tool_axis = observe_tool_axis
        # The scene's plant is also the dynamics model, evaluated in a context of its own.
        self.scene = scene
        self.plant = scene.plant
        self.ctx = self.plant.CreateDefaultContext()
        self.timeline = timeline
        self.weights = weights or PlannerWeights.default()
        self.gains = gains or ControllerGains()
        self.watch = tuple(watch_fingers)
        self.log: list[StepLog] = []
        nx = self.plant.num_multibody_states()
        self.nq, self.nv = self.plant.num_positions(), self.plant.num_velocities()
        self.n_act = scene.plant.num_actuators()
        self.hand_q = scene.hand_q_idx
        self.hand_v = scene.hand_v_idx
        self.palm_frame = scene.palm_body.body_frame()
        self.obj_body = scene.object_body
        self.obj_frame = self.obj_body.body_frame()
        cfg = scene.config
        names = scene.hand_joint_names
        pos = {n: i for i, n in enumerate(names)}
        lower = np.array([self.plant.GetJointByName(n, scene.hand).position_lower_limits()[0]
                          for n in names])
        upper = np.array([self.plant.GetJointByName(n, scene.hand).position_upper_limits()[0]
                          for n in names])
        self.lower, self.upper = lower, upper
        healthy_all = np.clip(np.array([cfg.healthy.get(n, 0.0) for n in names]), lower, upper)
        self.obj_id = tuple(scene.object_ids)  # the object's geometries (convex parts)
        self.fingers: list[_Finger] = []
        for k, fi in enumerate(scene.fingers, start=1):
            hp = np.array([pos[j] for j in fi.joint_names])
            body = self.plant.GetBodyByName(fi.body_name, scene.hand)
            all_ids = []
            for bname in fi.bodies:
                all_ids.extend(scene.plant.GetCollisionGeometriesForBody(
                    scene.plant.GetBodyByName(bname, scene.hand)))
            self.fingers.append(_Finger(
                number=k, name=fi.name, body=body, frame=body.body_frame(), hand_pos=hp,
                v_idx=fi.v_idx, q_idx=fi.q_idx, axis_B=fi.distal_axis_B,
                geom_ids=finger_geometries(scene, fi.body_name), all_ids=all_ids,
                planner=FingerPlanner(fi.lower, fi.upper, cfg.velocity_limit, CONTROL_PERIOD,
                                      self.weights),
                healthy=healthy_all[hp]))
        self._weights_cache: dict[tuple[str, ...], PlannerWeights] = {}
        self.q_start = np.asarray(q_start, float)
        self.T_W_palm0 = scene.T_W_palm0.GetAsMatrix4()

        self.state_port = self.DeclareVectorInputPort("plant_state", nx)
        self.query_port = self.DeclareAbstractInputPort(
            "query", AbstractValue.Make(QueryObject()))
        self.contact_port = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults()))
        nh = len(names)
        # Discrete state: [theta_ref (nh), u_ref (nh), tau (n_act), palm q_des (6), palm v_des (6)]
        self._sl = {
            "theta": slice(0, nh), "u": slice(nh, 2 * nh),
            "tau": slice(2 * nh, 2 * nh + self.n_act),
            "palm_q": slice(2 * nh + self.n_act, 2 * nh + self.n_act + 6),
            "palm_v": slice(2 * nh + self.n_act + 6, 2 * nh + self.n_act + 12),
        }
        x0 = np.zeros(2 * nh + self.n_act + 12)
        x0[self._sl["theta"]] = self.q_start[self.hand_q]
        self._xd = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(CONTROL_PERIOD, 0.0, self._update)
        self.DeclareVectorOutputPort("actuation", self.n_act, self._out_tau,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("palm_desired_state", 12, self._out_palm,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.T_palm_des = self.T_W_palm0.copy()
        self.commanded: Command = Command()
        self.surfaces = None  # optional closest-point structures (hom.sim.surfaces)
        self.pinch_frame: np.ndarray | None = None  # T_B0M while a pinch holds a pusher
        self.pinch_R_PM0 = np.eye(3)
        self.pusher_finger: int | None = None

    # ------------------------------------------------------------------ outputs
    def _out_tau(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._xd).value()[self._sl["tau"]])

    def _out_palm(self, context, output: BasicVector) -> None:
        x = context.get_discrete_state(self._xd).value()
        output.SetFromVector(np.concatenate([x[self._sl["palm_q"]], x[self._sl["palm_v"]]]))

    # ------------------------------------------------------------------ helpers
    def weights_for(self, zero: tuple[str, ...]) -> PlannerWeights:
        if zero not in self._weights_cache:
            self._weights_cache[zero] = self.weights.with_zero(*zero) if zero else self.weights
        return self._weights_cache[zero]

    def _palm_coordinates(self, T_des: np.ndarray) -> np.ndarray:
        T_rel = inv_T(self.T_W_palm0) @ T_des
        r, p, y = rpy_from_rotation(T_rel[:3, :3])
        return np.array([*T_rel[:3, 3], y, p, r])

    def _contact_gcf(self, f: _Finger, patch, w, X_WB1, X_WO, axis_W):
        """GCFs in contact (Methods B): from the centre of pressure of the contact surface.

        The origins are the points of each body's surface closest to the CoP, the normals
        point from the CoP to them; at (near) zero penetration, the surface normal.
        """
        cop = patch.cop_W
        if self.surfaces is None:
            # Without surface structures: the CoP and the contact surface's mean normal.
            n1 = -patch.normal_W
            gcf = gcf_from_witness(cop, cop, n1, axis_W, X_WB1, X_WO, w.distance, in_contact=True)
            return gcf, cop, cop, n1
        p1, p0 = self.surfaces.closest_points(f.number, cop, X_WB1, X_WO)
        d1 = p1 - cop
        n1 = d1 / np.linalg.norm(d1) if np.linalg.norm(d1) > 1e-5 else -patch.normal_W
        if n1 @ -patch.normal_W < 0.0:  # numerical edge: keep the finger's normal inward
            n1 = -patch.normal_W
        gcf = gcf_from_witness(p1, p0, n1, axis_W, X_WB1, X_WO, w.distance, in_contact=True)
        return gcf, p1, p0, n1

    def _jac_point(self, f: _Finger, p_W: np.ndarray) -> np.ndarray:
        """Translational Jacobian (world) of a point fixed to the finger body, finger columns."""
        X_BW = self.plant.EvalBodyPoseInWorld(self.ctx, f.body).inverse()
        p_B = X_BW.multiply(p_W)
        Jv = self.plant.CalcJacobianTranslationalVelocity(
            self.ctx, JacobianWrtVariable.kV, f.frame, p_B, self.plant.world_frame(),
            self.plant.world_frame())
        return Jv[:, f.v_idx]

    def _impedance(self, imp, forces) -> np.ndarray:
        """Joint torques of the impedance controller: force ``F`` at ``C1`` along its normal.

        ``imp[k] = (F, g)`` with ``g = J_C1ᵀ n`` (the normal's joint-space direction).
        """
        tau = np.zeros(len(self.hand_q))
        for k, (_, g) in imp.items():
            tau[self.fingers[k - 1].hand_pos] += forces[k] * g
        return tau

    def _release_normal(self, imp, theta, theta_ref) -> None:
        """Remove the normal component of the joint tracking error of fingers under impedance.

        So the inverse-dynamics PD does not fight the impedance force along ``C1``'s normal;
        tangential motion stays position-controlled.
        """
        for k, (_, g) in imp.items():
            f = self.fingers[k - 1]
            gg = g @ g
            if gg < 1e-12:
                continue
            err = theta_ref[f.hand_pos] - theta[f.hand_pos]
            theta_ref[f.hand_pos] -= g * ((g @ err) / gg)

    def _pusher_twist(self, f: _Finger, cmd, contact_points, w, T_PB0, X_WO) -> np.ndarray:
        """Eq. 3 for a pusher: ``Ad(T_B0M) [s, 0, 0, 0, 0, 0]`` with the pinch frame ``M``.

        ``M`` is set when the pusher starts (fixed to the object until the pinch ends): origin
        at the midpoint of the pinch contacts, x along their line, oriented so that a
        positive ``s`` turns the object the way the pusher pushes (along its normal).
        """
        pair = fingers_in(cmd, "pinch")
        if self.pinch_frame is None:
            if len(pair) < 2 or not all(k in contact_points for k in pair[:2]):
                return np.zeros(6)
            T_B0M = pinch_frame(contact_points[pair[0]], contact_points[pair[1]], X_WO)
            T_WM = X_WO @ T_B0M
            x, o = T_WM[:3, 0], T_WM[:3, 3]
            if np.cross(x, w.p_W0 - o) @ w.n_W < 0.0:  # flip x (and z) so +s pushes
                T_B0M = T_B0M @ np.diag([-1.0, 1.0, -1.0, 1.0])
            self.pinch_frame = T_B0M
            self.pinch_R_PM0 = (T_PB0 @ T_B0M)[:3, :3]
            self.pusher_finger = f.number
        return pusher_object_twist(self.pinch_frame, cmd.s)

    def _pinch_observations(self, T_PB0, witness, X_WO) -> dict:
        """Events of a pin-pusher: the rotation about the pinch axis, where the pusher is.

        ``pinch_angle`` (rad, about M's x since M was set) and ``pusher_side`` (the pusher's
        side of the pinch axis, eq. 3's M) while M exists. While a pinch holds and a free or
        pusher finger ``k`` is commanded, :func:`hom.subassembly.pusher_guidance` about the
        pinch axis (M's, or before M the line between the pinch fingers' closest points),
        as ``{key}_{k}``: ``along`` (n . x_M), ``facing``, ``below``, ``side``,
        ``to_push_y/z``, ``down_y/z``. Costs one 3x3 frame per such finger.
        """
        from hom.subassembly import pinch_axis_W, push_direction, pusher_guidance

        out: dict = {}
        cmd = self.commanded
        if self.pinch_frame is not None:
            R_PM = T_PB0[:3, :3] @ self.pinch_frame[:3, :3]
            out["pinch_angle"] = float(log_so3(self.pinch_R_PM0.T @ R_PM)[0])
            T_WM = X_WO @ self.pinch_frame
            x, o = T_WM[:3, 0], T_WM[:3, 3]
            k = self.pusher_finger
            if k is not None:
                wk = witness[k]
                out["pusher_side"] = float(np.sign(np.cross(x, wk.p_W0 - o) @ wk.n_W))
            # The object's long axis from the vertical, signed about M's x (0: upright).
            z_O, up = X_WO[:3, 2], np.array([0.0, 0.0, 1.0])
            out["tilt_about_pinch"] = float(np.arctan2(np.cross(up, z_O) @ x, up @ z_O))
        else:
            pair = fingers_in(cmd, "pinch")
            if len(pair) < 2:
                return out
            x, o = pinch_axis_W(witness[pair[0]].p_W0, witness[pair[1]].p_W0)
        others = [k for k, fc in cmd.fingers.items() if fc.mode in ("free", "pusher")]
        if not others:
            return out
        axis = X_WO[:3, 2] if (o - X_WO[:3, 3]) @ X_WO[:3, 2] >= 0.0 else -X_WO[:3, 2]
        X_WP = X_WO @ inv_T(T_PB0)
        try:
            d = push_direction(x, axis, X_WO[:3, 3] - X_WP[:3, 3])
        except ValueError:
            return out
        for k in others:
            f = self.fingers[k - 1]
            wk = witness[k]
            R_WB1 = self.plant.EvalBodyPoseInWorld(self.ctx, f.body).rotation().matrix()
            g = pusher_guidance(x, o, axis, d, wk.p_W0, wk.n_W, R_WB1 @ f.axis_B)
            out.update({f"{key}_{k}": val for key, val in g.items()})
        return out

    def _tool_axis_observations(self, witness, X_WO) -> dict:
        """Where free fingers are around the object's long axis ``z_O`` (Results D, retract).

        Per free finger ``k``: ``azimuth_k`` (rad), the angle of its witness point on the
        object about ``z_O``, from the world x (or y) axis projected across ``z_O``; and
        ``circ_y_k``, ``circ_z_k``, the unit direction ``z_O x n`` (counter-clockwise about
        ``z_O``) in the finger's GCF tangent axes: a ``v_slide`` along it moves the finger
        around the tool.
        """
        from hom.gcf import frame_from_normal

        out: dict = {}
        z, o = X_WO[:3, 2], X_WO[:3, 3]
        ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = ref - z * (ref @ z)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(z, e1)
        for k, fc in self.commanded.fingers.items():
            if fc.mode != "free":
                continue
            f = self.fingers[k - 1]
            wk = witness[k]
            r = wk.p_W0 - o
            out[f"azimuth_{k}"] = float(np.arctan2(r @ e2, r @ e1))
            R_WB1 = self.plant.EvalBodyPoseInWorld(self.ctx, f.body).rotation().matrix()
            R = frame_from_normal(wk.n_W, R_WB1 @ f.axis_B)
            t = np.cross(z, -wk.n_W)  # -n: the outward normal of the object at the witness
            t_norm = np.linalg.norm(t)
            if t_norm > 1e-9:
                t /= t_norm
            out[f"circ_y_{k}"] = float(t @ R[:, 1])
            out[f"circ_z_{k}"] = float(t @ R[:, 2])
        return out

    # ------------------------------------------------------------------ the loop
    def _update(self, context, discrete_state) -> EventStatus:
        t_wall = time.perf_counter()
        t = context.get_time()
        x = self.state_port.Eval(context)
        query = self.query_port.Eval(context)
        plant, ctx = self.plant, self.ctx
        plant.SetPositionsAndVelocities(ctx, x)
        q, v = x[: self.nq], x[self.nq:]
        xd = discrete_state.get_mutable_vector(self._xd).get_mutable_value()
        theta_ref = xd[self._sl["theta"]].copy()
        u_ref = np.zeros_like(theta_ref)
        theta = q[self.hand_q]

        X_WP = plant.EvalBodyPoseInWorld(ctx, self.scene.palm_body).GetAsMatrix4()
        X_WO = plant.EvalBodyPoseInWorld(ctx, self.obj_body).GetAsMatrix4()
        T_PW = inv_T(X_WP)
        T_PB0 = T_PW @ X_WO
        J0 = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, self.obj_frame,
                                               np.zeros(3), self.palm_frame, self.obj_frame)
        V_PB0 = J0 @ v

        # Witness pairs are computed on demand: for commanded fingers, and for the fingers a
        # phase condition asks about.
        witness = _LazyWitness(query, self.fingers, self.obj_id)
        extra = self._pinch_observations(T_PB0, witness, X_WO)
        if self.observe_tool_axis:
            extra.update(self._tool_axis_observations(witness, X_WO))
        obs_fn = lambda tp: Observation(  # noqa: E731
            t=t, t_phase=tp, distances=witness.distances, in_contact=witness.contacts,
            object_height=float(X_WO[2, 3]), extra=extra, object_pose=X_WO, palm_pose=X_WP)
        cmd = self.timeline.update(obs_fn, t)
        self.commanded = cmd

        rec = StepLog(t=t, phase=self.timeline.phase.name, q=q.copy(), v=v.copy(),
                      theta_ref=theta_ref, u_ref=u_ref, object_twist=V_PB0.copy(),
                      object_pose=X_WO, wall=t_wall)
        order = {"pinch": 0, "tripod": 0, "free": 1, "pusher": 2}
        active = sorted((f for f in self.fingers if cmd.finger(f.number).mode != "hold"),
                        key=lambda f: order[cmd.finger(f.number).mode])
        pushers = fingers_in(cmd, "pusher")
        if not pushers and not fingers_in(cmd, "pinch"):
            self.pinch_frame = None
        contact_points: dict[int, np.ndarray] = {}
        # Hydroelastic contact patches, only when a commanded finger is near the object.
        patches = {}
        tg = time.perf_counter()
        if any(witness[f.number].distance < self.gains.contact_query_distance for f in active):
            surfaces = plant_contact_surfaces(self.contact_port.Eval(context))
            patches = finger_contact_patches(
                surfaces, {f.number: set(f.geom_ids) for f in active}, self.obj_id)
        rec.gcf_s = time.perf_counter() - tg
        pinch = fingers_in(cmd, "pinch")
        v_sep_shared = shared_separation(cmd, "pinch")
        t_solve = 0.0
        imp: dict[int, tuple[float, np.ndarray]] = {}  # finger -> (force, J_C1^T n)
        rec.n_polygons = sum(p.n_faces for p in patches.values())
        for f in active:
            fc = cmd.finger(f.number)
            tg = time.perf_counter()
            w = witness[f.number]
            rec.distance[f.number] = w.distance
            X_WB1 = plant.EvalBodyPoseInWorld(ctx, f.body).GetAsMatrix4()
            axis_W = X_WB1[:3, :3] @ f.axis_B
            patch = patches.get(f.number)
            in_contact = patch is not None
            est = self.surfaces
            if in_contact:
                gcf, p1, p0, n_W = self._contact_gcf(f, patch, w, X_WB1, X_WO, axis_W)
                p_act_W = p1
                if est is not None:
                    if not est.active(f.number):
                        est.start(f.number, p1, p0, X_WB1, X_WO, axis_W)
                    vr = fc.v_ref
                    p_act_W, n_W, _ = est.step(f.number, vr[1:3], vr[4:6], p1, p0, X_WB1, X_WO,
                                               CONTROL_PERIOD)
                    rec.action_point[f.number] = p_act_W
            else:
                gcf = gcf_from_witness(w.p_W1, w.p_W0, w.n_W, axis_W, X_WB1, X_WO, w.distance)
                p_act_W, n_W = w.p_W1, w.n_W
                if est is not None:
                    est.stop(f.number)
            rec.contact[f.number] = in_contact
            rec.normal[f.number] = n_W
            contact_points[f.number] = p_act_W
            rec.gcf_s += time.perf_counter() - tg
            T_PB1 = T_PW @ X_WB1
            T_L1B1 = gcf.T_L1B1
            T_L1B0 = gcf.T_L1B0(T_PB1, T_PB0)
            J1 = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, f.frame,
                                                   np.zeros(3), self.palm_frame, f.frame)
            Ad1 = adjoint(T_L1B1)
            Ad0 = adjoint(T_L1B0)
            A = Ad1 @ J1[:, f.v_idx]
            V0_ref = cmd.object_twist
            if fc.mode == "pusher":
                V0_ref = self._pusher_twist(f, cmd, contact_points, w, T_PB0, X_WO)
            elif pushers and fc.mode == "pinch" and cmd.s != 0.0:
                V0_ref = np.zeros(6)  # the pinch holds while the pusher turns the object
            b = -Ad0 @ V0_ref
            v_ref = fc.v_ref
            if fc.mode == "pinch" and v_sep_shared is not None:
                v_ref = v_ref.copy()
                v_ref[SEP] = v_sep_shared
            if fc.force > 0.0:
                # Under a force command the normal direction belongs to the impedance
                # controller.
                v_ref = v_ref.copy()
                v_ref[SEP] = 0.0
            else:
                # Anti-windup: no approach within the clamp distance (and none in contact);
                # backing off stays allowed.
                v_ref = clamp_separation(v_ref, w.distance, self.gains.antiwindup_distance)
            ts = time.perf_counter()
            u = f.planner.solve(A, b, v_ref, theta[f.hand_pos], f.healthy,
                                self.weights_for(fc.zero_weights))
            t_solve += time.perf_counter() - ts
            rec.n_solves += 1
            u_ref[f.hand_pos] = u
            rec.v_ref[f.number] = v_ref
            rec.v_meas[f.number] = Ad1 @ (J1 @ v) - Ad0 @ V_PB0
            rec.object_ref[f.number] = V0_ref
            if fc.force > 0.0 and w.distance < self.gains.impedance_engage_distance:
                pen = max(0.0, -w.distance)
                F = self.gains.k_impedance * max(0.0, fc.force - pen)
                imp[f.number] = (F, self._jac_point(f, p_act_W).T @ n_W)
        for k in self.watch:
            rec.clearance[k] = min_distance(query, self.fingers[k - 1].all_ids, self.obj_id)
        forces = equal_pinch_force({k: v_[0] for k, v_ in imp.items()}, pinch)
        forces = equal_pinch_force(forces, fingers_in(cmd, "tripod"))
        rec.force = forces
        rec.pinch_frame = None if self.pinch_frame is None else self.pinch_frame.copy()

        theta_ref = np.clip(theta_ref + CONTROL_PERIOD * u_ref, self.lower, self.upper)
        # Pinch and tripod fingers regulate their normal force; a pusher drives the object
        # kinematically (eq. 3) with the impedance force on top.
        self._release_normal({k: v_ for k, v_ in imp.items()
                              if cmd.finger(k).mode in ("pinch", "tripod")}, theta, theta_ref)
        # Inverse dynamics on the finger joints; gravity feed-forward on the palm.
        M = plant.CalcMassMatrix(ctx)
        Cv = plant.CalcBiasTerm(ctx)
        tau_g = plant.CalcGravityGeneralizedForces(ctx)
        hv = self.hand_v
        a_des = self.gains.kp * (theta_ref - theta) + self.gains.kd * (u_ref - v[hv])
        tau = np.zeros(self.n_act)
        tau_hand = M[np.ix_(hv, hv)] @ a_des + Cv[hv] - tau_g[hv]
        tau_hand += self._impedance(imp, forces)
        tau[self.scene.hand_actuator_idx] = tau_hand
        pv = self.scene.palm_v_idx
        tau[self.scene.palm_actuator_idx] = Cv[pv] - tau_g[pv]

        # Palm: integrate the commanded body twist into the desired pose.
        palm_q_old = self._palm_coordinates(self.T_palm_des)
        self.T_palm_des = self.T_palm_des @ exp_twist(cmd.palm_twist * CONTROL_PERIOD)
        palm_q = self._palm_coordinates(self.T_palm_des)
        palm_v = (palm_q - palm_q_old) / CONTROL_PERIOD

        xd[self._sl["theta"]] = theta_ref
        xd[self._sl["u"]] = u_ref
        xd[self._sl["tau"]] = tau
        xd[self._sl["palm_q"]] = palm_q
        xd[self._sl["palm_v"]] = palm_v
        rec.theta_ref, rec.u_ref = theta_ref, u_ref
        rec.solve_s = t_solve
        rec.update_s = time.perf_counter() - t_wall
        self.log.append(rec)
        return EventStatus.Succeeded()



class _LazyWitness:
    """Witness pairs per finger number, each computed at most once per update."""

    def __init__(self, query, fingers: list[_Finger], obj_id):
        self.query, self.fingers, self.obj_id = query, fingers, obj_id
        self._cache: dict = {}
        self.distances = _View(self, lambda w: w.distance)
        self.contacts = _View(self, lambda w: w.distance <= 0.0)

    def __getitem__(self, k: int):
        if k not in self._cache:
            self._cache[k] = witness_pair(self.query, self.fingers[k - 1].geom_ids, self.obj_id)
        return self._cache[k]


class _View:
    """A read-only mapping finger number -> some property of its witness pair."""

    def __init__(self, lazy: _LazyWitness, fn):
        self.lazy, self.fn = lazy, fn

    def __getitem__(self, k: int):
        return self.fn(self.lazy[k])

    def get(self, k: int, default=None):
        return self[k] if 1 <= k <= len(self.lazy.fingers) else default
