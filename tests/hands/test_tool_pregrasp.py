"""The pregrasp across a lying tool: pinch distances, antipodal normals, clearances, cache."""

from __future__ import annotations

import time

import numpy as np
import pytest

from hom.cache import entry_dir
from hom.errors import HomError
from hom.experiments.screwdriver import request, spec
from hom.hands.search import load_hand
from hom.hands.tool_pregrasp import (
    ToolPinchRequest,
    cache_key,
    hanging_pose,
    inside_limits,
    solve_tool_pregrasp,
    tool_pregrasp,
    turned_about,
)


def _solve(hand: str):
    cfg, sd = load_hand(hand), spec()
    return cfg, sd, solve_tool_pregrasp(cfg, sd, request(sd))


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """custom_a's pregrasp through the tests' own cache (conftest's folder; a module fixture
    is set up before the autouse one points HOM_CACHE_DIR there): solved and stored here
    unless an earlier test stored it, read back in :func:`test_cached_by_content`."""
    cfg, sd = load_hand("custom_a"), spec()
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HOM_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "hom-cache"))
        res = tool_pregrasp(cfg, sd, request(sd))
    return cfg, sd, res


def test_pinch_across_the_tool_at_clearance(solved):
    cfg, sd, res = solved
    req = request(sd)
    assert all(abs(d - req.clearance) < 0.0025 for d in res.distances), res.distances
    assert res.antipodal < -0.85  # normals within ~30 deg of opposite
    assert res.table_clearance > 0.0  # no hand geometry in the table or the rest
    assert res.other_clearance > req.clearance
    # Only the pinching fingers and the cap finger (2) moved from the config's pregrasp.
    moved = {n for n, v in res.pregrasp.joints.items()
             if abs(v - {**cfg.healthy, **cfg.pregrasp.joints}.get(n, 0.0)) > 1e-6}
    pair_joints = {j for k in (0, 1, 2) for j in cfg.fingers[k].joints}
    assert moved and moved <= pair_joints
    assert moved & set(cfg.fingers[1].joints)


def test_cap_finger_waits_over_the_hanging_tools_top(solved):
    """Finger 2's pad over where the cap's top will be, facing down onto it."""
    cfg, sd, res = solved
    req = request(sd)
    assert abs(res.cap_distance - req.cap_hover) < 0.004, res.cap_distance
    assert res.cap_offset < 0.005  # within the 5 mm cap's flat top
    assert res.cap_alignment > 0.85


def test_the_station_of_least_total_cost_is_kept(solved):
    """With candidate stations the solve keeps the one whose pinch and cap finger fit best:
    solved alone there it is the same pregrasp, and another candidate costs more."""
    from dataclasses import replace

    cfg, sd, res = solved
    req = request(sd)
    assert len(req.stations) > 1 and res.station in req.stations
    alone = solve_tool_pregrasp(cfg, sd, replace(req, station=res.station, stations=()))
    assert alone.pregrasp.joints == res.pregrasp.joints
    assert alone.total_cost == pytest.approx(res.total_cost)
    other = max(req.stations, key=lambda s: abs(s - res.station))
    worse = solve_tool_pregrasp(cfg, sd, replace(req, station=other, stations=()))
    assert worse.total_cost >= res.total_cost
    assert res.cap_cost > 0.0 and np.isfinite(res.cap_cost)


def test_the_touch_term_keeps_the_cap_fingers_other_links_off_the_tool(solved, monkeypatch):
    """Once its pad has come down on the cap, the cap finger's other links (custom_a's middle
    link) are kept further off the tool: without the term they sink 2.0 mm into it, with it
    1.2 mm (measured on an AMD EPYC; 2.6 and 0.8 on the machine before: the solve's local
    minimum moves with the rounding). The term is weighed against the pad's offset from the
    top's centre."""
    from dataclasses import replace

    import hom.hands.tool_pregrasp as TP

    cfg, sd, res = solved
    assert np.isfinite(res.cap_touch_clearance) and res.cap_touch_clearance > -0.0015
    monkeypatch.setattr(TP, "TOUCH_WEIGHT", 0.0)
    without = solve_tool_pregrasp(cfg, sd, replace(request(sd), station=res.station,
                                                   stations=()))
    assert res.cap_touch_clearance > without.cap_touch_clearance + 0.0005


def _cap_finger_in_turned_scene(cfg, sd, res, angle):
    """Finger 2's distance to the hanging tool and its witness point's offset from the top's
    centre (m), in a scene of its own: the hand at the pregrasp, turned in the world by
    ``angle`` about the pinch axis, the tool hanging from the pinch (not turned)."""
    from pydrake.math import RigidTransform, RollPitchYaw
    from pydrake.systems.framework import DiagramBuilder

    from hom.sim.queries import witness_pair
    from hom.sim.scene import build_scene, finger_geometries, set_initial_state

    X_WO = sd.rest_pose(0.0)
    X_WP = X_WO.multiply(RigidTransform(RollPitchYaw(res.pregrasp.palm_rpy),
                                        res.pregrasp.palm_xyz))
    a = X_WP.rotation().multiply(np.array(res.pinch_axis_P))
    c = X_WP.multiply(np.array(res.pinch_centre_P))
    X_hang = hanging_pose(X_WO, c - 0.005 * a, c + 0.005 * a)
    builder = DiagramBuilder()
    info = build_scene(builder, cfg, turned_about(X_WP, a, c, angle), sd)
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    set_initial_state(info, ctx, res.pregrasp.joints)
    info.plant.SetFreeBodyPose(info.plant.GetMyMutableContextFromRoot(ctx), info.object_body,
                               X_hang)
    query = info.scene_graph.get_query_output_port().Eval(
        info.scene_graph.GetMyContextFromRoot(ctx))
    w = witness_pair(query, finger_geometries(info, cfg.fingers[1].body), info.object_ids)
    up = X_hang.rotation().col(2)
    off = w.p_W1 - X_hang.multiply([0.0, 0.0, sd.length])
    return float(w.distance), float(np.linalg.norm(off - up * (off @ up)))


@pytest.fixture(scope="module")
def solved_b():
    """custom_b, whose cap finger fits better with the palm turned (34 deg, measured)."""
    return _solve("custom_b")


def test_the_palm_turn_is_the_hands_turn_about_the_pinch_axis(solved_b):
    """The pregrasp's palm turn, done in a scene of its own (the hand turned about the pinch
    axis in the world, the tool hanging), leaves the cap finger where the solve saw it (there
    the tool turned back about the axis, the hand still); the opposite turn does not."""
    cfg, sd, res = solved_b
    req = request(sd)
    assert req.cap_palm_turn > 0 and 0 < abs(res.palm_turn) <= req.cap_palm_turn + 1e-9
    d, off = _cap_finger_in_turned_scene(cfg, sd, res, res.palm_turn)
    assert d == pytest.approx(res.cap_distance, abs=5e-4)
    assert off == pytest.approx(res.cap_offset, abs=5e-4)
    d_wrong, off_wrong = _cap_finger_in_turned_scene(cfg, sd, res, -res.palm_turn)
    assert abs(d_wrong - d) + abs(off_wrong - off) > 0.002


def _turn_kept_only_if_better(cfg, sd, res):
    """Where no turn is allowed none is made; where one is, pinch and cap finger fit at least
    as well as without it, and strictly better if the solve keeps a turn (custom_a's solve
    from the turned grid alone once ended at cap cost 0.224 against 0.117 unturned)."""
    from dataclasses import replace

    still = solve_tool_pregrasp(cfg, sd, replace(request(sd), station=res.station, stations=(),
                                                 cap_palm_turn=0.0))
    assert still.palm_turn == 0.0
    # (totals: without a turn the solve may keep another of its pinches)
    assert res.total_cost <= still.total_cost + 1e-12
    if res.palm_turn != 0.0:
        assert res.total_cost < still.total_cost


def test_a_palm_turn_is_kept_only_where_it_fits_better(solved):
    _turn_kept_only_if_better(*solved)


def test_a_palm_turn_is_kept_only_where_it_fits_better_b(solved_b):
    _turn_kept_only_if_better(*solved_b)


def test_hanging_pose_turns_the_tool_up_about_the_pinch_axis():
    """A tool lying along world x, pinched across y at x = 0.1: it hangs with z_O up, the
    contacts (the axis of the turn) fixed, its origin (the blade) below them."""
    from pydrake.math import RigidTransform, RollPitchYaw

    X_WO = RigidTransform(RollPitchYaw(0.0, np.pi / 2, 0.0), [0.0, 0.0, 0.02])  # z_O = +x
    p1, p2 = np.array([0.1, -0.006, 0.02]), np.array([0.1, 0.006, 0.02])
    X = hanging_pose(X_WO, p1, p2)
    assert np.allclose(X.rotation().col(2), [0, 0, 1], atol=1e-12)
    assert np.allclose(X.translation(), [0.1, 0.0, 0.02 - 0.1], atol=1e-12)
    # A pinch axis sloped by 10 deg: z_O as far up as turning about it allows (80 deg up).
    a = np.array([0.0, np.cos(0.1745), np.sin(0.1745)])
    X = hanging_pose(X_WO, p1 - 0.006 * a, p1 + 0.006 * a)
    z = X.rotation().col(2)
    assert abs(z @ a) < 1e-12 and np.isclose(z[2], np.cos(0.1745))


def test_turned_about_a_line_keeps_the_line_and_turns_the_rest():
    """A quarter turn about the vertical line through (1, 0, 0): a pose at the origin goes to
    (1, -1, 0) with its x along world y; a pose on the line only turns."""
    from pydrake.math import RigidTransform

    X = turned_about(RigidTransform(), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]),
                     np.pi / 2)
    assert np.allclose(X.translation(), [1.0, -1.0, 0.0], atol=1e-12)
    assert np.allclose(X.rotation().col(0), [0.0, 1.0, 0.0], atol=1e-12)
    on = turned_about(RigidTransform([1.0, 0.0, 0.3]), np.array([0.0, 0.0, 1.0]),
                      np.array([1.0, 0.0, 0.0]), 0.7)
    assert np.allclose(on.translation(), [1.0, 0.0, 0.3], atol=1e-12)
    back = turned_about(X, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), -np.pi / 2)
    assert np.allclose(back.GetAsMatrix4(), np.eye(4), atol=1e-12)


def test_inside_limits_keeps_a_margin_or_the_middle_third():
    lo, hi = inside_limits(np.array([-0.4, 0.0]), np.array([1.8, 0.3]), 0.2)
    assert np.allclose(lo, [-0.2, 0.1]) and np.allclose(hi, [1.6, 0.2])
    lo0, hi0 = inside_limits(np.array([-0.4]), np.array([1.8]), 0.0)
    assert np.allclose(lo0, [-0.4]) and np.allclose(hi0, [1.8])


def test_cached_by_content(solved):
    """The fixture's call solved and stored the entry; the same request reads it back at
    once, the same pregrasp."""
    cfg, sd, res = solved
    path = entry_dir("tool_pregrasps", cache_key(cfg, sd, request(sd))) / "pregrasp.json"
    assert path.exists()  # (HOM_CACHE_DIR: the same folder as the fixture's)
    t0 = time.perf_counter()
    again = tool_pregrasp(cfg, sd, request(sd))
    assert time.perf_counter() - t0 < 0.5
    assert again.pregrasp.joints == res.pregrasp.joints
    assert np.allclose(again.pregrasp.palm_xyz, res.pregrasp.palm_xyz)
    assert again.total_cost == pytest.approx(res.total_cost)
    # (that it is the pregrasp a solve without the cache finds:
    # test_the_station_of_least_total_cost_is_kept)



def test_the_cache_key_follows_the_tools_geometry_not_only_its_parameters():
    """A change in how the tool's mesh is built (same parameters) must not reuse a pregrasp
    solved against the old mesh."""
    cfg, sd = load_hand("custom_a"), spec()
    req = request(sd)

    class Rebuilt:  # the same parameters, another mesh
        def __init__(self, tool):
            self.tool = tool

        def to_dict(self):
            return self.tool.to_dict()

        def geometry_key(self):
            return self.tool.geometry_key() + "-rebuilt"

    assert cache_key(cfg, sd, req) == cache_key(cfg, spec(), req)
    assert cache_key(cfg, Rebuilt(sd), req) != cache_key(cfg, sd, req)
    assert sd.geometry_key() == spec().geometry_key()


def test_missing_finger_is_a_clear_error():
    cfg = load_hand("custom_a")
    with pytest.raises(HomError, match="finger 5"):
        solve_tool_pregrasp(cfg, spec(), ToolPinchRequest(pair=(1, 5)))


def test_the_pinch_of_least_total_cost_is_kept(solved_b, monkeypatch):
    """The pinch's starts each end in a pinch; the solve gives them a cap posture in order of
    their cost and keeps the least total (pinch + cap). It is never worse than the best
    pinch alone with its cap posture, and every pinch left without one costs, alone, at
    least that total (the bound the solve stops at)."""
    from dataclasses import replace

    import hom.hands.tool_pregrasp as tp_mod

    cfg, sd, res = solved_b
    solutions, tried = [], []
    real_solutions, real_with_cap = tp_mod.continuation_solutions, tp_mod._with_cap

    def record_solutions(*a, **k):
        out = real_solutions(*a, **k)
        solutions.extend(out)
        return out

    def record_cap(req, obj, z, cost, *a):
        out = real_with_cap(req, obj, z, cost, *a)
        tried.append((cost, out[0]))
        return out

    monkeypatch.setattr(tp_mod, "continuation_solutions", record_solutions)
    monkeypatch.setattr(tp_mod, "_with_cap", record_cap)
    got = solve_tool_pregrasp(cfg, sd, replace(request(sd), station=res.station, stations=()))
    assert len(solutions) == tp_mod.PINCH_STARTS
    costs = sorted(s.cost for s in solutions)
    assert [c for c, _ in tried] == pytest.approx(costs[:len(tried)])  # in order of cost
    assert got.total_cost == pytest.approx(min(t for _, t in tried))
    assert got.total_cost <= tried[0][1] + 1e-12  # the best pinch alone, with its cap
    assert all(c >= got.total_cost for c in costs[len(tried):])
    assert got.pregrasp.joints == res.pregrasp.joints
