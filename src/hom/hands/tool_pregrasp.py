"""A pregrasp for picking a tool that lies on the table (Results D: "fingers 1 and 3 picked up
the screwdriver from a table in a pinch").

The hand keeps the orientation of its cylinder pregrasp (fingers down), turned about the
vertical so that the pinch axis of ``pair`` runs across the tool's long axis. The solver then
finds the pinching fingers' joints and the palm position such that

* each pinching finger body is at ``clearance`` from the tool (signed distance, Drake),
* the two witness normals are opposite (antipodal) and orthogonal to the tool's long axis,
* the witness points on the tool lie at the grasp station ``station`` along that axis,
* no hand geometry comes closer than ``table_clearance`` to the table, and the other fingers
  stay ``clearance + 6 mm`` from the tool;
* (``level``) the two contacts at one height: the tool, once it swings about the pinch
  axis under gravity, can then hang vertical.

With ``cap_finger``, that finger's joints then put its pad ``cap_hover`` over the centre of
the cap's top of the tool as it will hang from this pinch (:func:`hanging_pose`), facing it:
the finger waits there through the pick and the swing, and comes down on the cap. With
``cap_palm_turn`` the solve also chooses a turn of the palm about the pinch axis, made once
the tool hangs (the tool keeps hanging, the hand turns about it): the cap finger is then
fitted to the tool as the turned hand sees it (:func:`turned_about`). Where a finger reaches
over the cap depends on that angle (custom_b's pad ends 0.04 mm from the top's centre with a
34 deg turn, 3.8 mm without).

With ``stations``, the whole solve runs at each of those grasp stations and keeps the one of
least total cost (the pinch's and the cap finger's): how well a hand's pinch and cap finger
fit the tool changes by millimetres of station, and not alike on every hand (custom_a's cap
finger ends 4.5 mm off the top's centre at 18 mm from the cap, 0.6 mm at 14).

The pinch is solved from :data:`PINCH_STARTS` starts (four set ones, the rest drawn with a
fixed seed), and each pinch, in order of its cost, gets its cap posture: the least total
(pinch + cap) is kept; a pinch costing more alone than the best total so far is not tried.
(From four starts orca_v2's best pinch cost 1.23, its contacts 6 mm apart in height, and the
tool turned out of it at the squeeze; custom_b's cap finger waited with its abduction at its
limit.)

A thin tool lying on a table cannot be pinched at its equator by fingertips wider than it is
tall: the table term then lifts the contacts above the equator, and the antipodal term keeps
them as opposed as that allows. The result is cached (keyed by the hand's config, the tool's
parameters and the request), so every run after the first starts at once.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass, replace

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.framework import DiagramBuilder

from hom.cache import content_key, entry_dir, write_atomic
from hom.errors import HomError
from hom.hands.config import HandConfig, Pregrasp
from hom.hands.pregrasp_scene import (
    continuation_solutions,
    continuation_solve,
    hand_geometry,
    joint_ranges,
    pregrasp_at,
)
from hom.sim.queries import min_distance, witness_pair
from hom.sim.scene import build_scene, finger_geometries

VERSION = "19"  # bump when the solver changes (cache key)
PINCH_STARTS = 16  # the pinch's least-squares starts: four set ones, the rest drawn
PINCH_DRAW = 0  # the draw's seed (the same starts on every machine)
TOUCH_CLEARANCE = 0.002  # m, the cap finger's other links to the tool once its pad is on it
TOUCH_WEIGHT = 100.0  # 1/m, its residual's weight (at 400 custom_b's best station moved to
# 14 mm, where its turns stalled after two; custom_a still fell in the load)


@dataclass(frozen=True)
class ToolPinchRequest:
    """What the pregrasp must achieve (object-frame quantities)."""

    pair: tuple[int, int] = (1, 3)
    station: float = 0.1  # m along the tool's long axis (object z) where the pinch sits
    clearance: float = 0.005  # m, pinching fingers to the tool
    # m, any hand geometry to the table: closing by ``clearance`` along normals tilted down
    # into the tool must not reach the table
    table_clearance: float = 0.003
    # weight (1/m) of the contacts' midpoint off the tool's axis and of their axial offset
    diametral: float = 0.0
    # weight (1/m) of the contacts' height difference: a level pinch axis lets the tool hang
    # vertical (a sloped one holds it off vertical by the slope: custom_a 48 deg)
    level: float = 0.0
    # The finger (0: none) whose pad waits over the cap's top: where the top will be once the
    # tool hangs about the pinch axis (:func:`hanging_pose`), ``cap_hover`` above it (m).
    cap_finger: int = 0
    cap_hover: float = 0.008
    # Candidate stations (m along object z); empty: ``station`` alone. The solve keeps the
    # candidate of least total cost (:attr:`ToolPregrasp.cost` + :attr:`ToolPregrasp.cap_cost`).
    stations: tuple[float, ...] = ()
    # rad: the cap finger's joints stay this far inside their limits (a finger that waits
    # with a joint at its limit cannot come down or across: orca_v2's finger 2, its
    # proximal flexion at 1.75 of 1.75 rad, did not move across in slide_z and landed on
    # the cap's rim)
    cap_joint_margin: float = 0.0
    # rad: at most this turn of the palm about the pinch axis once the tool hangs (the tool
    # keeps hanging, the hand turns about it), solved with the cap finger's joints: where a
    # finger reaches over the cap depends on that angle (0: no turn)
    cap_palm_turn: float = 0.0


@dataclass
class ToolPregrasp:
    pregrasp: Pregrasp
    distances: tuple[float, float]
    antipodal: float  # n1 . n2 (-1: exactly opposed)
    table_clearance: float
    other_clearance: float
    cost: float
    cap_distance: float = float("nan")  # the cap finger to the hanging tool (m)
    cap_offset: float = float("nan")  # the finger's witness point from the top's centre,
    # across the axis (m)
    cap_alignment: float = float("nan")  # its normal . -z of the hanging tool (1: straight down)
    hang_tilt: float = float("nan")  # the hanging tool's axis from vertical (rad): the pinch
    # axis's slope
    cap_cost: float = 0.0  # the cap posture's least-squares cost (0 without a cap finger)
    # the cap finger's other links (and the other fingers') to the tool once its pad is on the
    # cap (m; :data:`TOUCH_CLEARANCE` asked)
    cap_touch_clearance: float = float("nan")
    station: float = float("nan")  # the grasp station solved for (m along object z)
    # The palm's turn (rad) about the pinch axis once the tool hangs (``cap_palm_turn``), and
    # that axis (unit, finger 1's contact to the other's) and a point on it (the contacts'
    # midpoint, m), in the palm frame at the pregrasp.
    palm_turn: float = 0.0
    pinch_axis_P: tuple[float, float, float] = (1.0, 0.0, 0.0)
    pinch_centre_P: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def total_cost(self) -> float:
        return self.cost + self.cap_cost


def _finger(config: HandConfig, k: int):
    if not 1 <= k <= len(config.fingers):
        raise HomError(f"{config.path}: the tool pregrasp needs finger {k}, the hand has "
                       f"{len(config.fingers)}")
    return config.fingers[k - 1]


def solve_tool_pregrasp(config: HandConfig, obj, request: ToolPinchRequest | None = None,
                        hand_path=None) -> ToolPregrasp:
    """Solve (no cache) for a pregrasp pinching the lying tool ``obj`` with ``request.pair``;
    with ``request.stations``, at each of them, keeping the least total cost."""
    req = request or ToolPinchRequest()
    if req.stations:
        solved = []
        show = sys.stderr.isatty()
        for i, s in enumerate(req.stations):
            if show:
                sys.stderr.write(f"\r{config.name}: tool pregrasp, station {i + 1}/"
                                 f"{len(req.stations)} ({s * 1e3:.1f} mm)")
                sys.stderr.flush()
            solved.append(solve_tool_pregrasp(config, obj, replace(req, station=float(s),
                                                                   stations=()), hand_path))
        if show:
            sys.stderr.write("\n")
        return min(solved, key=lambda r: r.total_cost)
    if config.pregrasp is None:
        raise HomError(f"{config.path}: no 'pregrasp' section (the hand's orientation comes "
                       f"from it); generate one with `hom hand pregrasp {config.path}`")
    f1, f2 = (_finger(config, k) for k in req.pair)
    # The hand's world orientation from its cylinder pregrasp (the cylinder stands upright,
    # so its frame is the world's up to a translation).
    R_cyl = RotationMatrix(RollPitchYaw(config.pregrasp.palm_rpy))
    X_WO = obj.rest_pose(0.0)
    axis_W = X_WO.rotation().col(2)
    station_W = X_WO.multiply([0.0, 0.0, req.station])

    def scene(R_WP: RotationMatrix):
        builder = DiagramBuilder()
        X = RigidTransform(R_WP, station_W + np.array([0.0, 0.0, 0.15]))
        info = build_scene(builder, config, X, obj, hand_path=hand_path)
        diagram = builder.Build()
        ctx = diagram.CreateDefaultContext()
        return info, diagram, ctx

    info, diagram, ctx = scene(R_cyl)
    plant = info.plant
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    names = info.hand_joint_names
    lower, upper, healthy, q_start = joint_ranges(info, config)

    def body_W(name: str) -> np.ndarray:
        return plant.EvalBodyPoseInWorld(pctx, plant.GetBodyByName(name, info.hand)).translation()

    # Turn the hand about the vertical so the pinch axis (tip 1 -> tip 2) is across the tool.
    q = plant.GetPositions(pctx)
    q[info.hand_q_idx] = q_start
    plant.SetPositions(pctx, q)
    a = body_W(f2.body) - body_W(f1.body)
    a_h = a - axis_W * (a @ axis_W)
    a_h[2] = 0.0
    if np.linalg.norm(a_h) < 1e-6:
        raise HomError(f"{config.path}: fingers {req.pair} are not apart across the tool")
    across = np.cross([0.0, 0.0, 1.0], axis_W)
    psi = float(np.arctan2(np.cross(a_h, across)[2], a_h @ across))
    R_WP = RotationMatrix.MakeZRotation(psi).multiply(R_cyl)
    info, diagram, ctx = scene(R_WP)
    plant = info.plant
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    sg = info.scene_graph
    sgctx = sg.GetMyContextFromRoot(ctx)
    obj_ids = info.object_ids
    table_ids = plant.GetCollisionGeometriesForBody(plant.world_body())
    pos = {n: i for i, n in enumerate(names)}
    var_idx = np.array([pos[j] for j in (*f1.joints, *f2.joints)])
    ids1, ids2 = finger_geometries(info, f1.body), finger_geometries(info, f2.body)
    hand_ids, other_ids = hand_geometry(info, (f1.body, f2.body))
    other_clearance = req.clearance + 0.006
    palm_t = info.palm_q_idx  # palm x, y, z, yaw, pitch, roll about the start pose
    q_base = plant.GetPositions(pctx).copy()
    q_base[info.hand_q_idx] = q_start
    q_base[info.object_q_idx] = plant.GetPositions(pctx)[info.object_q_idx]

    n_var = len(var_idx)
    c_idx = np.zeros(0, int)  # the cap finger's joints (its z after the palm's six)
    if req.cap_finger:
        fc = _finger(config, req.cap_finger)
        c_idx = np.array([pos[j] for j in fc.joints])

    def hand_q(z):
        """The hand's joints of ``z``: the pinch's, then (after the palm's six) the cap
        finger's, the rest as they start."""
        qh = q_start.copy()
        qh[var_idx] = z[:n_var]
        if len(z) > n_var + 6:
            qh[c_idx] = z[n_var + 6:]
        return qh

    def set_z(z, X=X_WO):
        q = q_base.copy()
        q[info.hand_q_idx] = hand_q(z)
        q[palm_t] = z[n_var:n_var + 6]
        plant.SetPositions(pctx, q)
        plant.SetFreeBodyPose(pctx, info.object_body, X)
        return sg.get_query_output_port().Eval(sgctx)

    wn = [0.5]

    def residuals(z):
        query = set_z(z)
        w1, w2 = witness_pair(query, ids1, obj_ids), witness_pair(query, ids2, obj_ids)
        res = [100.0 * (w1.distance - req.clearance), 100.0 * (w2.distance - req.clearance),
               wn[0] * (w1.n_W @ w2.n_W + 1.0), wn[0] * (w1.n_W @ axis_W),
               wn[0] * (w2.n_W @ axis_W),
               10.0 * ((w1.p_W0 - station_W) @ axis_W), 10.0 * ((w2.p_W0 - station_W) @ axis_W)]
        # The contacts diametral, their midpoint on the tool's axis (a fluted handle's hull
        # normals can be opposite while the points sit ~140 deg apart; a pinch like that
        # pushes the tool sideways with about its pinching force), and at one station (a
        # pinch axis oblique to the tool does not swing it vertical).
        mid = 0.5 * (w1.p_W0 + w2.p_W0) - station_W
        res.extend(req.diametral * (mid - axis_W * (mid @ axis_W)))
        res.append(req.diametral * ((w1.p_W0 - w2.p_W0) @ axis_W))
        res.append(req.level * (w1.p_W0[2] - w2.p_W0[2]))
        res.append(100.0 * max(0.0, req.table_clearance - min_distance(query, hand_ids,
                                                                       table_ids)))
        if other_ids:
            res.append(60.0 * max(0.0, other_clearance - min_distance(query, other_ids,
                                                                      obj_ids)))
        res.extend(0.02 * (z[: len(var_idx)] - healthy[var_idx]))
        res.extend(0.05 * z[n_var + 3:n_var + 6])  # stay near the hand's usual orientation
        return np.array(res)

    # Initial palm offset: the middle of the two fingertips 25 mm above the grasp station.
    set_z(np.concatenate([q_start[var_idx], np.zeros(6)]))
    mid = 0.5 * (body_W(f1.body) + body_W(f2.body))
    p0 = np.concatenate([R_WP.inverse().multiply(station_W + np.array([0.0, 0.0, 0.025]) - mid),
                         np.zeros(3)])
    span = np.array([0.12, 0.12, 0.12, 0.6, 0.6, 0.6])
    lb = np.concatenate([lower[var_idx], p0 - span])
    ub = np.concatenate([upper[var_idx], p0 + span])
    seeds = []
    offsets = []
    for dz, curl in ((0.0, 1.0), (0.01, 1.3), (-0.01, 0.8), (0.02, 1.6)):
        seed = np.clip(q_start[var_idx] * curl, lower[var_idx], upper[var_idx])
        offsets.append(p0 + np.concatenate([R_WP.inverse().multiply([0, 0, dz]), np.zeros(3)]))
        seeds.append(np.concatenate([seed, offsets[-1]]))
    # More starts, the pinching fingers' joints drawn across their ranges (fixed draw): the
    # solves end wherever the hull's piecewise-constant normals stop them, and which of four
    # starts ends best changed with the machine's rounding (orca_v2's best pinch cost 1.23 on
    # an AMD EPYC, its contacts 6 mm apart in height).
    rng = np.random.default_rng(PINCH_DRAW)
    for i in range(PINCH_STARTS - len(seeds)):
        u = rng.uniform(0.1, 0.9, len(var_idx))
        seeds.append(np.concatenate([lower[var_idx] + u * (upper[var_idx] - lower[var_idx]),
                                     offsets[i % len(offsets)]]))
    if not req.cap_finger:
        sols = [continuation_solve(residuals, seeds, lb, ub, wn)]
    else:
        sols = sorted(continuation_solutions(residuals, seeds, lb, ub, wn),
                      key=lambda r: r.cost)
    best = None
    for sol in sols:
        # The pinch and its cap posture solved together would be one large non-smooth solve;
        # instead the cap posture is solved for the pinches in order of their cost, and the
        # least total kept: the best pinch alone moved custom_a's and wuji's cap pads 5.7 and
        # 6.1 mm off the cap's centre. The rest are not given one once a pinch alone costs
        # more than the best total so far: a cap cost is never negative. (The bound is the
        # pinch's cost before the cap finger moves; moved, that finger can change the pinch's
        # clearance term a little, so the bound is close, not exact.)
        if best is not None and sol.cost >= best[0]:
            break
        cand = _with_cap(req, obj, sol.x, float(sol.cost), set_z, residuals, ids1, ids2,
                         obj_ids, other_ids, hand_ids, table_ids, other_clearance, X_WO, info,
                         fc if req.cap_finger else None, lower, upper, c_idx)
        if best is None or cand[0] < best[0]:
            best = cand
    _, z, cost, cap, axis_pinch, centre = best
    query = set_z(z)
    w1, w2 = witness_pair(query, ids1, obj_ids), witness_pair(query, ids2, obj_ids)
    table_c = float(min_distance(query, hand_ids, table_ids))
    other_c = float(min_distance(query, other_ids, obj_ids)) if other_ids else 1.0
    pre = pregrasp_at(info, pctx, X_WO, hand_q(z))
    X_PW = plant.EvalBodyPoseInWorld(pctx, info.palm_body).inverse()
    axis_P = X_PW.rotation().multiply(axis_pinch)
    centre_P = X_PW.multiply(centre)
    return ToolPregrasp(pre, (float(w1.distance), float(w2.distance)), float(w1.n_W @ w2.n_W),
                        table_c, other_c, cost, station=float(req.station),
                        pinch_axis_P=tuple(float(v) for v in axis_P),
                        pinch_centre_P=tuple(float(v) for v in centre_P), **cap)


def _with_cap(req, obj, z, cost: float, set_z, residuals, ids1, ids2, obj_ids, other_ids,
              hand_ids, table_ids, other_clearance: float, X_WO, info, fc, lower, upper,
              c_idx):
    """The pinch ``z`` (of least-squares cost ``cost``) with its cap posture
    (:func:`_cap_posture`, where ``fc`` names the cap finger): ``(total cost, z with the cap
    finger's joints, pinch cost, cap fields of ToolPregrasp, pinch axis, pinch centre)``."""
    cap = {}
    query = set_z(z)
    p1, p2 = (witness_pair(query, ids, obj_ids).p_W0 for ids in (ids1, ids2))
    axis_pinch = (p2 - p1) / np.linalg.norm(p2 - p1)
    centre = 0.5 * (p1 + p2)
    if fc is not None:
        idsc = finger_geometries(info, fc.body)
        X_hang0 = hanging_pose(X_WO, p1, p2)
        lo_c, hi_c = inside_limits(lower[c_idx], upper[c_idx], req.cap_joint_margin)
        z, turn = _cap_posture(req, obj.length, X_hang0, axis_pinch, centre, z, set_z, idsc,
                               obj_ids, other_ids, hand_ids, table_ids, other_clearance, lo_c,
                               hi_c)
        cost = 0.5 * float(np.sum(residuals(z) ** 2))
        X_hang = turned_about(X_hang0, axis_pinch, centre, -turn)
        terms, w, off, touch = _cap_terms(req, obj.length, X_hang, z, set_z, idsc, obj_ids,
                                          other_ids)
        up = X_hang0.rotation().col(2)
        cap = dict(cap_distance=float(w.distance), cap_offset=float(np.linalg.norm(off)),
                   cap_alignment=float(-w.n_W @ X_hang.rotation().col(2)),
                   hang_tilt=float(np.arccos(np.clip(up[2], -1.0, 1.0))),
                   cap_cost=0.5 * float(np.sum(terms ** 2)) + 0.5 * (TURN_WEIGHT * turn) ** 2,
                   cap_touch_clearance=touch, palm_turn=float(turn))
    return cost + cap.get("cap_cost", 0.0), z, cost, cap, axis_pinch, centre


def _cap_terms(req, length: float, X_hang, zf, set_z, idsc, obj_ids, other_ids):
    """The cap finger's residuals at the hanging tool ``X_hang`` (the hand at ``zf``): its pad
    ``req.cap_hover`` from the tool, its witness point over the top's centre (across the
    axis), its normal down the axis, every other hand link clear of the hanging tool by
    ``cap_hover - 2 mm``, and by ``TOUCH_CLEARANCE`` of the tool raised ``cap_hover`` along
    its axis (the finger come down on the cap: custom_a's finger 2 had its middle link on
    the tool 1.1 mm before its pad got there); and its witness pair and offset (world,
    across the axis).

    The offset is the finger's witness point's, not the tool's: the tool's stops at the rim
    of the cap's flat top (~5 mm) when the finger is further out, and a least-squares solve
    then sees no gradient back toward the centre (wuji's index stayed 9.6 mm off)."""
    top = X_hang.multiply([0.0, 0.0, length])
    up = X_hang.rotation().col(2)
    query = set_z(zf, X_hang)
    w = witness_pair(query, idsc, obj_ids)
    off = w.p_W1 - top
    off = off - up * (off @ up)
    hover_clear = min_distance(query, other_ids, obj_ids)
    idsc_set = set(idsc)
    below = [g for g in other_ids if g not in idsc_set]
    X_touch = RigidTransform(X_hang.rotation(), X_hang.translation() + req.cap_hover * up)
    touch_clear = min_distance(set_z(zf, X_touch), below, obj_ids) if below else 1.0
    terms = np.array([100.0 * (w.distance - req.cap_hover), *(100.0 * off),
                      3.0 * (w.n_W @ up + 1.0),
                      100.0 * max(0.0, req.cap_hover - 0.002 - hover_clear),
                      TOUCH_WEIGHT * max(0.0, TOUCH_CLEARANCE - touch_clear)])
    return terms, w, off, float(touch_clear)


CAP_STARTS = 6  # least-squares solves of the cap posture, from the grid's best points
TURN_WEIGHT = 0.1  # 1/rad, the palm's turn about the pinch axis (none unless it helps)


def _cap_posture(req, length: float, X_hang0, axis_W, centre_W, z, set_z, idsc, obj_ids,
                 other_ids, hand_ids, table_ids, other_clearance: float, lo, hi):
    """The cap finger's joints for the pinch ``z`` (appended to it) and the palm's turn about
    the pinch axis (rad, within ``req.cap_palm_turn``): the least squares of
    :func:`_cap_terms` at the tool hanging from that pinch (``X_hang0``,
    :func:`hanging_pose`) as the turned hand sees it (turned back about the axis
    ``axis_W`` through ``centre_W``), a small cost on the turn, and at the pick every finger
    clear of the lying tool and of the table. A 5^n grid over the finger's joint box, then
    bounded least squares from its ``CAP_STARTS`` best points; with a turn allowed, the same
    again over that grid times four turns, kept only if it fits better than no turn."""
    from scipy.optimize import least_squares

    n = len(lo)

    def terms(x):
        zf = np.concatenate([z, x[:n]])
        turn = float(x[n]) if len(x) > n else 0.0
        X_hang = turned_about(X_hang0, axis_W, centre_W, -turn)
        query = set_z(zf)
        pick = [100.0 * max(0.0, other_clearance - min_distance(query, other_ids, obj_ids)),
                100.0 * max(0.0, req.table_clearance - min_distance(query, hand_ids,
                                                                     table_ids))]
        return np.concatenate([_cap_terms(req, length, X_hang, zf, set_z, idsc, obj_ids,
                                          other_ids)[0], pick, [TURN_WEIGHT * turn]])

    axes = [np.linspace(a, b, 5) for a, b in zip(lo, hi, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, n)
    costs = np.array([float(np.sum(terms(g) ** 2)) for g in grid])

    def best_of(grid, costs, lo, hi):
        sol = None
        for i in np.argsort(costs, kind="stable")[:CAP_STARTS]:
            r = least_squares(terms, grid[i], bounds=(lo, hi), diff_step=1e-4, max_nfev=200)
            if sol is None or r.cost < sol.cost:
                sol = r
        return sol

    # Without a turn first: with one, the solve keeps a turned posture only where it fits
    # better than the best unturned one (the local solves from the turned grid alone ended
    # worse than that with an AMD EPYC's rounding: custom_a 0.224 against 0.117).
    sol = best_of(grid, costs, lo, hi)
    x, turn = sol.x, 0.0
    if req.cap_palm_turn > 0:
        turns = np.linspace(-req.cap_palm_turn, req.cap_palm_turn, 5)
        grid_t = np.array([[*g, t] for g in grid for t in turns if t != 0.0])
        costs_t = np.array([float(np.sum(terms(g) ** 2)) for g in grid_t])
        sol_t = best_of(grid_t, costs_t, np.append(lo, turns[0]), np.append(hi, turns[-1]))
        if sol_t.cost < sol.cost:
            x, turn = sol_t.x[:n], float(sol_t.x[n])
    return np.concatenate([z, x]), turn


def turned_about(X: RigidTransform, axis_W: np.ndarray, point_W: np.ndarray,
                 angle: float) -> RigidTransform:
    """``X`` turned by ``angle`` (rad, right-handed) about the line through ``point_W`` along
    the unit ``axis_W`` (world)."""
    R = RotationMatrix(AngleAxis(float(angle), np.asarray(axis_W, float)))
    c = np.asarray(point_W, float)
    return RigidTransform(R, c - R.multiply(c)).multiply(X)


def inside_limits(lo: np.ndarray, hi: np.ndarray, margin: float) -> tuple[np.ndarray,
                                                                           np.ndarray]:
    """Joint bounds ``margin`` (rad) inside ``[lo, hi]``; a joint whose range is narrower than
    three margins keeps its middle third."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    m = np.minimum(margin, (hi - lo) / 3.0)
    return lo + m, hi - m


def hanging_pose(X_WO: RigidTransform, p1_W: np.ndarray, p2_W: np.ndarray) -> RigidTransform:
    """The tool's pose once it has swung about the pinch axis (the line through its contacts
    ``p1_W``, ``p2_W``, the hand still) until its long axis ``z_O`` points as far up as that
    rotation allows: the cap up, the blade down (Results D's load)."""
    a = np.asarray(p2_W, float) - np.asarray(p1_W, float)
    a /= np.linalg.norm(a)
    u = X_WO.rotation().col(2)
    v = np.cross(a, u)
    w = u - a * (a @ u)
    theta = float(np.arctan2(v[2], w[2]))  # R(a, theta) u = a(a.u) + w cos + v sin
    R = RotationMatrix(AngleAxis(theta, a))
    c = 0.5 * (np.asarray(p1_W, float) + np.asarray(p2_W, float))
    X_turn = RigidTransform(R, c - R.multiply(c))
    return X_turn.multiply(X_WO)


def cache_key(config: HandConfig, obj, req: ToolPinchRequest) -> str:
    """The key of :func:`tool_pregrasp`'s cache entry: the solver's :data:`VERSION`, the
    hand's config, the tool's parameters and geometry, the request."""
    cfg_text = config.path.read_text() if config.path and config.path.exists() else config.name
    geometry = obj.geometry_key() if hasattr(obj, "geometry_key") else ""
    return content_key(VERSION, cfg_text, json.dumps(obj.to_dict(), sort_keys=True), geometry,
                       json.dumps(asdict(req), sort_keys=True))


def tool_pregrasp(config: HandConfig, obj, request: ToolPinchRequest | None = None,
                  hand_path=None) -> ToolPregrasp:
    """:func:`solve_tool_pregrasp`, cached by the hand's config, the tool (its parameters and
    the content of its geometry, :meth:`geometry_key` where it has one) and the request."""
    req = request or ToolPinchRequest()
    path = entry_dir("tool_pregrasps", cache_key(config, obj, req)) / "pregrasp.json"
    if path.exists():
        d = json.loads(path.read_text())
        p = d["pregrasp"]
        return ToolPregrasp(**{**d, "distances": tuple(d["distances"]),
                               "pinch_axis_P": tuple(d["pinch_axis_P"]),
                               "pinch_centre_P": tuple(d["pinch_centre_P"]),
                               "pregrasp": Pregrasp(p["joints"], tuple(p["palm_xyz"]),
                                                    tuple(p["palm_rpy"]))})
    res = solve_tool_pregrasp(config, obj, req, hand_path)
    d = asdict(res)
    write_atomic(path, lambda p: p.write_text(json.dumps(d, indent=1)))
    return res


__all__ = ["ToolPinchRequest", "ToolPregrasp", "cache_key", "hanging_pose", "inside_limits",
           "solve_tool_pregrasp", "tool_pregrasp", "turned_about"]
