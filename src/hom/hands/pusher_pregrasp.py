"""A pregrasp for experiment 3 (Results C): a pinch of fingers 1 and 2 with finger 3 placed as
its pusher, below the pinch axis on the palm side of the standing cylinder.

The cylinder pregrasp (:mod:`hom.hands.pregrasp`) only places the pinching fingers; finger 3
stays at the healthy pose, beside finger 2 and off the pinch line, where it has no lever about
the pinch axis. Eq. 3 needs the pusher's contact off that axis: this solver finds the joints of
fingers 1, 2 and 3 and a correction of the palm pose (6 DoF about the config's pregrasp) such
that

* fingers 1 and 2 are at ``clearance`` from the cylinder with antipodal, horizontal normals at
  ``grasp_below_top`` below its top (as the cylinder pregrasp, so the pick is the same);
* finger 3 presses the cylinder (``press`` deep), its witness point ``below`` under the pinch
  line and its normal (finger toward cylinder) along the push direction: horizontal, across
  the pinch axis, away from the palm; the start pose then backs its pressing point straight
  out along the normal to ``pusher_clearance``, so the approach (that line reversed) ends
  where it can press;
* finger 3 keeps ``finger_clearance`` from fingers 1 and 2, the other hand bodies stay
  ``clearance`` from the cylinder, and no hand geometry comes within ``table_clearance`` of the
  table.

The pinch comes first. Where the solve's compromise with finger 3 loses the pinch (a
pinching distance off ``clearance`` by more than ``pinch_tol``, or normals less antipodal
than ``antipodal_min``: custom_a, n1 . n2 = -0.935, and its index then touched the cylinder
with a proximal link and pushed it 20 mm aside in the pick), finger 3's terms are weighed
down (``PUSHER_SCALES``) until the pinch is kept with finger 3 still near its push (at least
half the lever arm ``below`` under the pinch line, within twice ``pusher_clearance`` of the
cylinder, its normal at least half along the push direction); finger 3 then starts where
that solve put it, not backed off (it is not pressing), and experiment 3's place phase takes
it the rest of the way. Where no weight does both (orca_v2: a kept pinch leaves its middle
finger 17 mm off, facing 0.34, and its pushes then turn 5 deg), the first solve stands.

``reach`` reports, for the two places experiment 3 pushes from (the lever arm below the pinch
line, and ``above`` over it, with the pinch and the palm as solved), how close finger 3's best
configuration found by a local solve comes to pressing there: (distance, lever arm,
n3 . push direction). The place above is a check only: experiment 3 slides finger 3 there over
the cylinder, which reached it on hands where this local solve does not (custom_b, wuji).
Cached by the hand's config, the cylinder and the request, like the tool pregrasp.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import DiagramBuilder
from scipy.optimize import least_squares

from hom import subassembly
from hom.cache import content_key, entry_dir, write_atomic
from hom.errors import HomError
from hom.hands.config import HandConfig, Pregrasp
from hom.hands.pregrasp_scene import (
    continuation_solve,
    hand_geometry,
    joint_ranges,
    pregrasp_at,
)
from hom.objects.cylinder import CylinderSpec
from hom.sim.queries import min_distance, witness_pair
from hom.sim.scene import build_scene, finger_geometries

VERSION = "14"  # bump when the solver changes (cache key)
# Weight of the pinch's normal terms over the pusher's: a pinch that is less than antipodal
# lets the cylinder shift in the pick (wuji: 25 mm), and finger 3 then misses it.
PINCH_FIRST = 3.0
# Where the pinch is not kept, finger 3's terms are weighed down by these, in turn, until it is.
PUSHER_SCALES = (0.3, 0.1, 0.03, 0.0)


@dataclass(frozen=True)
class PusherPinchRequest:
    """What the pregrasp must achieve."""

    pair: tuple[int, int] = (1, 2)
    pusher: int = 3
    clearance: float = 0.012  # m, pinching fingers to the cylinder (the cylinder pregrasp's)
    pusher_clearance: float = 0.008  # m, finger 3 to the cylinder
    grasp_below_top: float = 0.022  # m, the pinch line below the cylinder's top
    below: float = 0.03  # m, finger 3's witness point below the pinch line
    above: float = 0.012  # m, the check's place above the pinch line (the other side)
    press: float = 0.001  # m, the penetration finger 3 must reach
    finger_clearance: float = 0.004  # m, finger 3 to fingers 1 and 2
    table_clearance: float = 0.01  # m, any hand geometry to the table
    joint_margin: float = 0.15  # rad, solved joints inside their limits (at most 10 % of range)
    pinch_tol: float = 0.002  # m, a kept pinch: each distance this close to ``clearance``
    antipodal_min: float = 0.95  # and n1 . n2 at most minus this


@dataclass
class PusherPregrasp:
    pregrasp: Pregrasp
    distances: tuple[float, float, float]  # fingers pair[0], pair[1], pusher to the cylinder
    antipodal: float  # n1 . n2 (-1: exactly opposed)
    push_alignment: float  # n3 . push direction (1: pushing straight across the pinch axis)
    below: float  # m, finger 3's witness point under the pinch line
    finger_clearance: float
    cost: float
    pinch_first: bool = False  # finger 3's terms were weighed down to keep the pinch
    # finger 3 pressing below and above the pinch line: (distance, lever, n3 . push direction)
    reach: tuple = ()


def _finger(config: HandConfig, k: int):
    n = len(config.fingers)
    if not 1 <= k <= n:
        raise HomError(f"{config.path}: the pin-pusher needs finger {k}, the hand has {n}")
    return config.fingers[k - 1]


def solve_pusher_pregrasp(config: HandConfig, cylinder: CylinderSpec | None = None,
                          request: PusherPinchRequest | None = None,
                          hand_path=None) -> PusherPregrasp:
    """Solve (no cache) for the pin-pusher pregrasp of ``config`` on the standing cylinder."""
    req = request or PusherPinchRequest()
    cyl = cylinder or CylinderSpec()
    if config.pregrasp is None:
        raise HomError(f"{config.path}: no 'pregrasp' section (the palm's start pose comes from "
                       f"it); generate one with `hom hand pregrasp {config.path}`")
    f1, f2, f3 = (_finger(config, k) for k in (*req.pair, req.pusher))
    X_WO = cyl.rest_pose(0.0)
    X_OP = RigidTransform(RollPitchYaw(config.pregrasp.palm_rpy), config.pregrasp.palm_xyz)
    builder = DiagramBuilder()
    info = build_scene(builder, config, X_WO.multiply(X_OP), cyl, hand_path=hand_path)
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    plant, sg = info.plant, info.scene_graph
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    sgctx = sg.GetMyContextFromRoot(ctx)
    names = info.hand_joint_names
    lower, upper, healthy, q_start = joint_ranges(info, config)
    pos = {n: i for i, n in enumerate(names)}
    var_idx = np.array([pos[j] for j in (*f1.joints, *f2.joints, *f3.joints)])
    n3 = len(f3.joints)
    obj_ids = info.object_ids
    table_ids = plant.GetCollisionGeometriesForBody(plant.world_body())
    ids1, ids2, ids3 = (finger_geometries(info, f.body) for f in (f1, f2, f3))

    def chain_ids(f) -> list:
        """Geometries of a finger's moving links (its joints' child bodies)."""
        out = []
        for j in f.joints:
            out.extend(plant.GetCollisionGeometriesForBody(
                plant.GetJointByName(j, info.hand).child_body()))
        return out

    f3_chain, f12_chain = chain_ids(f3), chain_ids(f1) + chain_ids(f2)
    hand_ids, other_ids = hand_geometry(info, (f1.body, f2.body, f3.body))
    q_base = plant.GetPositions(pctx).copy()
    q_base[info.hand_q_idx] = q_start
    up = X_WO.rotation().col(2)
    pinch_W = X_WO.multiply([0.0, 0.0, cyl.height / 2 - req.grasp_below_top])

    nv = len(var_idx)

    def set_z(z, f3_joints=None):
        """Set the hand (pinch and finger 3 joints, palm from ``z``; finger 3 replaced by
        ``f3_joints`` if given) and the cylinder at rest; return the query object."""
        q = q_base.copy()
        qh = q_start.copy()
        qh[var_idx] = z[:nv]
        if f3_joints is not None:
            qh[var_idx[nv - n3:]] = f3_joints
        q[info.hand_q_idx] = qh
        q[info.palm_q_idx] = z[nv:nv + 6]
        plant.SetPositions(pctx, q)
        plant.SetFreeBodyPose(pctx, info.object_body, X_WO)
        return sg.get_query_output_port().Eval(sgctx)

    def push_direction(w1) -> np.ndarray:
        """Horizontal, across finger 1's normal (the pinch axis), away from the palm: the
        rule of the controller's observations (:func:`hom.subassembly.push_direction`)."""
        p_WP = plant.EvalBodyPoseInWorld(pctx, info.palm_body).translation()
        return subassembly.push_direction(w1.n_W, up, X_WO.translation() - p_WP)

    wn = [0.5]

    def terms(query):
        w1, w2, w3 = (witness_pair(query, ids, obj_ids) for ids in (ids1, ids2, ids3))
        mid = 0.5 * (w1.p_W0 + w2.p_W0)
        return w1, w2, w3, mid, push_direction(w1)

    def pusher_terms(query, mid, d, lever: float, distance: float) -> list:
        w3 = witness_pair(query, ids3, obj_ids)
        return [100.0 * (w3.distance - distance), wn[0] * (w3.n_W @ d - 1.0),
                10.0 * ((mid - w3.p_W0) @ up - lever),
                60.0 * max(0.0, req.finger_clearance - min_distance(query, f3_chain, f12_chain))]

    def residuals(z, pusher: float = 1.0):
        query = set_z(z)
        w1, w2, w3, mid, d = terms(query)
        wp = PINCH_FIRST * wn[0]  # the pinch's normals before the pusher's facing
        res = [100.0 * (w1.distance - req.clearance), 100.0 * (w2.distance - req.clearance),
               wp * (w1.n_W @ w2.n_W + 1.0), wp * (w1.n_W @ up), wp * (w2.n_W @ up),
               10.0 * ((w1.p_W0 - pinch_W) @ up), 10.0 * ((w2.p_W0 - pinch_W) @ up)]
        res += [pusher * r for r in pusher_terms(query, mid, d, req.below, -req.press)]
        res.append(100.0 * max(0.0, req.table_clearance
                               - min_distance(query, hand_ids, table_ids)))
        if other_ids:
            res.append(60.0 * max(0.0, req.clearance - min_distance(query, other_ids, obj_ids)))
        res.extend(0.02 * (z[:nv] - healthy[var_idx]))
        res.extend(0.05 * z[nv + 3:nv + 6])
        return np.array(res)

    # Joints kept ``joint_margin`` inside their limits: the push and the press move them on.
    margin = np.minimum(req.joint_margin, 0.1 * (upper - lower))
    lo_v, hi_v = (lower + margin)[var_idx], (upper - margin)[var_idx]
    lo3, hi3 = lo_v[nv - n3:], hi_v[nv - n3:]
    span = np.array([0.06, 0.06, 0.06, 0.8, 0.8, 0.8])
    lb = np.concatenate([lo_v, -span])
    ub = np.concatenate([hi_v, span])
    # Seeds: finger 3 abducted toward finger 2 and curled more or less.
    f3_idx = np.arange(nv - n3, nv)
    seeds = []
    for curl, abd in ((1.0, 0.0), (1.5, -0.3), (1.5, 0.3), (2.0, -0.3), (2.0, 0.3), (1.0, -0.3)):
        z0 = np.concatenate([q_start[var_idx], np.zeros(6)])
        z0[f3_idx[1:]] = np.clip(z0[f3_idx[1:]] * curl, lo3[1:], hi3[1:])
        z0[f3_idx[0]] += abd
        seeds.append(np.clip(z0, lb, ub))

    best = continuation_solve(residuals, seeds, lb, ub, wn)
    query = set_z(best.x)
    w1, w2, _, mid, d = terms(query)

    def finger3(lever: float, distance: float, seed: np.ndarray, pull: float) -> np.ndarray:
        """Finger 3's joints (the pinch and the palm as ``best``) for ``distance`` at
        ``lever``, facing the push direction, near ``seed`` (weight ``pull``)."""
        def res(q3):
            return np.array(pusher_terms(set_z(best.x, q3), mid, d, lever, distance)
                            + list(pull * (q3 - seed)))

        wn[0] = 3.0
        return least_squares(res, np.clip(seed, lo3, hi3), bounds=(lo3, hi3), diff_step=1e-4,
                             max_nfev=200).x

    def pinch_kept(w1, w2) -> bool:
        return bool(max(abs(w1.distance - req.clearance), abs(w2.distance - req.clearance))
                    <= req.pinch_tol and w1.n_W @ w2.n_W <= -req.antipodal_min)

    pinch_first = not pinch_kept(w1, w2)
    if pinch_first:  # finger 3's terms weighed down until the pinch is kept
        pinch_first = False
        for scale in PUSHER_SCALES:
            pinch = continuation_solve(lambda z, c=scale: residuals(z, pusher=c), seeds, lb, ub,
                                       wn)
            w1p, w2p, w3p, mid_p, d_p = terms(set_z(pinch.x))
            # Finger 3 still near where it pushes: under the pinch line, close, facing.
            near = ((mid_p - w3p.p_W0) @ up >= 0.5 * req.below
                    and w3p.distance <= 2.0 * req.pusher_clearance and w3p.n_W @ d_p >= 0.5)
            if pinch_kept(w1p, w2p) and near:
                best, pinch_first = pinch, True
                w1, w2, _, mid, d = terms(set_z(best.x))
                break
    q_touch = best.x[f3_idx].copy()

    body3 = plant.GetBodyByName(f3.body, info.hand)

    def back_off(q_touch: np.ndarray) -> np.ndarray:
        """Finger 3 where its pressing point, moved straight back along the normal, is
        ``pusher_clearance`` from the cylinder, its distal link turned as when pressing: the
        approach (the planner keeps the relative orientation) is that line reversed."""
        wt = witness_pair(set_z(best.x, q_touch), ids3, obj_ids)
        target = wt.p_W1 - wt.n_W * (req.pusher_clearance - wt.distance)
        R_touch = plant.EvalBodyPoseInWorld(pctx, body3).rotation().matrix()

        def res(q3):
            w = witness_pair(set_z(best.x, q3), ids3, obj_ids)
            dR = R_touch.T @ plant.EvalBodyPoseInWorld(pctx, body3).rotation().matrix()
            rot = 0.5 * np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]])
            return np.concatenate([[100.0 * (w.distance - req.pusher_clearance)],
                                   100.0 * (w.p_W1 - target), 3.0 * rot,
                                   0.05 * (q3 - q_touch)])

        return least_squares(res, q_touch, bounds=(lo3, hi3), diff_step=1e-4, max_nfev=200).x

    def where(q3) -> tuple[float, float, float]:
        wq = witness_pair(set_z(best.x, q3), ids3, obj_ids)
        return float(wq.distance), float((mid - wq.p_W0) @ up), float(wq.n_W @ d)

    # The start: finger 3 backed off from where it presses (the approach ends there). The
    # check: a local solve for pressing above the pinch (experiment 3 slides there instead).
    q_above = finger3(-req.above, -req.press, q_touch * 1.3, 0.02)
    reach = (where(q_touch), where(q_above))
    if not pinch_first:  # (else finger 3 is not pressing: the place phase takes it there)
        best.x[f3_idx] = back_off(q_touch)
    query = set_z(best.x)
    w1, w2, w3, mid, d = terms(query)
    qh = q_start.copy()
    qh[var_idx] = best.x[: len(var_idx)]
    pre = pregrasp_at(info, pctx, X_WO, qh)
    return PusherPregrasp(pre, (float(w1.distance), float(w2.distance), float(w3.distance)),
                          float(w1.n_W @ w2.n_W), float(w3.n_W @ d),
                          float((mid - w3.p_W0) @ up),
                          float(min_distance(query, f3_chain, f12_chain)), float(best.cost),
                          pinch_first, tuple(reach))


def pusher_pregrasp(config: HandConfig, cylinder: CylinderSpec | None = None,
                    request: PusherPinchRequest | None = None,
                    hand_path=None) -> PusherPregrasp:
    """:func:`solve_pusher_pregrasp`, cached by the hand's config, the cylinder and the
    request."""
    req = request or PusherPinchRequest()
    cyl = cylinder or CylinderSpec()
    cfg_text = config.path.read_text() if config.path and config.path.exists() else config.name
    key = content_key(VERSION, cfg_text, json.dumps(asdict(cyl), sort_keys=True),
                      json.dumps(asdict(req), sort_keys=True))
    path = entry_dir("pusher_pregrasps", key) / "pregrasp.json"
    if path.exists():
        d = json.loads(path.read_text())
        p = d.pop("pregrasp")
        d["distances"] = tuple(d["distances"])
        d["reach"] = tuple(tuple(r) for r in d.get("reach", ()))
        return PusherPregrasp(Pregrasp(p["joints"], tuple(p["palm_xyz"]), tuple(p["palm_rpy"])),
                              **d)
    res = solve_pusher_pregrasp(config, cyl, req, hand_path)
    write_atomic(path, lambda p: p.write_text(json.dumps(asdict(res), indent=1)))
    return res


__all__ = ["PusherPinchRequest", "PusherPregrasp", "pusher_pregrasp", "solve_pusher_pregrasp"]
