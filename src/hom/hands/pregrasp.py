"""A suggested pregrasp: fingers 1 and 2 near pinching the cylinder (Results A).

The hand is placed above the standing cylinder, fingers pointing down, and the pinch is
found by a bounded nonlinear least-squares problem over the joints of fingers 1 and 2 and
the cylinder's position in the palm frame:

* each pinching finger body at ``clearance`` from the cylinder (signed distance, Drake),
* the two GCF normals opposite (antipodal) and orthogonal to the cylinder axis,
* the witness points ``grasp_below_top`` below the cylinder's top,
* every other hand body at least ``clearance`` away, joints near the healthy pose.

The palm's finger direction and normal are estimated from the hand itself (the straight
fingers' direction, and the direction fingertips move when flexing), so the same code
serves any hand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder

from hom.hands.config import HandConfig
from hom.hands.pregrasp_scene import continuation_solve, hand_geometry, joint_ranges
from hom.objects.cylinder import CylinderSpec
from hom.sim.queries import min_distance, witness_pair
from hom.sim.scene import build_scene, finger_geometries


@dataclass
class PregraspResult:
    joints: dict[str, float]
    palm_xyz: tuple[float, float, float]
    palm_rpy: tuple[float, float, float]
    cost: float
    distances: tuple[float, float]
    min_other_clearance: float


class _Kin:
    """A kinematic view of the scene: set joints and object pose, query distances."""

    def __init__(self, config: HandConfig, cylinder: CylinderSpec, hand_path=None):
        builder = DiagramBuilder()
        self.info = build_scene(builder, config, RigidTransform(), cylinder, hand_path=hand_path)
        self.diagram = builder.Build()
        self.ctx = self.diagram.CreateDefaultContext()
        self.plant = self.info.plant
        self.pctx = self.plant.GetMyMutableContextFromRoot(self.ctx)
        self.sg = self.info.scene_graph
        self.sgctx = self.sg.GetMyContextFromRoot(self.ctx)
        self.obj_id = self.plant.GetCollisionGeometriesForBody(self.info.object_body)[0]
        self.q0 = self.plant.GetPositions(self.pctx).copy()
        self.palm = self.info.palm_body

    def set(self, q_hand: np.ndarray, X_PO: RigidTransform) -> None:
        q = self.q0.copy()
        q[self.info.hand_q_idx] = q_hand
        self.plant.SetPositions(self.pctx, q)
        X_WP = self.plant.EvalBodyPoseInWorld(self.pctx, self.palm)
        self.plant.SetFreeBodyPose(self.pctx, self.info.object_body, X_WP.multiply(X_PO))

    def query(self):
        return self.sg.get_query_output_port().Eval(self.sgctx)

    def X_WP(self) -> RigidTransform:
        return self.plant.EvalBodyPoseInWorld(self.pctx, self.palm)

    def point_in_palm(self, body_name: str) -> np.ndarray:
        body = self.plant.GetBodyByName(body_name, self.info.hand)
        X_WB = self.plant.EvalBodyPoseInWorld(self.pctx, body)
        return self.X_WP().inverse().multiply(X_WB.translation())


def palm_directions(kin: _Kin, config: HandConfig, healthy: np.ndarray):
    """The palm's finger direction and palm normal, in the palm frame, from the hand itself."""
    names = kin.info.hand_joint_names
    far = RigidTransform([10.0, 10.0, 10.0])
    zero = np.zeros(len(names))
    kin.set(zero, far)
    tips0 = np.array([kin.point_in_palm(f.body) for f in config.fingers[1:]])
    bases = []
    for f in config.fingers[1:]:
        j = kin.plant.GetJointByName(f.joints[0], kin.info.hand)
        X_WJ = j.frame_on_child().CalcPoseInWorld(kin.pctx)
        bases.append(kin.X_WP().inverse().multiply(X_WJ.translation()))
    x_f = (tips0 - np.array(bases)).mean(axis=0)
    x_f /= np.linalg.norm(x_f)
    kin.set(healthy, far)
    tips_h = np.array([kin.point_in_palm(f.body) for f in config.fingers[1:]])
    disp = (tips_h - tips0).mean(axis=0)
    n_p = disp - x_f * (disp @ x_f)
    if np.linalg.norm(n_p) < 1e-6:
        n_p = np.cross(x_f, [0.0, 0.0, 1.0] if abs(x_f[2]) < 0.9 else [1.0, 0.0, 0.0])
    n_p /= np.linalg.norm(n_p)
    return x_f, n_p


def suggest_pregrasp(config: HandConfig, cylinder: CylinderSpec | None = None,
                     clearance: float = 0.012, grasp_below_top: float = 0.022,
                     hand_path=None) -> PregraspResult:
    """Solve for a pregrasp near pinching the cylinder with fingers 1 and 2."""
    cylinder = cylinder or CylinderSpec()
    other_clearance = clearance + 0.006
    kin = _Kin(config, cylinder, hand_path)
    info = kin.info
    names = info.hand_joint_names
    lower, upper, healthy, _ = joint_ranges(info, config)
    x_f, n_p = palm_directions(kin, config, healthy)
    up = -x_f  # fingers point down: the cylinder's axis (bottom→top) is the palm's -x_f
    x_o = n_p - up * (n_p @ up)
    x_o /= np.linalg.norm(x_o)
    R_PO = RotationMatrix(np.column_stack([x_o, np.cross(up, x_o), up]))

    f1, f2 = config.fingers[0], config.fingers[1]
    pos = {n: i for i, n in enumerate(names)}
    var_idx = np.array([pos[j] for j in (*f1.joints, *f2.joints)])
    ids1, ids2 = finger_geometries(info, f1.body), finger_geometries(info, f2.body)
    _, other_ids = hand_geometry(info, (f1.body, f2.body))

    # Initial guess: the cylinder centre between fingertips 1 and 2 at the healthy pose.
    kin.set(healthy, RigidTransform([10.0, 10.0, 10.0]))
    mid = 0.5 * (kin.point_in_palm(f1.body) + kin.point_in_palm(f2.body))
    c0 = mid + up * (cylinder.height / 2 - grasp_below_top) + n_p * 0.0

    def unpack(z):
        q = healthy.copy()
        q[var_idx] = z[: len(var_idx)]
        return q, z[len(var_idx):]

    wn = [0.5]  # weight of the normal (antipodal, horizontal) terms; raised by continuation

    def residuals(z):
        q, c = unpack(z)
        kin.set(q, RigidTransform(R_PO, c))
        query = kin.query()
        w1, w2 = witness_pair(query, ids1, kin.obj_id), witness_pair(query, ids2, kin.obj_id)
        up_W = kin.X_WP().rotation().multiply(up)
        X_WO = kin.X_WP().multiply(RigidTransform(R_PO, c))
        top_W = X_WO.multiply([0, 0, cylinder.height / 2 - grasp_below_top])
        res = [
            100.0 * (w1.distance - clearance), 100.0 * (w2.distance - clearance),
            wn[0] * (w1.n_W @ w2.n_W + 1.0),
            wn[0] * (w1.n_W @ up_W), wn[0] * (w2.n_W @ up_W),
            10.0 * ((w1.p_W0 - top_W) @ up_W), 10.0 * ((w2.p_W0 - top_W) @ up_W),
        ]
        others = min_distance(query, other_ids, kin.obj_id) if other_ids else 1.0
        res.append(60.0 * max(0.0, other_clearance - others))
        res.extend(0.02 * (q[var_idx] - healthy[var_idx]))
        return np.array(res)

    lb = np.concatenate([lower[var_idx], c0 - 0.15])
    ub = np.concatenate([upper[var_idx], c0 + 0.15])
    # A few starts: the cylinder nearer the fingertips or the palm, fingers more or less curled;
    # continuation from the feasible pinch to antipodal, horizontal normals.
    seeds = []
    for dn, df, curl in ((0.0, 0.0, 1.0), (0.015, 0.0, 1.0), (0.0, 0.02, 1.0), (0.015, 0.02, 1.4),
                         (0.03, 0.0, 1.4), (-0.01, 0.01, 0.7)):
        q_seed = np.clip(healthy[var_idx] * curl, lower[var_idx], upper[var_idx])
        seeds.append(np.concatenate([q_seed, c0 + n_p * dn + x_f * df]))
    sol = continuation_solve(residuals, seeds, lb, ub, wn, weights=(1.5, 3.0))
    wn[0] = 3.0
    q, c = unpack(sol.x)
    kin.set(q, RigidTransform(R_PO, c))
    query = kin.query()
    d1 = witness_pair(query, ids1, kin.obj_id).distance
    d2 = witness_pair(query, ids2, kin.obj_id).distance
    others = min_distance(query, other_ids, kin.obj_id) if other_ids else 1.0
    X_OP = RigidTransform(R_PO, c).inverse()
    rpy = X_OP.rotation().ToRollPitchYaw().vector()
    return PregraspResult(
        joints={n: float(round(v, 5)) for n, v in zip(names, q, strict=True)},
        palm_xyz=tuple(float(round(v, 6)) for v in X_OP.translation()),
        palm_rpy=tuple(float(round(v, 6)) for v in rpy),
        cost=float(sol.cost), distances=(float(d1), float(d2)), min_other_clearance=float(others))


def pregrasp_yaml(result: PregraspResult, indent: str = "") -> str:
    """The ``pregrasp:`` section for a hand config, with comments."""
    lines = [
        f"{indent}pregrasp:   # near pinching the cylinder with fingers 1 and 2 "
        f"(distances {result.distances[0] * 1e3:.1f}, {result.distances[1] * 1e3:.1f} mm)",
        f"{indent}  palm_in_object:   # palm pose in the cylinder frame (centre, z up)",
        f"{indent}    xyz: [{', '.join(f'{v:.6f}' for v in result.palm_xyz)}]",
        f"{indent}    rpy: [{', '.join(f'{v:.6f}' for v in result.palm_rpy)}]",
        f"{indent}  joints:",
    ]
    lines += [f"{indent}    {k}: {v:.5f}" for k, v in result.joints.items()]
    return "\n".join(lines) + "\n"


def write_pregrasp(config_path, result: PregraspResult) -> None:
    """Replace (or append) the ``pregrasp:`` section of a config file, keeping its comments."""
    from pathlib import Path

    path = Path(config_path)
    text = path.read_text().splitlines(keepends=True)
    out, skipping = [], False
    for line in text:
        if line.startswith("pregrasp:"):
            skipping = True
            continue
        if skipping and (line.startswith((" ", "\t")) or not line.strip()):
            continue
        skipping = False
        out.append(line)
    body = "".join(out).rstrip("\n") + "\n"
    path.write_text(body + pregrasp_yaml(result))
