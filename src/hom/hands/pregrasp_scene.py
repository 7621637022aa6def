"""What the pregrasp solvers share: the hand's joint ranges and start pose in a scene, and its
collision geometry split into the fingers that move and the rest."""

from __future__ import annotations

import numpy as np

from hom.hands.config import HandConfig


def joint_ranges(info, config: HandConfig):
    """``(lower, upper, healthy, q_start)`` over ``info.hand_joint_names``: the joint limits,
    the healthy pose and the config's pregrasp (healthy where it is silent), both clipped to
    the limits."""
    plant, names = info.plant, info.hand_joint_names
    lower = np.array([plant.GetJointByName(n, info.hand).position_lower_limits()[0]
                      for n in names])
    upper = np.array([plant.GetJointByName(n, info.hand).position_upper_limits()[0]
                      for n in names])
    healthy = np.clip(np.array([config.healthy.get(n, 0.0) for n in names]), lower, upper)
    start = dict(config.healthy)
    if config.pregrasp is not None:
        start.update(config.pregrasp.joints)
    q_start = np.clip(np.array([start.get(n, 0.0) for n in names]), lower, upper)
    return lower, upper, healthy, q_start


def hand_geometry(info, finger_bodies) -> tuple[list, list]:
    """``(hand_ids, other_ids)``: every collision geometry of the hand, and those of the bodies
    not welded to any of ``finger_bodies`` (names)."""
    plant = info.plant
    welded = set()
    for b in finger_bodies:
        for wb in plant.GetBodiesWeldedTo(plant.GetBodyByName(b, info.hand)):
            welded.add(wb.name())
    hand_ids, other_ids = [], []
    for bi in plant.GetBodyIndices(info.hand):
        body = plant.get_body(bi)
        g = plant.GetCollisionGeometriesForBody(body)
        hand_ids.extend(g)
        if body.name() not in welded:
            other_ids.extend(g)
    return hand_ids, other_ids


def continuation_solutions(residuals, seeds, lb, ub, wn: list, weights=(1.5, 3.0, 8.0),
                           good: float = -1.0) -> list:
    """Bounded least squares from each seed, first with the normal terms' weight ``wn[0]`` at
    0.5 (a feasible pose), then raised through ``weights`` (insist on the normals); every
    seed's result (scipy's ``OptimizeResult``), in seed order, stopping after the first whose
    cost is below ``good``."""
    from scipy.optimize import least_squares

    out = []
    for z0 in seeds:
        wn[0] = 0.5
        s = least_squares(residuals, np.clip(z0, lb, ub), bounds=(lb, ub), diff_step=1e-4,
                          max_nfev=200)
        for w in weights:
            wn[0] = w
            s = least_squares(residuals, s.x, bounds=(lb, ub), diff_step=1e-4, max_nfev=150)
        out.append(s)
        if s.cost < good:
            break
    return out


def continuation_solve(residuals, seeds, lb, ub, wn: list, weights=(1.5, 3.0, 8.0),
                       good: float = 2e-3):
    """The best of :func:`continuation_solutions` (the first below ``good``, if one is)."""
    return min(continuation_solutions(residuals, seeds, lb, ub, wn, weights, good),
               key=lambda s: s.cost)


def pregrasp_at(info, pctx, X_WO, q_hand: np.ndarray):
    """The :class:`hom.hands.config.Pregrasp` of the scene's current state: ``q_hand`` (over
    ``info.hand_joint_names``) and the palm's pose in the object frame ``X_WO``."""
    from hom.hands.config import Pregrasp

    X_WP = info.plant.EvalBodyPoseInWorld(pctx, info.palm_body)
    X_OP = X_WO.inverse().multiply(X_WP)
    return Pregrasp(joints={n: float(round(v, 5))
                            for n, v in zip(info.hand_joint_names, q_hand, strict=True)},
                    palm_xyz=tuple(float(round(v, 6)) for v in X_OP.translation()),
                    palm_rpy=tuple(float(round(v, 6))
                                   for v in X_OP.rotation().ToRollPitchYaw().vector()))
