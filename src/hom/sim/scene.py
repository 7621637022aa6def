"""The simulated scene: a hand on a floating palm, a table and an object, in Drake.

* The palm is a fully actuated floating base (DESIGN step 6): three prismatic and three
  revolute joints in a ``palm_base`` model instance, driven by stiff implicit PD actuators
  toward a desired palm pose integrated from the commanded palm twist.
* Every finger joint gets a torque actuator (vendor URDFs declare none); the HOM
  controller computes those torques by inverse dynamics.
* Hydroelastic contact (compliant hand links; rigid table; a rigid cylinder, or an object's
  own compliant parts), SAP at 1 ms.
* Hand self-collision is filtered: the convex hulls of neighbouring links overlap.

:func:`build_scene` builds it; the controller uses the same plant with a context of its own
as its dynamics model.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Box,
    CollisionFilterDeclaration,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlantSceneGraph,
    ContactModel,
    DiscreteContactApproximation,
    MultibodyPlant,
)
from pydrake.multibody.tree import (
    JointActuatorIndex,
    ModelInstanceIndex,
    PdControllerGains,
    PrismaticJoint,
    RevoluteJoint,
    SpatialInertia,
    UnitInertia,
)
from pydrake.systems.framework import DiagramBuilder

from hom.errors import HomError
from hom.hands.config import HandConfig
from hom.hands.description import prepare_urdf
from hom.hands.search import GENERATED_PREFIX, require_description
from hom.objects import ObjectSpec
from hom.objects.cylinder import CylinderSpec
from hom.sim.lifetime import fresh_context
from hom.sim.materials import hydro_props

PALM_JOINTS = ("palm_x", "palm_y", "palm_z", "palm_yaw", "palm_pitch", "palm_roll")
TABLE_TOP_Z = 0.0


@dataclass(frozen=True)
class ContactSettings:
    """Hydroelastic settings, stated in the README; the same for every hand."""

    time_step: float = 1e-3
    hand_modulus: float = 1.0e6
    table_friction: float = 0.8
    hand_friction: float = 1.0
    # Tessellation of compliant primitives (capsules, spheres) on the hand; meshes use their
    # hulls as they are. A coarse hint shrinks a capsule's contact mesh well inside the shape
    # that signed distance sees.
    hand_resolution_hint: float = 0.005
    dissipation: float = 5.0  # s/m, Hunt-Crossley ("lagged", "similar")
    relaxation_time: float = 0.01  # s, SAP's Kelvin-Voigt model ("sap" only)
    # Drake's discrete contact approximation, all solved by SAP: "sap" (SAP's Kelvin-Voigt
    # model, relaxation_time), "lagged" or "similar" (Hunt-Crossley, dissipation). "lagged"
    # makes a pinch step 10-15 % cheaper (a table point contact 10 % dearer) with the same
    # mean metrics, but doubles the brief slip at a twist reversal (max_slide_speed_mps):
    # benchmarks/bench_plant.py, README "Contact settings".
    discrete_approximation: str = "sap"


_APPROXIMATIONS = {"sap": DiscreteContactApproximation.kSap,
                   "lagged": DiscreteContactApproximation.kLagged,
                   "similar": DiscreteContactApproximation.kSimilar}


def _approximation(settings: ContactSettings) -> DiscreteContactApproximation:
    try:
        return _APPROXIMATIONS[settings.discrete_approximation]
    except KeyError:
        raise HomError(f"ContactSettings.discrete_approximation "
                       f"{settings.discrete_approximation!r} is not one of "
                       f"{sorted(_APPROXIMATIONS)}; pick one of those") from None


@dataclass
class FingerIndex:
    """Where one finger lives in the plant: its body, joints, state and actuator indices."""

    name: str
    body_name: str
    joint_names: tuple[str, ...]
    q_idx: np.ndarray
    v_idx: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    distal_axis_B: np.ndarray  # the distal joint axis in the finger-body frame
    bodies: tuple[str, ...] = ()  # all links this finger's joints move (for clearance)


@dataclass
class SceneInfo:
    """Handles into a built scene."""

    plant: MultibodyPlant
    scene_graph: SceneGraph
    hand: ModelInstanceIndex
    palm_base: ModelInstanceIndex
    object: ModelInstanceIndex
    config: HandConfig
    obj_spec: ObjectSpec
    fingers: list[FingerIndex] = field(default_factory=list)
    palm_q_idx: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    palm_v_idx: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    hand_q_idx: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    hand_v_idx: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    hand_joint_names: list[str] = field(default_factory=list)
    object_q_idx: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    T_W_palm0: RigidTransform = field(default_factory=RigidTransform)
    hand_actuator_idx: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    palm_actuator_idx: np.ndarray = field(default_factory=lambda: np.zeros(0, int))

    @property
    def palm_body(self):
        return self.plant.GetBodyByName(self.config.palm, self.hand)

    object_ids: tuple = ()  # the object's collision geometries

    @property
    def object_body(self):
        return self.plant.GetBodyByName(self.obj_spec.name, self.object)

    @property
    def cylinder(self) -> ObjectSpec:
        """The object (named for the cylinder experiments that use it)."""
        return self.obj_spec


def description_urdf(config: HandConfig, hand_path: list[str] | None = None) -> Path:
    """The prepared (palm-rooted, absolute-path) URDF for a hand config."""
    loc = require_description(config, hand_path)
    units = str(config.extra.get("mesh_units", "auto"))
    if loc.generated:
        import tempfile

        from hom.hands.custom import write_custom_hand

        name = config.description[len(GENERATED_PREFIX):]
        with tempfile.TemporaryDirectory() as tmp:
            src = write_custom_hand(name, Path(tmp))
            return prepare_urdf(src, config.palm, mesh_units=units)
    return prepare_urdf(loc.path, config.palm, mesh_units=units)


def _dummy_inertia() -> SpatialInertia:
    return SpatialInertia(1e-3, np.zeros(3), UnitInertia.SolidSphere(0.01))


def _add_palm_base(plant: MultibodyPlant, palm_body, T_W_palm0: RigidTransform):
    """Six actuated joints world → palm, zero at the initial palm pose ``T_W_palm0``."""
    inst = plant.AddModelInstance("palm_base")
    names = ["palm_bx", "palm_by", "palm_bz", "palm_byaw", "palm_bpitch", "palm_broll"]
    dummies = [plant.AddRigidBody(n, inst, _dummy_inertia()) for n in names]
    frames = [plant.world_frame()] + [d.body_frame() for d in dummies]
    children = [d.body_frame() for d in dummies]
    axes = [np.array(a, float) for a in ([1, 0, 0], [0, 1, 0], [0, 0, 1],
                                         [0, 0, 1], [0, 1, 0], [1, 0, 0])]
    joints = []
    for k, name in enumerate(PALM_JOINTS):
        parent = frames[k]
        if k == 0:
            parent = plant.AddFrame(
                _fixed_frame("palm_origin", plant.world_frame(), T_W_palm0, inst))
        if k < 3:
            j = PrismaticJoint(name, parent, children[k], axes[k], damping=0.0)
        else:
            j = RevoluteJoint(name, parent, children[k], axes[k], damping=0.0)
        joints.append(plant.AddJoint(j))
    plant.WeldFrames(dummies[-1].body_frame(), palm_body.body_frame())
    return inst, joints


def _fixed_frame(name, parent, X, inst):
    from pydrake.multibody.tree import FixedOffsetFrame

    return FixedOffsetFrame(name, parent, X, inst)


def build_scene(
    builder: DiagramBuilder | None,
    config: HandConfig,
    T_W_palm0: RigidTransform,
    obj: ObjectSpec | None = None,
    settings: ContactSettings | None = None,
    hand_path: list[str] | None = None,
) -> SceneInfo:
    """Add a plant and SceneGraph to ``builder`` with hand, palm base, table and object
    (the cylinder by default).

    The plant is finalized; the returned handles index it.
    """
    obj = obj or CylinderSpec()
    settings = settings or ContactSettings()
    urdf = description_urdf(config, hand_path)
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, settings.time_step)
    plant.set_discrete_contact_approximation(_approximation(settings))
    plant.set_contact_model(ContactModel.kHydroelasticWithFallback)
    parser = Parser(plant, scene_graph)
    try:
        (hand,) = parser.AddModels(str(urdf))
    except RuntimeError as e:
        raise HomError(f"{config.path}: Drake could not load {urdf}: {str(e).splitlines()[0]}") \
            from None
    if not plant.HasBodyNamed(config.palm, hand):
        raise HomError(f"{config.path}: palm link {config.palm!r} not in the description")
    palm_body = plant.GetBodyByName(config.palm, hand)
    palm_base, _ = _add_palm_base(plant, palm_body, T_W_palm0)

    # Table and object.
    obj_inst = plant.AddModelInstance("object")
    obj_body = plant.AddRigidBody(obj.name, obj_inst, obj.spatial_inertia())
    table_props = hydro_props(0.0, settings.table_friction, settings.dissipation,
                               settings.relaxation_time, rigid=True)
    X_table = RigidTransform([0.0, 0.0, TABLE_TOP_Z - 0.025])
    plant.RegisterCollisionGeometry(plant.world_body(), X_table, Box(0.6, 0.6, 0.05),
                                    "table", table_props)
    plant.RegisterVisualGeometry(plant.world_body(), X_table, Box(0.6, 0.6, 0.05),
                                 "table", np.array([0.55, 0.45, 0.35, 1.0]))
    object_ids = obj.register(plant, obj_body, dissipation=settings.dissipation,
                              relaxation_time=settings.relaxation_time)
    # Fixtures the object brings (a tool rest): rigid, fixed to the world, like the table.
    for name, box, X in (obj.fixtures() if hasattr(obj, "fixtures") else ()):
        plant.RegisterCollisionGeometry(plant.world_body(), X, box, name, table_props)
        plant.RegisterVisualGeometry(plant.world_body(), X, box, name,
                                     np.array([0.45, 0.45, 0.5, 1.0]))
    _make_hand_compliant(plant, scene_graph, hand, settings)

    info = SceneInfo(plant=plant, scene_graph=scene_graph, hand=hand, palm_base=palm_base,
                     object=obj_inst, config=config, obj_spec=obj, T_W_palm0=T_W_palm0,
                     object_ids=tuple(object_ids))
    _add_actuators(plant, hand, palm_base, config, settings)
    plant.Finalize()
    _filter_hand_self_collision(plant, scene_graph, hand)
    _index(info)
    return info


def _make_hand_compliant(plant, scene_graph, hand, settings: ContactSettings) -> None:
    """Give every hand collision geometry compliant hydroelastic properties.

    Drake represents a compliant ``Mesh`` by its convex hull; for finger links that is the
    shape that touches the object.
    """
    props = hydro_props(settings.hand_modulus, settings.hand_friction, settings.dissipation,
                         settings.relaxation_time, resolution=settings.hand_resolution_hint)
    from pydrake.geometry import RoleAssign

    for bi in plant.GetBodyIndices(hand):
        for gid in plant.GetCollisionGeometriesForBody(plant.get_body(bi)):
            scene_graph.AssignRole(plant.get_source_id(), gid, props, RoleAssign.kReplace)


def _add_actuators(plant, hand, palm_base, config: HandConfig, settings) -> None:
    missing = []
    for f in config.fingers:
        if not plant.HasBodyNamed(f.body, hand):
            missing.append(f"body {f.body!r} (finger {f.name})")
        for j in f.joints:
            if not plant.HasJointNamed(j, hand):
                missing.append(f"joint {j!r} (finger {f.name})")
    if missing:
        raise HomError(f"{config.path}: the description has no {', '.join(missing)}; "
                       "fix the names in the config")
    for ji in plant.GetJointIndices(hand):
        joint = plant.get_joint(ji)
        if joint.num_velocities() == 1:
            act = plant.AddJointActuator(f"act_{joint.name()}", joint, config.effort_limit)
            # Reflected actuator inertia (rotor inertia x gear ratio^2), as real finger drives
            # have; the ORCA MJCF's armature is the same 1e-3 kg m^2.
            act.set_default_rotor_inertia(config.armature)
            act.set_default_gear_ratio(1.0)
    for name in PALM_JOINTS:
        joint = plant.GetJointByName(name, palm_base)
        act = plant.AddJointActuator(f"act_{name}", joint)
        if name in ("palm_x", "palm_y", "palm_z"):
            act.set_controller_gains(PdControllerGains(p=4.0e4, d=6.0e2))
        else:
            act.set_controller_gains(PdControllerGains(p=2.0e2, d=6.0))


def _filter_hand_self_collision(plant, scene_graph, hand) -> None:
    bodies = [plant.get_body(bi) for bi in plant.GetBodyIndices(hand)]
    geoms = plant.CollectRegisteredGeometries(bodies)
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(geoms))


def _index(info: SceneInfo) -> None:
    plant, cfg = info.plant, info.config
    palm_joints = [plant.GetJointByName(n, info.palm_base) for n in PALM_JOINTS]
    info.palm_q_idx = np.array([j.position_start() for j in palm_joints])
    info.palm_v_idx = np.array([j.velocity_start() for j in palm_joints])
    hand_joints = [plant.get_joint(ji) for ji in plant.GetJointIndices(info.hand)
                   if plant.get_joint(ji).num_velocities() == 1]
    info.hand_joint_names = [j.name() for j in hand_joints]
    info.hand_q_idx = np.array([j.position_start() for j in hand_joints])
    info.hand_v_idx = np.array([j.velocity_start() for j in hand_joints])
    cyl = info.object_body
    info.object_q_idx = np.arange(cyl.floating_positions_start(),
                                  cyl.floating_positions_start() + 7)
    # Actuator order in the plant's actuation vector.
    hand_act, palm_act = [], []
    for k in range(plant.num_actuators()):
        act = plant.get_joint_actuator(JointActuatorIndex(k))
        (hand_act if act.joint().model_instance() == info.hand else palm_act).append(
            (act.input_start(), act.joint().name()))
    name_to_hand_pos = {n: i for i, n in enumerate(info.hand_joint_names)}
    info.hand_actuator_idx = np.array(
        [s for s, n in sorted(hand_act, key=lambda t: name_to_hand_pos[t[1]])])
    info.palm_actuator_idx = np.array(
        [s for s, n in sorted(palm_act, key=lambda t: PALM_JOINTS.index(t[1]))])

    ctx = fresh_context(plant)
    for f in cfg.fingers:
        joints = [plant.GetJointByName(j, info.hand) for j in f.joints]
        for j in joints:
            if j.num_velocities() != 1:
                raise HomError(f"{cfg.path}: joint {j.name()!r} of finger {f.name} is not a "
                               "revolute or prismatic joint")
        lower = np.array([j.position_lower_limits()[0] for j in joints])
        upper = np.array([j.position_upper_limits()[0] for j in joints])
        bad = [j.name() for j, lo, hi in zip(joints, lower, upper, strict=True) if not lo < hi]
        if bad:
            raise HomError(f"{cfg.path}: joints {bad} have lower limit >= upper limit; fix the "
                           "description's <limit> elements")
        body = plant.GetBodyByName(f.body, info.hand)
        distal = joints[-1]
        axis_J = np.asarray(distal.revolute_axis() if isinstance(distal, RevoluteJoint)
                            else distal.translation_axis(), float)
        X_BJ = distal.frame_on_child().CalcPose(ctx, body.body_frame())
        axis_B = X_BJ.rotation().matrix() @ axis_J
        moved = _bodies_moved_by(plant, joints)
        info.fingers.append(FingerIndex(
            name=f.name, body_name=f.body, joint_names=f.joints,
            q_idx=np.array([j.position_start() for j in joints]),
            v_idx=np.array([j.velocity_start() for j in joints]),
            lower=lower, upper=upper, distal_axis_B=axis_B / np.linalg.norm(axis_B),
            bodies=tuple(moved)))


def _bodies_moved_by(plant, joints) -> list[str]:
    """Names of the bodies downstream of the first joint of a finger."""
    first_child = joints[0].child_body()
    names = []
    for bi in plant.GetBodiesKinematicallyAffectedBy([joints[0].index()]):
        names.append(plant.get_body(bi).name())
    return names or [first_child.name()]


def finger_geometries(info: SceneInfo, body_name: str) -> list:
    """Collision geometry ids of a finger body and of bodies welded to it."""
    plant = info.plant
    body = plant.GetBodyByName(body_name, info.hand)
    ids = []
    for b in plant.GetBodiesWeldedTo(body):
        if b.model_instance() == info.hand:
            ids.extend(plant.GetCollisionGeometriesForBody(b))
    return ids


def set_initial_state(info: SceneInfo, context, q_hand: dict[str, float]) -> None:
    """Palm at its initial pose (palm joints zero), fingers at ``q_hand``, object at rest.

    ``context`` is the root (diagram) context.
    """
    plant = info.plant
    pc = plant.GetMyMutableContextFromRoot(context)
    for name, val in q_hand.items():
        if plant.HasJointNamed(name, info.hand):
            joint = plant.GetJointByName(name, info.hand)
            lo, hi = joint.position_lower_limits()[0], joint.position_upper_limits()[0]
            joint.set_angle(pc, float(np.clip(val, lo, hi))) if isinstance(joint, RevoluteJoint) \
                else joint.set_translation(pc, float(np.clip(val, lo, hi)))
    plant.SetFreeBodyPose(pc, info.object_body, object_pose_on_table(info.obj_spec))


def object_pose_on_table(obj: ObjectSpec) -> RigidTransform:
    """The object at rest on the table (the cylinder: upright at the world origin)."""
    return obj.rest_pose(TABLE_TOP_Z)


__all__ = ["SceneInfo", "FingerIndex", "ContactSettings", "build_scene", "finger_geometries",
           "set_initial_state", "object_pose_on_table", "description_urdf"]
