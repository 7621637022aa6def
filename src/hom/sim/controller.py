"""The HOM controller as a Drake system, updating at 500 Hz beside a 1 kHz simulation.

Per update (DESIGN "The pipeline"):

1. GCFs for each commanded finger from witness points (Methods B).
2. References from the finger's sub-assembly; the anti-windup clamp of ``v_sep,ref``.
3. The per-finger motion planner (eq. 2) gives ``u_ref``.
4. ``u_ref`` is integrated into ``θ_ref``; inverse dynamics tracks ``θ_ref, u_ref``:
   ``τ = M(q) (k_p (θ_ref − θ) + k_d (u_ref − u)) + C(q, v) − τ_g(q)`` on the finger joints.
5. The palm's desired pose integrates the commanded palm body twist; stiff implicit PD
   (SAP) tracks it, with gravity feed-forward.

The update is built for speed (benchmarks/bench_controller.py; without contact ~2-3x the
former numpy loop, e.g. wuji in experiment 1 ~0.4 ms median on the shared 2-core machine):
each pose is evaluated once per update and the finger bodies' poses and Jacobians come from
their joint chains in one compiled call (:mod:`hom.sim.finger_chains`, checked against
Drake); a witness pair with a curved shape (capsule, sphere, cylinder) is a compiled GJK /
EPA on the shapes' exact support functions (:mod:`hom.geometry.convex_distance`), the others
Drake's query, placed in the world from the bodies' poses, and for an object of many convex
parts only the pairs that bounding spheres do not rule out are computed; the per-finger
GCF, eq. 1 and eq. 2 are one compiled call and the end of the update (θ_ref, τ into the
discrete state) another (:mod:`hom.sim.controller_kernels`); ``C(q, v) - τ_g(q)`` is one
inverse-dynamics call; what follows from the command alone (the fingers' order,
sub-assemblies, planner weights) is kept while the command, or its finger commands, stay
the same objects; the named observations the phase conditions read are each
computed when first read, and not at all when none is (:mod:`hom.sim.observations`).
In contact, the fingers' centres of pressure come from the plant's contact surfaces
serialized in one call and read by a compiled kernel (:mod:`hom.sim.contact_message`; through
the binding it was three calls a contact polygon, pydrake 1.51 having no bulk accessor), a
finger's GCF origins, normal and filter period are one compiled call
(:meth:`hom.sim.surfaces.ContactEstimator.contact_step`), and so are the impedance's
``J_C1ᵀ n`` and its torques. What remains is mostly Drake: building the contact message,
the signed distance of two polytopes, the mass matrix and inverse dynamics.

Ports: ``plant_state`` (in), ``query`` (in, SceneGraph QueryObject), ``contact_message``
(in, the plant's hydroelastic contact surfaces as Drake's ``lcmt_contact_results_for_viz``:
:func:`hom.sim.contact_message.add_contact_message`), ``actuation`` (out, the plant's full
actuation vector), ``palm_desired_state`` (out, for the palm base PD).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject
from pydrake.multibody.tree import (
    ForceElementIndex,
    JacobianWrtVariable,
    JointIndex,
    MultibodyForces,
    UniformGravityFieldElement,
)
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from hom.commands import Command, Observation, Timeline
from hom.errors import HomError
from hom.gcf import SEP, gcf_from_witness
from hom.geometry.convex_distance import STATUS_OK, shape_from_drake, signed_distance
from hom.planner import STATUS_OPTIMAL, FingerPlanner, PlannerWeights
from hom.sim import controller_kernels as kernels
from hom.sim.contact_message import ContactMessageReader, ContactOwners, message_model
from hom.sim.finger_chains import FingerChains
from hom.sim.lifetime import fresh_context, release, weak_callback
from hom.sim.observations import LazyObservations
from hom.sim.queries import WitnessPair
from hom.sim.scene import SceneInfo, finger_geometries
from hom.spatial import cross3, exp_twist, inv_T, log_so3, rpy_from_rotation
from hom.subassembly import (
    GUIDANCE_NAMES,
    equal_pinch_force,
    fingers_in,
    pinch_axis_W,
    pinch_frame,
    push_direction,
    pusher_guidance,
    pusher_object_twist,
    shared_separation,
    tilt_about,
)

CONTROL_PERIOD = 0.002
MARK_TIME = 0.05  # s, the time constant of a held finger's joints going back to its mark
_KV = JacobianWrtVariable.kV  # (an enum look-up per call costs ~0.3 us)
# The names (bases, without the finger number) of the groups of named observations
# (:meth:`HomController._pinch_observations`, ``_guidance_observations``,
# ``_azimuth_observations`` and ``_tool_axis_observations``).
PINCH_OBSERVATIONS = frozenset({"pinch_angle", "pusher_side", "tilt_about_pinch",
                                "pinch_incline", "pinch_axis_x", "pinch_axis_y",
                                "pinch_axis_z"})
GUIDANCE_OBSERVATIONS = frozenset(GUIDANCE_NAMES)
AZIMUTH_OBSERVATIONS = frozenset({"azimuth"})
TOOL_AXIS_OBSERVATIONS = frozenset({"circ_y", "circ_z", "axis_distance", "axis_offset_x",
                                    "axis_offset_y", "axis_offset_z"})


@dataclass(frozen=True)
class ControllerGains:
    """Inverse-dynamics gains (1/s^2, 1/s) and the anti-windup distance (m)."""

    kp: float = 2500.0
    kd: float = 100.0
    antiwindup_distance: float = 0.003
    contact_query_distance: float = 0.002  # compute contact patches below this distance
    impedance_engage_distance: float = 0.006  # a force command acts below this distance
    # m/s: a pusher under a force command, not yet in contact, approaches along its normal
    # at this speed (its impedance force alone stopped custom_a's finger 2 3.5 mm short of
    # the screwdriver's cap)
    pusher_approach_speed: float = 0.01
    mark_speed: float = 1.0  # rad/s, at most, of a held finger's joints going to its mark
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
    geom_poses: list = field(default_factory=list)  # X_B1G (4x4) of each of geom_ids
    spheres: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # bounding, in B1
    shapes: list = field(default_factory=list)  # (kind, V, params, curved) a geometry, or None
    A: np.ndarray = field(default_factory=lambda: np.zeros((6, 0)))  # eq. 2's A, reused
    b: np.ndarray = field(default_factory=lambda: np.zeros(6))  # eq. 2's b, reused


@dataclass(frozen=True)
class _Plan:
    """What the controller derives from a command alone (kept while the command is the same)."""

    cmd: Command
    active: tuple  # (finger, its command, its planner weights), pinch/tripod, free, pusher
    pushers: tuple[int, ...]
    pinch: tuple[int, ...]
    tripod: tuple[int, ...]
    free: tuple[int, ...]  # free fingers (the tool-axis observations)
    guided: tuple[int, ...]  # free and pusher fingers (the pinch observations)
    palm_moves: bool  # a nonzero palm twist
    v_sep_shared: float | None  # the pinch's common v_sep,ref (None without a pinch)
    contact_owner: ContactOwners  # the commanded fingers' geometries (contact patches)


@dataclass(slots=True)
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
    solve_s: float = 0.0  # planner solves (with the GCF and eq. 1 terms), all fingers
    gcf_s: float = 0.0  # GCF computation (witness / contact frames, estimation), all fingers
    patch_s: float = 0.0  # of gcf_s: the contact surfaces' patches (centres of pressure)
    witness_s: float = 0.0  # signed-distance queries (witness pairs), wherever they ran
    witness_gcf_s: float = 0.0  # of witness_s: those that ran inside gcf_s
    witness_fallbacks: int = 0  # curved pairs left to Drake's query so far (cumulative)
    update_s: float = 0.0  # the whole controller update
    wall: float = 0.0  # perf_counter at the start of the update
    n_solves: int = 0
    n_polygons: int = 0  # hydroelastic contact polygons between fingers and the object


def releases_normal(mode: str, touching: bool) -> bool:
    """Whether a finger under impedance has its joint tracking error along the contact
    normal removed (the position loop does not fight the force, Methods D): pinch and tripod
    fingers always; a free finger under a force command while it touches (held by its
    position loop, custom_b's finger 2 on the cap of the freed screwdriver pressed at most
    0.09 N of the 1.5 N commanded, and the tool tipped over on the table); a pusher never (it
    drives the object kinematically along its normal, eq. 3, the force on top)."""
    return mode in ("pinch", "tripod") or (mode == "free" and touching)


# A pair of convex parts is skipped only if its bound exceeds the best distance by this much
# (m): far above the distance queries' tolerance.
_PRUNE_MARGIN = 1e-4


def _bounding_sphere(shape, X_BG: np.ndarray) -> np.ndarray:
    """[center in the body frame, radius] of a sphere containing a collision shape (whose pose
    in the body is ``X_BG``); radius inf for a shape it does not know."""
    from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, Mesh, Sphere

    c, r = np.zeros(3), np.inf
    if isinstance(shape, Convex | Mesh):
        hull = shape.GetConvexHull()  # (scaled) the shape distance queries use
        V = np.array([hull.vertex(i) for i in range(hull.num_vertices())])
        c = 0.5 * (V.min(axis=0) + V.max(axis=0))
        r = float(np.linalg.norm(V - c, axis=1).max())
    elif isinstance(shape, Sphere):
        r = shape.radius()
    elif isinstance(shape, Capsule):
        r = shape.radius() + 0.5 * shape.length()
    elif isinstance(shape, Cylinder):
        r = float(np.hypot(shape.radius(), 0.5 * shape.length()))
    elif isinstance(shape, Box):
        r = 0.5 * float(np.linalg.norm(shape.size()))
    elif isinstance(shape, Ellipsoid):
        r = max(shape.a(), shape.b(), shape.c())
    r = r * (1.0 + 1e-6) + 1e-6  # rounding of the hull and the transform
    return np.array([*(X_BG[:3, :3] @ c + X_BG[:3, 3]), r])


def _shape_args(shape) -> tuple | None:
    """A collision shape's arguments to :func:`hom.geometry.convex_distance.signed_distance`
    (kind, core vertices, [R, h, r]) and whether it is curved
    (:attr:`~hom.geometry.convex_distance.ConvexShape.curved`), or None for a shape the
    kernel does not model."""
    c = shape_from_drake(shape)
    if c is None:
        return None
    return (c.kind, np.ascontiguousarray(c.V, dtype=float), c.params, c.curved)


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
        self.marks: dict[int, np.ndarray] = {}  # finger -> the joints kept by FingerCommand.mark
        # The scene's plant is also the dynamics model, evaluated in a context of its own.
        self.scene = scene
        self.plant = scene.plant
        self.ctx = fresh_context(self.plant)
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
        self._obj_set = {g.get_value() for g in self.obj_id}  # geometry id values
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
        self._setup_fast_paths()
        self.q_start = np.asarray(q_start, float)
        self.T_W_palm0 = scene.T_W_palm0.GetAsMatrix4()

        self.state_port = self.DeclareVectorInputPort("plant_state", nx)
        self.query_port = self.DeclareAbstractInputPort(
            "query", AbstractValue.Make(QueryObject()))
        self.contact_port = self.DeclareAbstractInputPort(
            "contact_message", message_model(scene.plant))
        self._contact_reader = ContactMessageReader()
        self._owners_cache: dict[tuple[int, ...], ContactOwners] = {}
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
        self.DeclarePeriodicDiscreteUpdateEvent(CONTROL_PERIOD, 0.0, weak_callback(self, "_update"))
        self.DeclareVectorOutputPort("actuation", self.n_act, weak_callback(self, "_out_tau"),
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("palm_desired_state", 12, weak_callback(self, "_out_palm"),
                                     prerequisites_of_calc={self.xd_ticket()})
        self.T_palm_des = self.T_W_palm0.copy()
        self.commanded: Command = Command()
        self.surfaces = None  # optional closest-point structures (hom.sim.surfaces)
        self.pinch_frame: np.ndarray | None = None  # T_B0M while a pinch holds a pusher
        self.pinch_R_PM0 = np.eye(3)
        self.pusher_finger: int | None = None
        self._plan_cache: _Plan | None = None
        self._palm_q_cache: tuple[np.ndarray, np.ndarray] | None = None  # (T_palm_des, coords)
        self._poses: dict[int, np.ndarray] = {}  # finger body poses of the current update

    def _setup_fast_paths(self) -> None:
        """Constants of the update: geometry poses in their bodies, index forms, dynamics."""
        plant, scene = self.plant, self.scene
        inspector = scene.scene_graph.model_inspector()
        ctx0 = fresh_context(plant)

        def pose_in(body, gid) -> np.ndarray:
            # X_BG = X_BF X_FG, F the body the geometry is registered to (welded to B).
            F = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
            X_BF = plant.CalcRelativeTransform(ctx0, body.body_frame(), F.body_frame())
            return np.ascontiguousarray(
                X_BF.multiply(inspector.GetPoseInFrame(gid)).GetAsMatrix4())

        for f in self.fingers:
            f.geom_poses = [pose_in(f.body, g) for g in f.geom_ids]
            f.spheres = np.array([_bounding_sphere(inspector.GetShape(g), X)
                                  for g, X in zip(f.geom_ids, f.geom_poses, strict=True)])
            f.v_idx = np.ascontiguousarray(f.v_idx, dtype=np.int64)
            f.A = np.zeros((6, len(f.v_idx)))
            f.axis_B = np.ascontiguousarray(f.axis_B, dtype=float)
            f.hand_pos = np.ascontiguousarray(f.hand_pos, dtype=np.int64)
            f.healthy = np.ascontiguousarray(f.healthy, dtype=float)
        self._obj_geoms = [(o, pose_in(self.obj_body, o)) for o in self.obj_id]
        # An object of several convex parts: skip the pairs that cannot be the closest.
        self._obj_spheres = np.array([_bounding_sphere(inspector.GetShape(o), X)
                                      for o, X in self._obj_geoms]).reshape(-1, 4)
        self._prune = len(self._obj_geoms) > 1
        # The shapes the compiled signed distance models (None: Drake's query).
        for f in self.fingers:
            f.shapes = [_shape_args(inspector.GetShape(g)) for g in f.geom_ids]
        self._obj_shapes = [_shape_args(inspector.GetShape(o)) for o, _ in self._obj_geoms]
        self.witness_fallbacks = 0  # curved pairs the kernel left to Drake's query so far
        self._palm_body = scene.palm_body
        # The finger bodies' poses and Jacobians from their joint chains (checked against
        # Drake here; a finger whose chain is not revolute joints keeps Drake's calls).
        self._chains = FingerChains(plant, self._palm_body, [f.body for f in self.fingers])
        self._chain: tuple[np.ndarray, np.ndarray] | None = None  # (X_WB, J) this update
        self._X_WP = np.eye(4)
        self._q = np.zeros(self.nq)
        self._world = plant.world_frame()
        self._z3 = np.zeros(3)
        self._order = {"pinch": 0, "tripod": 0, "free": 1, "pusher": 2}
        as_idx = lambda a: np.ascontiguousarray(a, dtype=np.int64)  # noqa: E731
        self._hv_idx = as_idx(self.hand_v)
        self._hand_act = as_idx(scene.hand_actuator_idx)
        self._palm_act = as_idx(scene.palm_actuator_idx)
        self._palm_v = as_idx(scene.palm_v_idx)
        self._zeros_h = np.zeros(len(self.hand_v))
        self._zeros6 = np.zeros(6)
        self.lower = np.ascontiguousarray(self.lower, dtype=float)
        self.upper = np.ascontiguousarray(self.upper, dtype=float)
        # C(q, v) v - tau_g(q) is inverse dynamics at zero acceleration with the force
        # elements' forces, if those are gravity alone and no joint is damped (damping would
        # enter the force elements' contribution); else the bias term minus gravity.
        elements = [plant.get_force_element(ForceElementIndex(i))
                    for i in range(plant.num_force_elements())]
        damped = any(np.any(np.asarray(plant.get_joint(JointIndex(i)).default_damping_vector()))
                     for i in range(plant.num_joints()))
        gravity_only = all(isinstance(e, UniformGravityFieldElement) for e in elements)
        self._forces = MultibodyForces(plant) if gravity_only and not damped else None
        self._vdot0 = np.zeros(self.nv)

    # ------------------------------------------------------------------ outputs
    def _out_tau(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._xd).value()[self._sl["tau"]])

    def _out_palm(self, context, output: BasicVector) -> None:
        x = context.get_discrete_state(self._xd).value()
        output.SetFromVector(np.concatenate([x[self._sl["palm_q"]], x[self._sl["palm_v"]]]))

    # The record a finished run is read by: plain data, no Drake object.
    KEPT_AFTER_RELEASE = frozenset({
        "log", "timeline", "commanded", "marks", "watch", "gains", "weights", "q_start",
        "lower", "upper", "hand_q", "hand_v", "nq", "nv", "n_act", "observe_tool_axis",
        "T_W_palm0", "T_palm_des", "pinch_frame", "pusher_finger"})

    def release(self) -> None:
        """Drop every reference to the run's Drake objects; keep the record
        (:attr:`KEPT_AFTER_RELEASE`: the log, the timeline, the limits, ...).

        Without it every run's diagram lived as long as the process (~29 MB for a wuji
        free-motion run; :func:`hom.sim.lifetime.release`). Once released, the run cannot be
        simulated further.
        """
        release(self, self.KEPT_AFTER_RELEASE)

    # ------------------------------------------------------------------ helpers
    def weights_for(self, zero: tuple[str, ...]) -> PlannerWeights:
        if zero not in self._weights_cache:
            self._weights_cache[zero] = self.weights.with_zero(*zero) if zero else self.weights
        return self._weights_cache[zero]

    def _palm_coordinates(self, T_des: np.ndarray) -> np.ndarray:
        T_rel = inv_T(self.T_W_palm0) @ T_des
        r, p, y = rpy_from_rotation(T_rel[:3, :3])
        return np.array([*T_rel[:3, 3], y, p, r])

    def _contact_points(self, f: _Finger, patch, X_WB1, X_WO):
        """The GCF origins and normal in contact (Methods B): ``(p1, p0, n1)``, world frame.

        From the centre of pressure of the contact surface: the origins are the points of each
        body's surface closest to the CoP, the normal points from the CoP to the finger's; at
        (near) zero penetration, the surface normal. Without surface structures, the CoP and
        the contact surface's mean normal.
        """
        cop = patch.cop_W
        if self.surfaces is None:
            return cop, cop, -patch.normal_W
        return self.surfaces.contact_frame(f.number, cop, patch.normal_W, X_WB1, X_WO)

    def _chain_kinematics(self) -> tuple[np.ndarray, np.ndarray]:
        """All fingers' ``(X_WB1, J^b_PB1)`` from their chains, computed once per update."""
        if self._chain is None:
            self._chain = self._chains.compute(self._X_WP, self._q)
        return self._chain

    def _body_pose(self, f: _Finger) -> np.ndarray:
        """``X_WB1`` (4x4) of finger ``f``'s body, evaluated once per update."""
        X = self._poses.get(f.number)
        if X is None:
            if self._chains.exact[f.number - 1]:
                X = self._chain_kinematics()[0][f.number - 1]
            else:
                X = self.plant.EvalBodyPoseInWorld(self.ctx, f.body).GetAsMatrix4()
            self._poses[f.number] = X
        return X

    def _body_jacobian(self, f: _Finger) -> np.ndarray:
        """``J^b_PB1`` (6, nv): finger ``f``'s body twist relative to the palm, in its frame."""
        if self._chains.exact[f.number - 1]:
            return self._chain_kinematics()[1][f.number - 1]
        return self.plant.CalcJacobianSpatialVelocity(self.ctx, _KV, f.frame, self._z3,
                                                      self.palm_frame, f.frame)

    def _witness(self, query, k: int, X_WO: np.ndarray, distances: dict) -> WitnessPair:
        """Finger ``k``'s witness pair (:func:`hom.sim.queries.witness_pair`, Methods B).

        The closest of the finger's geometries and the object's parts; each pair by
        :meth:`_pair_distance`. Each geometry's smallest distance goes into ``distances``
        (for the clearance of a watched finger).
        """
        f = self.fingers[k - 1]
        if self._prune:
            d_best, best = self._closest_pruned(query, f, X_WO, distances)
        else:
            best = None
            d_best = 0.0
            for a, g in enumerate(f.geom_ids):
                d_g = np.inf
                for j in range(len(self._obj_geoms)):
                    out = np.empty(10)
                    d = self._pair_distance(query, f, a, j, X_WO, out)
                    if d < d_g:
                        d_g = d
                    if best is None or d < d_best:
                        best, d_best = out, d
                distances[g] = d_g
        return WitnessPair(float(d_best), best[1:4], best[4:7], -best[7:10])

    def _pair_distance(self, query, f: _Finger, a: int, j: int, X_WO: np.ndarray,
                       out: np.ndarray) -> float:
        """Signed distance of finger ``f``'s geometry ``a`` and the object's part ``j``, with
        ``out = [d, p_finger, p_object, nhat]`` in the world (``nhat`` from the object
        toward the finger).

        Compiled (:func:`hom.geometry.convex_distance.signed_distance`) when one of the two
        is curved: there Drake 1.51's query errs by up to tens of um, the kernel is exact
        (``benchmarks/bench_distance.py``). Two polytopes (a vendor link's hull and a
        screwdriver part) keep Drake's query: it is exact there, and where the closest
        points are not unique (faces in contact) the experiments were tuned with its choice.
        Drake's query also for a shape the kernel does not model or a case it cannot settle.
        """
        X_WB = self._body_pose(f)
        X_BG = f.geom_poses[a]
        o, X_OG = self._obj_geoms[j]
        sa, sb = f.shapes[a], self._obj_shapes[j]
        if sa is not None and sb is not None and (sa[3] or sb[3]):
            if signed_distance(sa[0], sa[1], sa[2], X_WB, X_BG, sb[0], sb[1], sb[2], X_WO,
                               X_OG, out) == STATUS_OK:
                return out[0]
            self.witness_fallbacks += 1
        g = f.geom_ids[a]
        r = query.ComputeSignedDistancePairClosestPoints(g, o)
        kernels.witness_points(X_WB, X_BG, X_WO, X_OG, r.p_ACa, r.p_BCb, r.nhat_BA_W,
                               r.id_A == g, out[1:4], out[4:7], out[7:10])
        out[7:10] *= -1.0  # witness_points gives the finger-to-object normal
        out[0] = r.distance
        return out[0]

    def _closest_pruned(self, query, f: _Finger, X_WO: np.ndarray, distances: dict):
        """The closest pair of finger ``f``'s geometries and the object's parts, skipping the
        pairs whose bounding spheres are farther apart than the best distance found:
        ``(d, out)`` as :meth:`_pair_distance`'s.

        Pairs are queried in the order of their lower bounds (:func:`pair_bounds`); once a
        bound exceeds ``max(0, best + margin)`` no later pair can be closer. Among equal
        distances the first pair in the unpruned order wins, as in
        :func:`hom.sim.queries.witness_pair`. ``distances`` gets each queried geometry's
        smallest distance over the parts queried (the finger's minimum is exact).
        """
        n0 = len(self._obj_geoms)
        n = len(f.geom_ids) * n0
        lb, order = np.empty(n), np.empty(n, dtype=np.int64)
        kernels.pair_bounds(self._body_pose(f), f.spheres, X_WO, self._obj_spheres, lb, order)
        best, d_best, i_best = None, 0.0, -1
        for i in order.tolist():
            if best is not None and lb[i] > max(0.0, d_best + _PRUNE_MARGIN):
                break
            a, j = divmod(i, n0)
            g = f.geom_ids[a]
            out = np.empty(10)
            d = self._pair_distance(query, f, a, j, X_WO, out)
            if d < distances.get(g, np.inf):
                distances[g] = d
            if best is None or d < d_best or (d == d_best and i < i_best):
                best, d_best, i_best = out, d, i
        return d_best, best

    def _clearance(self, query, k: int, distances: dict) -> float:
        """The smallest signed distance of any link finger ``k`` moves to the object (any part);
        the distances its witness pair computed this update are reused."""
        d = np.inf
        for g in self.fingers[k - 1].all_ids:
            dg = distances.get(g)
            if dg is not None:
                if dg < d:
                    d = dg
                continue
            for o in self.obj_id:
                dg = query.ComputeSignedDistancePairClosestPoints(g, o).distance
                if dg < d:
                    d = dg
        return float(d)

    def _jac_point(self, f: _Finger, p_W: np.ndarray) -> np.ndarray:
        """Translational Jacobian (world) of a point fixed to the finger body, finger columns."""
        X = self._body_pose(f)
        if self._chains.exact[f.number - 1]:  # from the chain's body Jacobian (one call)
            out = np.empty((3, len(f.v_idx)))
            kernels.point_jacobian(X, self._body_jacobian(f), f.v_idx,
                                   np.asarray(p_W, float), out)
            return out
        p_B = X[:3, :3].T @ (p_W - X[:3, 3])
        Jv = self.plant.CalcJacobianTranslationalVelocity(
            self.ctx, _KV, f.frame, p_B, self._world, self._world)
        return Jv[:, f.v_idx]

    def _normal_direction(self, f: _Finger, p_W: np.ndarray, n_W: np.ndarray) -> np.ndarray:
        """``g = J_C1ᵀ n``: finger ``f``'s joints' direction of a force along ``n_W`` at the
        point ``p_W`` fixed to its body (finger columns), ``self._jac_point(f, p_W).T @ n_W``."""
        if self._chains.exact[f.number - 1]:  # one compiled call, the same to the bit
            out = np.empty(len(f.v_idx))
            kernels.normal_joint_direction(self._body_pose(f), self._body_jacobian(f), f.v_idx,
                                           p_W, n_W, out)
            return out
        return self._jac_point(f, p_W).T @ n_W

    def _plan(self, cmd: Command) -> _Plan:
        """The fingers to update in order (pinch/tripod, free, pusher), their weights, the
        sub-assemblies: derived once per command object (commands are immutable), and kept
        for a new command whose finger commands are the same objects."""
        plan = self._plan_cache
        if plan is not None:
            if plan.cmd is cmd:
                return plan
            if _same_fingers(plan.cmd.fingers, cmd.fingers):
                # A steering function's new command with the same finger commands (a new
                # object twist, s or palm twist): only the palm's flag follows the command.
                plan = self._plan_cache = replace(plan, cmd=cmd,
                                                  palm_moves=bool(np.any(cmd.palm_twist)))
                return plan
        order = self._order
        fcs = [(f, cmd.finger(f.number)) for f in self.fingers]
        active = sorted(((f, fc) for f, fc in fcs if fc.mode != "hold"),
                        key=lambda p: order[p[1].mode])
        plan = _Plan(
            cmd=cmd,
            active=tuple((f, fc, self.weights_for(fc.zero_weights)) for f, fc in active),
            pushers=tuple(fingers_in(cmd, "pusher")), pinch=tuple(fingers_in(cmd, "pinch")),
            tripod=tuple(fingers_in(cmd, "tripod")),
            free=tuple(k for k, fc in cmd.fingers.items() if fc.mode == "free"),
            guided=tuple(k for k, fc in cmd.fingers.items() if fc.mode in ("free", "pusher")),
            palm_moves=bool(np.any(cmd.palm_twist)),
            v_sep_shared=shared_separation(cmd, "pinch"),
            contact_owner=self._contact_owners(tuple(f for f, _ in active)))
        self._plan_cache = plan
        return plan

    def _contact_owners(self, fingers: tuple) -> ContactOwners:
        """The contact patches' owners for these fingers, built once per set of fingers (a
        timeline may make a new command every update)."""
        key = tuple(f.number for f in fingers)
        owners = self._owners_cache.get(key)
        if owners is None:
            owners = self._owners_cache[key] = ContactOwners(
                {g.get_value(): f.number for f in fingers for g in f.geom_ids}, self._obj_set)
        return owners

    def _impedance(self, imp, forces) -> np.ndarray:
        """Joint torques of the impedance controller: force ``F`` at ``C1`` along its normal.

        ``imp[k] = (F, g)`` with ``g = J_C1ᵀ n`` (the normal's joint-space direction). The
        update calls :func:`~hom.sim.controller_kernels.impedance_terms` (a finger a call, the
        same to the bit); this is its reference.
        """
        tau = np.zeros(len(self.hand_q))
        for k, (_, g) in imp.items():
            tau[self.fingers[k - 1].hand_pos] += forces[k] * g
        return tau

    def _release_normal(self, imp, theta, theta_ref) -> None:
        """Remove the normal component of the joint tracking error of fingers under impedance.

        So the inverse-dynamics PD does not fight the impedance force along ``C1``'s normal;
        tangential motion stays position-controlled. The reference of
        :func:`~hom.sim.controller_kernels.impedance_terms`, as :meth:`_impedance`.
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
            if cross3(x, w.p_W0 - o) @ w.n_W < 0.0:  # flip x (and z) so +s pushes
                T_B0M = T_B0M @ np.diag([-1.0, 1.0, -1.0, 1.0])
            self.pinch_frame = T_B0M
            self.pinch_R_PM0 = (T_PB0 @ T_B0M)[:3, :3]
            self.pusher_finger = f.number
        return pusher_object_twist(self.pinch_frame, cmd.s)

    def _pinch_axis_M(self, X_WO: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pinch frame M's x axis and origin in the world (M set, fixed to the object)."""
        T_WM = X_WO @ self.pinch_frame
        return T_WM[:3, 0], T_WM[:3, 3]

    def _pinch_observations(self, T_PB0, witness, X_WO) -> dict:
        """Events of a pin-pusher while its pinch frame M exists (since the pusher started).

        ``pinch_angle`` (rad, about M's x since M was set), ``pusher_side`` (the pusher's
        side of the pinch axis, eq. 3's M), ``tilt_about_pinch``, ``pinch_incline`` (M's x
        from the horizontal, rad) and ``pinch_axis_x/y/z`` (M's x, world).
        """
        out: dict = {}
        if self.pinch_frame is None:
            return out
        R_PM = T_PB0[:3, :3] @ self.pinch_frame[:3, :3]
        out["pinch_angle"] = float(log_so3(self.pinch_R_PM0.T @ R_PM)[0])
        x, o = self._pinch_axis_M(X_WO)
        k = self.pusher_finger
        if k is not None:
            wk = witness[k]
            out["pusher_side"] = float(np.sign(cross3(x, wk.p_W0 - o) @ wk.n_W))
        # The object's long axis from the vertical, signed about M's x (0: upright), and the
        # pinch axis's own slope (0: level; only then can s alone set the object upright).
        out["tilt_about_pinch"] = tilt_about(x, X_WO[:3, 2])
        out["pinch_incline"] = float(np.arcsin(min(1.0, max(-1.0, float(x[2])))))
        out["pinch_axis_x"], out["pinch_axis_y"], out["pinch_axis_z"] = x.tolist()
        return out

    def _guidance_observations(self, witness, X_WO, X_WP, plan: _Plan) -> dict:
        """Where each guided finger is about the pinch axis, for a finger to become a pusher.

        While a pinch holds and a free or pusher finger ``k`` is commanded,
        :func:`hom.subassembly.pusher_guidance` about the pinch axis (M's, or before M the
        line between the pinch fingers' closest points), as ``{key}_{k}``: ``along``
        (n . x_M), ``facing``, ``below``, ``side``, ``to_push_y/z``, ``down_y/z``,
        ``around_y/z``. Costs one 3x3 frame per such finger.
        """
        out: dict = {}
        others = plan.guided
        if not others:
            return out
        if self.pinch_frame is not None:
            x, o = self._pinch_axis_M(X_WO)
        else:
            pair = plan.pinch
            if len(pair) < 2:
                return out
            try:
                x, o = pinch_axis_W(witness[pair[0]].p_W0, witness[pair[1]].p_W0)
            except ValueError:  # both fingers nearest one point (e.g. the object fell)
                return out
        axis = X_WO[:3, 2] if (o - X_WO[:3, 3]) @ X_WO[:3, 2] >= 0.0 else -X_WO[:3, 2]
        try:
            d = push_direction(x, axis, X_WO[:3, 3] - X_WP[:3, 3])
        except ValueError:
            return out
        for k in others:
            f = self.fingers[k - 1]
            wk = witness[k]
            R_WB1 = self._body_pose(f)[:3, :3]
            g = pusher_guidance(x, o, axis, d, wk.p_W0, wk.n_W, R_WB1 @ f.axis_B)
            out.update({f"{key}_{k}": val for key, val in g.items()})
        return out

    def _azimuth_observations(self, witness, X_WO, plan: _Plan) -> dict:
        """Where free and pinching fingers are around the object's long axis ``z_O`` (Results
        D: the turn's fingers kept near opposite, the retract).

        Per free or pinching finger ``k``: ``azimuth_k`` (rad), the angle about ``z_O`` of
        where it touches the object (its action point at the last update, eq. 5, while in
        contact; else its witness point), from the world x (or y) axis projected across
        ``z_O``.
        """
        out: dict = {}
        if not plan.free and not plan.pinch:
            return out
        z, o = X_WO[:3, 2], X_WO[:3, 3]
        ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = ref - z * (ref @ z)
        e1 /= np.linalg.norm(e1)
        e2 = cross3(z, e1)
        touching = self.log[-1].action_point if self.log else {}  # the last update's
        for k in (*plan.free, *plan.pinch):
            # In contact, the witness of a many-part object is the deepest point of one
            # convex part, not where the finger touches: orca_v2's pinch read 48 deg from
            # opposite by its witnesses and 32 deg by its action points.
            p = touching.get(k)
            r = (witness[k].p_W0 if p is None else p) - o
            out[f"azimuth_{k}"] = float(np.arctan2(r @ e2, r @ e1))
        return out

    def _tool_axis_observations(self, witness, X_WO, plan: _Plan) -> dict:
        """Directions about the object's long axis ``z_O`` for free and pinching fingers
        (Results D: the retract around the handle, a finger over the cap's centre).

        Per free or pinching finger ``k``: ``circ_y_k``, ``circ_z_k``, the unit direction
        ``z_O x n`` (counter-clockwise about ``z_O``) in the finger's GCF tangent axes: a
        ``v_slide`` along it moves the finger around the tool. Per free finger also
        ``axis_offset_{x,y,z}_k``, the vector from the finger's own witness point across to
        the long axis (m) in its GCF ``L1`` axes (a relative contact velocity along it brings
        the finger over the axis, e.g. over a cap's centre), and ``axis_distance_k``, its
        length.
        """
        from hom.gcf import frame_from_normal

        out: dict = {}
        if not plan.free and not plan.pinch:
            return out
        z, o = X_WO[:3, 2], X_WO[:3, 3]
        for k in (*plan.free, *plan.pinch):
            f = self.fingers[k - 1]
            wk = witness[k]
            R_WB1 = self._body_pose(f)[:3, :3]
            R = frame_from_normal(wk.n_W, R_WB1 @ f.axis_B)
            t = cross3(z, -wk.n_W)  # -n: the outward normal of the object at the witness
            t_norm = np.linalg.norm(t)
            if t_norm > 1e-9:
                t /= t_norm
            out[f"circ_y_{k}"] = float(t @ R[:, 1])
            out[f"circ_z_{k}"] = float(t @ R[:, 2])
            if k in plan.free:
                r1 = wk.p_W1 - o
                to_axis = z * float(r1 @ z) - r1
                out[f"axis_distance_{k}"] = float(np.linalg.norm(to_axis))
                for i, c in enumerate("xyz"):
                    out[f"axis_offset_{c}_{k}"] = float(to_axis @ R[:, i])
        return out

    # ------------------------------------------------------------------ the loop
    def _update(self, context, discrete_state) -> EventStatus:
        t_wall = time.perf_counter()
        t = context.get_time()
        x = self.state_port.Eval(context)
        query = self.query_port.Eval(context)
        plant, ctx = self.plant, self.ctx
        X_WP, X_WO = self._set_state(x)
        q, v = x[: self.nq], x[self.nq:]
        sl = self._sl
        xd = discrete_state.get_mutable_vector(self._xd).get_mutable_value()
        theta_ref = xd[sl["theta"]].copy()
        u_ref = np.zeros(theta_ref.shape[0])
        theta = q[self.hand_q]

        T_PB0 = np.empty((4, 4))
        kernels.relative_pose(X_WP, X_WO, T_PB0)
        J0 = plant.CalcJacobianSpatialVelocity(ctx, _KV, self.obj_frame, self._z3,
                                               self.palm_frame, self.obj_frame)
        V_PB0 = J0 @ v

        # Witness pairs are computed on demand: for commanded fingers, and for the fingers a
        # phase condition asks about.
        witness = _LazyWitness(self, query, X_WO)
        # The named observations of the command in force, each group computed when a
        # condition first reads one of its names (hom.sim.observations).
        plan = self._plan(self.commanded)
        marks = {}
        for k, mark in self.marks.items():  # how far each marked finger is from its mark
            marks[f"mark_error_{k}"] = float(np.max(np.abs(theta[self.fingers[k - 1].hand_pos]
                                                           - mark)))
        groups = ((PINCH_OBSERVATIONS, partial(self._pinch_observations, T_PB0, witness, X_WO)),
                  (GUIDANCE_OBSERVATIONS, partial(self._guidance_observations, witness, X_WO,
                                                  X_WP, plan)))
        if self.observe_tool_axis:
            groups += ((AZIMUTH_OBSERVATIONS,
                        partial(self._azimuth_observations, witness, X_WO, plan)),
                       (TOOL_AXIS_OBSERVATIONS,
                        partial(self._tool_axis_observations, witness, X_WO, plan)))
        extra = LazyObservations(marks, groups)
        obs_fn = lambda tp: Observation(  # noqa: E731
            t=t, t_phase=tp, distances=witness.distances, in_contact=witness.contacts,
            object_height=float(X_WO[2, 3]), extra=extra, object_pose=X_WO, palm_pose=X_WP)
        phase_before = self.timeline.phase
        cmd = self.timeline.update(obs_fn, t)
        self.commanded = cmd
        plan = self._plan(cmd)
        if self.timeline.phase is not phase_before:
            # A phase starts: fingers commanded to settle take their measured joints as
            # their reference (the tracking error built up against a contact is dropped).
            for k, fc in cmd.fingers.items():
                hp = self.fingers[k - 1].hand_pos
                if fc.settle:
                    theta_ref[hp] = theta[hp]
                if fc.mark:
                    self.marks[k] = theta[hp].copy()
        for k, fc in cmd.fingers.items():
            if fc.to_mark and k in self.marks:
                # A held finger going back to its mark: its joint reference moves there at
                # up to mark_speed (u_ref is also the joints' velocity feed-forward).
                hp = self.fingers[k - 1].hand_pos
                u_ref[hp] = np.clip((self.marks[k] - theta_ref[hp]) / MARK_TIME,
                                    -self.gains.mark_speed, self.gains.mark_speed)

        # (q, v: views of the state's fresh copy x; V_PB0 is not written after this)
        rec = StepLog(t=t, phase=self.timeline.phase.name, q=q, v=v, theta_ref=theta_ref,
                      u_ref=u_ref, object_twist=V_PB0, object_pose=X_WO, wall=t_wall)
        active = plan.active
        pushers = plan.pushers
        if not pushers and not plan.pinch:
            self.pinch_frame = None
        contact_points: dict[int, np.ndarray] = {}
        # Hydroelastic contact patches, only when a commanded finger is near the object.
        patches = {}
        tg = time.perf_counter()
        tw = witness.seconds
        near = self.gains.contact_query_distance
        if any(witness[f.number].distance < near for f, _, _ in active):
            reader = self._contact_reader
            patches = reader.patches(reader.serialize(self.contact_port.EvalAbstract(context)),
                                     plan.contact_owner)
            rec.n_polygons = sum(p.n_faces for p in patches.values())
        rec.gcf_s = time.perf_counter() - tg
        # (the witness pairs this test computed are the queries', not the patches')
        rec.witness_gcf_s = witness.seconds - tw
        rec.patch_s = rec.gcf_s - rec.witness_gcf_s
        v_sep_shared = plan.v_sep_shared
        t_solve = 0.0
        imp: dict[int, tuple[float, np.ndarray]] = {}  # finger -> (force, J_C1^T n)
        est = self.surfaces
        antiwindup = self.gains.antiwindup_distance
        for f, fc, weights in active:
            k = f.number
            tg = time.perf_counter()
            tw = witness.seconds
            w = witness[k]
            rec.witness_gcf_s += witness.seconds - tw
            rec.distance[k] = w.distance
            X_WB1 = self._body_pose(f)
            patch = patches.get(k)
            in_contact = patch is not None
            if in_contact and est is not None and est.active(k):
                # the GCF origins and normal, then the filters (eqs. 4-6), in one call
                vr = fc.v_ref
                p1, p0, n1, p_act_W, n_W = est.contact_step(
                    k, patch.cop_W, patch.normal_W, vr[1:3], vr[4:6], X_WB1, X_WO,
                    CONTROL_PERIOD)
                rec.action_point[k] = p_act_W
            elif in_contact:
                p1, p0, n1 = self._contact_points(f, patch, X_WB1, X_WO)
                p_act_W, n_W = p1, n1
                if est is not None:
                    if not est.active(k):
                        est.start(k, p1, p0, X_WB1, X_WO, X_WB1[:3, :3] @ f.axis_B)
                    vr = fc.v_ref
                    p_act_W, n_W, _ = est.step(k, vr[1:3], vr[4:6], p1, p0, X_WB1, X_WO,
                                               CONTROL_PERIOD)
                    rec.action_point[k] = p_act_W
            else:
                p1, n1 = w.p_W1, w.n_W
                p_act_W, n_W = w.p_W1, w.n_W
                if est is not None:
                    est.stop(k)
            rec.contact[k] = in_contact
            rec.normal[k] = n_W
            contact_points[k] = p_act_W
            rec.gcf_s += time.perf_counter() - tg
            J1 = self._body_jacobian(f)
            V0_ref = cmd.object_twist
            if fc.mode == "pusher":
                V0_ref = self._pusher_twist(f, cmd, contact_points, w, T_PB0, X_WO)
            elif pushers and fc.mode == "pinch" and cmd.s != 0.0:
                V0_ref = np.zeros(6)  # the pinch holds while the pusher turns the object
            v_ref = fc.v_ref.copy()
            if fc.mode == "pinch" and v_sep_shared is not None:
                v_ref[SEP] = v_sep_shared
            if fc.force > 0.0 and fc.mode in ("pusher", "free") and not in_contact:
                # A pusher, or a free finger, under a force command comes down on the object
                # (past the anti-windup clamp: the impedance takes the normal over at the
                # contact; out of contact the position loop holds the finger against the
                # impedance force: orca_v2's finger 2, off the cap by 0.5 mm in a retract,
                # stayed there). (The same for pinching fingers dropped wuji's tool in a
                # release.)
                v_ref[SEP] = self.gains.pusher_approach_speed
            elif fc.force > 0.0:
                # Under a force command the normal direction belongs to the impedance
                # controller.
                v_ref[SEP] = 0.0
            elif w.distance < antiwindup and v_ref[SEP] > 0.0:
                # Anti-windup (hom.planner.clamp_separation): no approach within the clamp
                # distance (and none in contact); backing off stays allowed.
                v_ref[SEP] = 0.0
            # The GCF L1, eq. 1 (eq. 2's A, b and the measured V^b_L0L1) and eq. 2's u_ref,
            # in one compiled call.
            ts = time.perf_counter()
            v_meas = np.empty(6)
            status = kernels.finger_step(X_WB1, X_WO, p1, n1, f.axis_B, J1, f.v_idx, v, V_PB0,
                                         V0_ref, v_ref, theta, f.hand_pos, f.healthy,
                                         f.planner.kernel_data(weights), f.A, f.b, v_meas,
                                         u_ref)
            if status != STATUS_OPTIMAL:
                if status == kernels.STATUS_GCF_FAILED:
                    # a zero normal: the GCF's own error (or a shape mismatch)
                    gcf_from_witness(p1, p1, n1, X_WB1[:3, :3] @ f.axis_B, X_WB1, X_WO,
                                     w.distance)
                    raise ValueError(f"finger {k}: GCF terms failed (shapes of J1 {J1.shape},"
                                     f" v {v.shape}, v_idx {f.v_idx})")
                # the active set did not finish: the planner's fallback (DAQP) on the same QP
                u_ref[f.hand_pos] = f.planner.solve(f.A, f.b, v_ref, theta[f.hand_pos],
                                                    f.healthy, weights)
            t_solve += time.perf_counter() - ts
            rec.n_solves += 1
            rec.v_ref[k] = v_ref
            rec.v_meas[k] = v_meas
            rec.object_ref[k] = V0_ref
            if fc.force > 0.0 and w.distance < self.gains.impedance_engage_distance:
                pen = max(0.0, -w.distance)
                F = self.gains.k_impedance * max(0.0, fc.force - pen)
                imp[k] = (F, self._normal_direction(f, p_act_W, n_W))
        for k in self.watch:
            rec.clearance[k] = self._clearance(query, k, witness.pair_distances)
        if imp:
            forces = equal_pinch_force({k: v_[0] for k, v_ in imp.items()}, list(plan.pinch))
            forces = equal_pinch_force(forces, list(plan.tripod))
        else:
            forces = {}
        rec.force = forces
        rec.pinch_frame = None if self.pinch_frame is None else self.pinch_frame.copy()

        theta_ref_new = np.empty_like(theta_ref)
        kernels.integrate_reference(theta_ref, u_ref, CONTROL_PERIOD, self.lower, self.upper,
                                    theta_ref_new)
        theta_ref = theta_ref_new
        tau_extra = self._zeros_h
        if imp:
            # Pinch and tripod fingers regulate their normal force; a pusher in contact drives
            # the object kinematically (eq. 3) with the impedance force on top; a pusher not
            # yet in contact approaches (``pusher_approach_speed``) under its position loop.
            # (:meth:`_release_normal` and :meth:`_impedance`, a finger a compiled call)
            tau_extra = np.zeros(len(self.hand_q))
            for k, (_, g) in imp.items():
                release = releases_normal(cmd.finger(k).mode, rec.contact.get(k, False))
                kernels.impedance_terms(g, self.fingers[k - 1].hand_pos, forces[k], release,
                                        theta, theta_ref, tau_extra)
        # Inverse dynamics on the finger joints; gravity feed-forward on the palm.
        M = plant.CalcMassMatrix(ctx)
        if self._forces is not None:  # C(q, v) v - tau_g(q) in one call
            plant.CalcForceElementsContribution(ctx, self._forces)
            Cg = plant.CalcInverseDynamics(ctx, self._vdot0, self._forces)
        else:
            Cg = plant.CalcBiasTerm(ctx) - plant.CalcGravityGeneralizedForces(ctx)
        # Palm: integrate the commanded body twist into the desired pose.
        palm_q_old = self._palm_q()
        if plan.palm_moves:  # (a zero twist leaves the pose as it is: exp(0) = I)
            self.T_palm_des = self.T_palm_des @ exp_twist(cmd.palm_twist * CONTROL_PERIOD)
            palm_q = self._palm_q()
            palm_v = (palm_q - palm_q_old) / CONTROL_PERIOD
        else:
            palm_q, palm_v = palm_q_old, self._zeros6
        if not kernels.joint_torques(M, Cg, theta_ref, theta, u_ref, v, self._hv_idx,
                                     self.gains.kp, self.gains.kd, tau_extra, self._hand_act,
                                     self._palm_act, self._palm_v, palm_q, palm_v, xd):
            raise ValueError(f"controller state sizes do not fit: xd {xd.shape}, "
                             f"{len(self._hv_idx)} hand joints, {self.n_act} actuators")
        rec.theta_ref, rec.u_ref = theta_ref, u_ref
        rec.solve_s = t_solve
        rec.witness_s = witness.seconds
        rec.witness_fallbacks = self.witness_fallbacks
        witness.end()  # an observation kept by a phase condition no longer holds the query
        extra.end()
        rec.update_s = time.perf_counter() - t_wall
        self.log.append(rec)
        return EventStatus.Succeeded()

    def _set_state(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The dynamics model at the plant state ``x``: forget the last update's poses;
        return the palm's and the object's world poses ``X_WP``, ``X_WO``."""
        plant, ctx = self.plant, self.ctx
        plant.SetPositionsAndVelocities(ctx, x)
        self._poses = {}
        self._chain = None
        X_WP = plant.EvalBodyPoseInWorld(ctx, self._palm_body).GetAsMatrix4()
        X_WO = plant.EvalBodyPoseInWorld(ctx, self.obj_body).GetAsMatrix4()
        self._X_WP, self._q = X_WP, x[: self.nq]  # the finger chains' inputs
        return X_WP, X_WO

    def _palm_q(self) -> np.ndarray:
        """The palm coordinates of ``T_palm_des``, computed once per desired pose."""
        c = self._palm_q_cache
        if c is None or c[0] is not self.T_palm_des:
            c = self._palm_q_cache = (self.T_palm_des, self._palm_coordinates(self.T_palm_des))
        return c[1]


def _same_fingers(a: dict, b: dict) -> bool:
    """The same finger numbers, in the same order, each with the very same command object."""
    return len(a) == len(b) and all(ka == kb and fa is fb for (ka, fa), (kb, fb)
                                    in zip(a.items(), b.items(), strict=True))


class _LazyWitness:
    """Witness pairs per finger number, each computed at most once per update."""

    __slots__ = ("ctrl", "query", "X_WO", "_cache", "pair_distances", "seconds")

    def __init__(self, ctrl: HomController, query, X_WO: np.ndarray):
        self.ctrl, self.query, self.X_WO = ctrl, query, X_WO
        self._cache: dict[int, WitnessPair] = {}
        self.pair_distances: dict = {}  # geometry id -> its distance to the object
        self.seconds = 0.0  # spent computing witness pairs (for the profile)

    # The views are made when asked for, not kept: kept, they would make a reference cycle,
    # and every update's witness pairs (with the update's query object and the controller)
    # would wait for the garbage collector instead of going when the update ends.
    @property
    def distances(self) -> _Distances:
        return _Distances(self)

    @property
    def contacts(self) -> _Contacts:
        return _Contacts(self)

    def end(self) -> None:
        """The update is over: let go of its query object (and so of its context); the
        pairs computed so far stay readable."""
        self.query = None

    def __getitem__(self, k: int) -> WitnessPair:
        w = self._cache.get(k)
        if w is None:
            if self.query is None:
                raise HomError(f"finger {k}'s witness pair was not computed during its update: "
                               "an Observation's distances and contacts are read while the "
                               "phase condition runs, not after")
            t = time.perf_counter()
            w = self._cache[k] = self.ctrl._witness(self.query, k, self.X_WO,
                                                    self.pair_distances)
            self.seconds += time.perf_counter() - t
        return w

    def __len__(self) -> int:
        return len(self.ctrl.fingers)


class _View:
    """A read-only mapping finger number -> some property of its witness pair."""

    __slots__ = ("lazy",)

    def __init__(self, lazy: _LazyWitness):
        self.lazy = lazy

    def _value(self, w: WitnessPair):
        raise NotImplementedError

    def __getitem__(self, k: int):
        return self._value(self.lazy[k])

    def get(self, k: int, default=None):
        return self[k] if 1 <= k <= len(self.lazy) else default


class _Distances(_View):
    """Finger number -> signed distance to the object (m)."""

    __slots__ = ()

    def _value(self, w: WitnessPair) -> float:
        return w.distance


class _Contacts(_View):
    """Finger number -> in contact (signed distance <= 0)."""

    __slots__ = ()

    def _value(self, w: WitnessPair) -> bool:
        return w.distance <= 0.0
