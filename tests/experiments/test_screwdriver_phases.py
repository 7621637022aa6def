"""Experiment 4's steers without a simulation: the palm sets the tool upright across the
pinch axis; the wield's turn and retract."""

from __future__ import annotations

import numpy as np
import pytest

from hom.commands import Observation
from hom.spatial import exp_so3, rotation_from_rpy


def _obs(x_M: np.ndarray, R_WP: np.ndarray, R_WO: np.ndarray) -> Observation:
    X_WP = np.eye(4)
    X_WP[:3, :3] = R_WP
    X_WO = np.eye(4)
    X_WO[:3, :3] = R_WO
    extra = {f"pinch_axis_{c}": float(v) for c, v in zip("xyz", x_M, strict=True)}
    return Observation(t=0.0, t_phase=0.0, distances={}, in_contact={}, object_height=0.1,
                       extra=extra, object_pose=X_WO, palm_pose=X_WP)


def _hanging(x_M: np.ndarray, across: float, about: float) -> np.ndarray:
    """A tool orientation whose z is tilted ``about`` x_M and ``across`` it (about h)."""
    h = np.cross([0.0, 0.0, 1.0], x_M)
    h /= np.linalg.norm(h)
    return exp_so3(h * across) @ exp_so3(x_M * about)


@pytest.mark.parametrize(("slope_deg", "across_deg"), [(10.0, 13.0), (-16.6, -5.0),
                                                         (3.0, 30.0), (0.0, -2.0)])
def test_the_palm_turn_sets_the_tool_upright_across_the_pinch(slope_deg, across_deg):
    """Turning the palm (and the pinch and the tool with it) by the commanded body twist for a
    short time reduces the tool's tilt about the horizontal normal to the pinch axis at twice
    that tilt per second (capped at 40 deg/s), and barely moves its tilt about the axis."""
    from hom.experiments.screwdriver import tilt_across_pinch, upright_palm_twist
    from hom.subassembly import tilt_about

    R_WP = rotation_from_rpy(np.array([0.3, -1.1, 2.0]))
    s = np.deg2rad(slope_deg)
    x_M = np.array([np.cos(s) * np.cos(0.7), np.cos(s) * np.sin(0.7), np.sin(s)])
    a = np.deg2rad(across_deg)
    R_WO = _hanging(x_M, a, 0.05)
    o = _obs(x_M, R_WP, R_WO)
    assert tilt_across_pinch(o)[0] == pytest.approx(a, abs=1e-3)  # (about x_M: 0.05 rad)
    a = tilt_across_pinch(o)[0]
    V = upright_palm_twist(o)
    assert np.allclose(V[3:], 0.0)
    dt = 1e-4
    dR = R_WP @ exp_so3(V[:3] * dt) @ R_WP.T  # body twist: the palm, M and the tool turn
    o_new = _obs(dR @ x_M, dR @ R_WP, dR @ R_WO)
    rate = (tilt_across_pinch(o_new)[0] - a) / dt
    assert rate == pytest.approx(-np.clip(2.0 * a, -np.deg2rad(40.0), np.deg2rad(40.0)),
                                 rel=1e-3, abs=1e-9)
    about0 = tilt_about(x_M, R_WO[:, 2])
    about1 = tilt_about(dR @ x_M, (dR @ R_WO)[:, 2])
    assert abs(about1 - about0) < 0.05 * abs(rate) * dt + 1e-12  # (a small coupling)


@pytest.mark.parametrize(("tilt_deg", "speed"), [(8.0, -0.03), (30.0, 0.0), (0.5, -0.005)])
def test_the_gripping_palm_sets_the_tool_upright_while_it_descends(tilt_deg, speed):
    """Gripped, the tool turns with the palm: the commanded palm body twist, applied for a
    short time, reduces the tool's tilt at twice the tilt per second (capped at 40 deg/s) and
    moves the palm's origin straight down at ``speed``."""
    from hom.experiments.screwdriver import held_upright_twist, tilt

    R_WP = rotation_from_rpy(np.array([0.3, -1.1, 2.0]))
    R_WO = exp_so3(np.array([np.cos(0.4), np.sin(0.4), 0.0]) * np.deg2rad(tilt_deg))
    o = _obs(np.array([1.0, 0.0, 0.0]), R_WP, R_WO)
    V = held_upright_twist(o, speed)
    dt = 1e-4
    dR = R_WP @ exp_so3(V[:3] * dt) @ R_WP.T
    rate = (tilt(_obs(np.array([1.0, 0.0, 0.0]), dR @ R_WP, dR @ R_WO)) - tilt(o)) / dt
    a = np.deg2rad(tilt_deg)
    assert rate == pytest.approx(-min(2.0 * a, np.deg2rad(40.0)), rel=1e-3)
    assert R_WP @ V[3:] == pytest.approx([0.0, 0.0, speed], abs=1e-12)


def test_no_pinch_axis_no_turn():
    o = _obs(np.array([1.0, 0.0, 0.0]), np.eye(3), np.eye(3))
    from hom.experiments.screwdriver import upright_palm_twist

    o.extra.clear()
    assert np.allclose(upright_palm_twist(o), 0.0)
    assert np.allclose(upright_palm_twist(_obs(np.array([0.0, 0.0, 1.0]), np.eye(3),
                                               np.eye(3))), 0.0)


# ---------------------------------------------------------------------- the wield's steers
def _tool_obs(R_WO=None, tip=0.0, extra=None) -> Observation:
    X = np.eye(4)
    X[:3, :3] = np.eye(3) if R_WO is None else R_WO
    X[2, 3] = tip
    return Observation(t=0.0, t_phase=0.5, distances={1: 0.005, 2: 0.006, 3: 0.005},
                       in_contact={}, object_height=tip, extra=dict(extra or {}),
                       object_pose=X, palm_pose=np.eye(4))


def test_the_upright_tool_turns_about_its_axis_only():
    from hom.experiments.screwdriver import TURN_RATE, turn_twist

    V = turn_twist(_tool_obs(), TURN_RATE)
    assert np.allclose(V, [0, 0, TURN_RATE, 0, 0, 0])


@pytest.mark.parametrize("tilt_deg", [2.0, 15.0])
def test_the_turn_brings_a_tilted_tool_back_up_and_down_to_the_table(tilt_deg):
    """The turn's body twist keeps the axial rate, turns z_O toward the vertical (capped) and
    moves the blade's end down toward the table."""
    from hom.experiments.screwdriver import (
        TIP_MAX,
        TURN_RATE,
        UPRIGHT_GAIN,
        UPRIGHT_MAX,
        turn_twist,
    )

    R = exp_so3(np.array([np.deg2rad(tilt_deg), 0.0, 0.0]))
    V = turn_twist(_tool_obs(R, tip=0.01), TURN_RATE)
    w_W = R @ V[:3]
    assert w_W @ R[:, 2] == pytest.approx(TURN_RATE)
    z_dot = np.cross(w_W, R[:, 2])
    assert z_dot[2] > 0.0  # z_O's vertical part grows: the tilt decreases
    corr = np.linalg.norm(w_W - TURN_RATE * R[:, 2])
    assert corr == pytest.approx(min(UPRIGHT_GAIN * np.sin(np.deg2rad(tilt_deg)), UPRIGHT_MAX))
    v_W = R @ V[3:]
    assert np.allclose(v_W, [0.0, 0.0, -TIP_MAX])


def test_retract_targets_are_opposite_and_split_the_correction():
    """Back to where the turn started, each finger moved by half of what those places lack
    of being opposite (the least travel for each)."""
    from hom.experiments.screwdriver import retract_targets

    tg = retract_targets(-np.deg2rad(80.0), np.deg2rad(130.0))  # 150 deg apart
    assert (tg[3] - tg[1]) % (2 * np.pi) == pytest.approx(np.pi)
    assert tg[1] == pytest.approx(-np.deg2rad(65.0))
    assert tg[3] == pytest.approx(np.deg2rad(115.0))
    tg = retract_targets(0.3, 0.3 + np.pi)  # already opposite: stay
    assert tg[1] == pytest.approx(0.3) and tg[3] == pytest.approx(0.3 + np.pi - 2 * np.pi)
    tg = retract_targets(3.0, 0.0)  # wraps to (-pi, pi]
    assert -np.pi <= tg[1] <= np.pi and -np.pi <= tg[3] <= np.pi


def test_retract_targets_back_off_against_the_turns_sense():
    """With ``back`` both places move that far against the turns' sense, still opposite."""
    from hom.experiments.screwdriver import TURN_RATE, retract_targets

    a, b = -np.deg2rad(80.0), np.deg2rad(130.0)
    tg0, tg = retract_targets(a, b), retract_targets(a, b, np.deg2rad(15.0))
    shift = -np.sign(TURN_RATE) * np.deg2rad(15.0)
    for k in (1, 3):
        assert np.angle(np.exp(1j * (tg[k] - tg0[k]))) == pytest.approx(shift)
    assert (tg[3] - tg[1]) % (2 * np.pi) == pytest.approx(np.pi)


@pytest.mark.parametrize("tip", [0.0, 0.002, 0.05])
def test_the_seat_sets_a_lifted_tool_back_down_on_the_table(tip):
    """After the pinch closes again the palm moves the tool down at TIP_GAIN times the tip's
    height, at most DESCEND_SPEED, and not at all once the tip is on the table."""
    from hom.commands import Command, Phase
    from hom.experiments.screwdriver import DESCEND_SPEED, TIP_GAIN, seat_steer

    cmd = seat_steer(_tool_obs(tip=tip), Phase("seat_1", Command()))
    v_W = cmd.palm_twist[3:]  # the palm frame is the world's here
    assert v_W[2] == pytest.approx(-min(TIP_GAIN * tip, DESCEND_SPEED))
    assert np.allclose(cmd.palm_twist[:3], 0.0)  # upright already: no turn


def test_the_retract_steer_slides_each_finger_the_shorter_way_to_its_target():
    from hom.commands import Command, Phase
    from hom.experiments.screwdriver import PUSHER, at_targets, retract_to_steer
    from hom.gcf import SLIDE

    memo: dict = {}
    home = {1: -np.deg2rad(30.0), 3: np.pi - np.deg2rad(30.0)}  # opposite already
    steer = retract_to_steer(memo, home=home)
    extra = {"azimuth_1": 0.0, "azimuth_3": np.pi - 0.2,
             "circ_y_1": 1.0, "circ_z_1": 0.0, "circ_y_3": 0.0, "circ_z_3": 1.0}
    o = _tool_obs(extra=extra)
    o.t_phase = 0.0
    cmd = steer(o, Phase("retract", Command()))
    assert memo["targets"][1] == pytest.approx(home[1])
    # both go clockwise (negative circ) back to where they started the turn
    assert cmd.fingers[1].v_ref[SLIDE[0]] < 0.0
    assert cmd.fingers[3].v_ref[SLIDE[1]] < 0.0
    assert cmd.fingers[PUSHER].mode == "pusher"
    assert not at_targets(memo)(o)
    o.extra.update(azimuth_1=home[1], azimuth_3=home[3] + 0.01)
    assert at_targets(memo)(o)
    # Without a home (the first regrasp), the places where they let go, made opposite.
    memo.clear()
    retract_to_steer(memo)(o, Phase("retract", Command()))
    assert (memo["targets"][3] - memo["targets"][1]) % (2 * np.pi) == pytest.approx(np.pi)


def test_the_cap_approach_centres_finger_2_before_it_comes_down():
    """Finger 2 moves across toward the tool's axis at CENTRE_GAIN times its offset (capped at
    the 20 mm/s step) and along its normal fast only near the axis."""
    from hom.commands import Command, Phase
    from hom.experiments.common import LINEAR_STEP
    from hom.experiments.screwdriver import (
        CENTRE_FULL,
        CENTRE_GAIN,
        CENTRE_SLOW,
        CENTRE_STOP,
        PUSHER,
        cap_approach_steer,
    )
    from hom.gcf import SEP, SLIDE

    def v(off_y: float, off_z: float, off_x: float = 0.0) -> np.ndarray:
        d = float(np.linalg.norm([off_x, off_y, off_z]))
        o = _tool_obs(extra={f"axis_offset_x_{PUSHER}": off_x, f"axis_offset_y_{PUSHER}": off_y,
                             f"axis_offset_z_{PUSHER}": off_z, f"axis_distance_{PUSHER}": d})
        fc = cap_approach_steer(o, Phase("approach_2", Command())).fingers[PUSHER]
        assert fc.mode == "free"
        return fc.v_ref

    far = v(0.0024, -0.0032)  # 4 mm off: across, and closer only slowly
    assert far[SEP] == pytest.approx(CENTRE_SLOW * LINEAR_STEP)
    assert far[SLIDE[0]] == pytest.approx(CENTRE_GAIN * 0.0024)
    assert far[SLIDE[1]] == pytest.approx(CENTRE_GAIN * -0.0032)
    near = v(0.001, 0.0)  # within CENTRE_FULL: down at full speed
    assert near[SEP] == pytest.approx(LINEAR_STEP)
    assert near[SLIDE[0]] == pytest.approx(CENTRE_GAIN * 0.001)
    mid = 0.5 * (CENTRE_FULL + CENTRE_STOP)
    assert v(mid, 0.0)[SEP] == pytest.approx(0.5 * LINEAR_STEP)
    big = v(0.05, 0.0)  # the step caps the sideways speed
    assert np.hypot(big[SLIDE[0]], big[SLIDE[1]]) == pytest.approx(LINEAR_STEP)
    assert np.allclose(v(0.0, 0.0)[:3], 0.0)  # no turning: v_ref's angular part is zero
    assert v(0.0, 0.0)[SEP] == pytest.approx(LINEAR_STEP)


def test_antipodal_error():
    from hom.experiments.screwdriver import antipodal_error

    o = _tool_obs(extra={"azimuth_1": 0.2, "azimuth_3": 0.2 + np.pi})
    assert antipodal_error(o) == pytest.approx(0.0, abs=1e-12)
    o.extra["azimuth_3"] = 0.2 + np.deg2rad(120.0)
    assert antipodal_error(o) == pytest.approx(-np.deg2rad(60.0))
    assert antipodal_error(_tool_obs()) is None


def test_settle_survives_the_command_round_trip():
    from hom.commands import FingerCommand

    fc = FingerCommand("pinch", force=0.01, settle=True)
    assert FingerCommand.from_dict(fc.to_dict()).settle
    assert "settle" not in FingerCommand("pinch").to_dict()  # old recordings unchanged


# ---------------------------------------------------------------------- the load's swing
def test_the_pinch_loosens_from_the_grip_to_the_loosest_depth():
    from hom.experiments.screwdriver import (
        GRIP_DEPTH,
        LOOSE_DEPTH,
        LOOSEN_S,
        LOOSEST_DEPTH,
        SWING_DEPTH,
        loosen_depth,
    )

    for k, depth in enumerate((GRIP_DEPTH, LOOSE_DEPTH, SWING_DEPTH, LOOSEST_DEPTH)):
        assert loosen_depth(k * LOOSEN_S) == pytest.approx(depth)
    assert loosen_depth(0.5 * LOOSEN_S) == pytest.approx(0.5 * (GRIP_DEPTH + LOOSE_DEPTH))
    assert loosen_depth(9 * LOOSEN_S) == pytest.approx(LOOSEST_DEPTH)
    ts = np.linspace(0.0, 4 * LOOSEN_S, 81)
    assert np.all(np.diff([loosen_depth(t) for t in ts]) <= 1e-15)  # never tightens


def test_the_swing_steer_commands_the_loosening_pinch():
    from hom.experiments.pin_pusher import Steered
    from hom.experiments.screwdriver import LOOSEN_S, PAIR, loosen_depth, loosen_steer

    ph = Steered("swing", None, 3 * LOOSEN_S + 1.0, steer=loosen_steer)
    for t in (0.0, 0.7 * LOOSEN_S, 2.5 * LOOSEN_S):
        o = _tool_obs()
        o.t_phase = t
        ph.done(o)
        for k in PAIR:
            fc = ph.command.fingers[k]
            assert fc.mode == "pinch" and fc.force == pytest.approx(loosen_depth(t))
            assert "spin" in fc.zero_weights  # a revolute joint about the pinch axis


def test_the_phase_summary_gives_each_phase_its_ends():
    """One entry per phase in the order they ran, with the tool's tilt and tip height and the
    fingers' contact and distance where the phase ended."""
    from types import SimpleNamespace

    from hom.experiments.screwdriver import phase_summary

    def step(t, phase, tilt_deg, tip, contact, dist):
        X = np.eye(4)
        X[:3, :3] = exp_so3(np.array([1.0, 0.0, 0.0]) * np.deg2rad(tilt_deg))
        X[2, 3] = tip
        return SimpleNamespace(t=t, phase=phase, object_pose=X, contact=contact,
                               distance=dist)

    log = [step(0.0, "press", 1.0, 0.001, {1: True, 3: True}, {1: -0.001, 3: -0.002}),
           step(0.5, "press", 2.0, 0.0, {1: True, 3: True}, {1: -0.001, 3: -0.002}),
           step(1.0, "release_0", 3.0, 0.0, {1: True}, {1: 0.0, 3: 0.02}),
           step(1.5, "release_0", 9.0, 0.0005, {}, {1: 0.004, 3: 0.021})]
    out = phase_summary(log)
    assert [p["phase"] for p in out] == ["press", "release_0"]
    assert out[0]["t"] == [0.0, 0.5] and out[1]["t"] == [1.0, 1.5]
    assert out[0]["tilt_deg"] == pytest.approx([1.0, 2.0])
    assert out[1]["tilt_deg"] == pytest.approx([3.0, 9.0])
    assert out[0]["tip_mm"] == pytest.approx([1.0, 0.0])
    assert out[1]["contact"] == {"1": False, "3": False, "2": False}
    assert out[0]["contact"]["1"] and out[0]["contact"]["3"]
    assert out[1]["distance_mm"] == {"1": 4.0, "3": 21.0}
    assert phase_summary([]) == []


# ---------------------------------------------------------------------- after a turn
def _palm_tool_obs(X_WP: np.ndarray, X_WO: np.ndarray, marks: float = 0.0) -> Observation:
    return Observation(t=0.0, t_phase=0.1, distances={1: 0.005, 2: 0.0, 3: 0.005},
                       in_contact={1: False, 2: True, 3: False}, object_height=0.0,
                       extra={"mark_error_1": marks, "mark_error_3": marks},
                       object_pose=X_WO, palm_pose=X_WP)


@pytest.mark.parametrize("tilt_deg", [6.6, 0.5, 30.0])
def test_the_palm_sets_the_gripped_tool_upright_about_its_tip(tilt_deg):
    """The palm, the gripped tool with it, turned by the commanded body twist for a short
    time: the tool's tilt falls at twice itself (capped at 40 deg/s) and its tip (the body
    origin, on the table) does not move (finite step)."""
    from hom.experiments.screwdriver import tilt, upright_about_tip_twist
    from hom.spatial import exp_twist, inv_T

    X_WP = np.eye(4)
    X_WP[:3, :3] = rotation_from_rpy(np.array([0.3, -1.1, 2.0]))
    X_WP[:3, 3] = [0.02, -0.01, 0.14]
    X_WO = np.eye(4)
    X_WO[:3, :3] = exp_so3(np.array([np.cos(0.4), np.sin(0.4), 0.0]) * np.deg2rad(tilt_deg))
    X_WO[:3, 3] = [0.01, 0.0, 0.0]
    o = _palm_tool_obs(X_WP, X_WO)
    V = upright_about_tip_twist(o)
    h = 1e-5
    X_WP_h = X_WP @ exp_twist(V * h)
    X_WO_h = X_WP_h @ inv_T(X_WP) @ X_WO  # gripped: the tool keeps its pose in the palm
    rate = (tilt(_palm_tool_obs(X_WP_h, X_WO_h)) - tilt(o)) / h
    assert rate == pytest.approx(-min(2.0 * np.deg2rad(tilt_deg), np.deg2rad(40.0)), rel=1e-3)
    assert np.linalg.norm(X_WO_h[:3, 3] - X_WO[:3, 3]) / h < 1e-6


def test_each_turn_marks_the_pinch_and_its_retract_goes_back_there():
    from hom.experiments import screwdriver as sd

    phases = sd.wield_cycle("1", last=False) + sd.wield_cycle("2", last=False)
    turns = [p for p in phases if p.name.startswith("turn_")]
    retracts = [p for p in phases if p.name.startswith("retract_")]
    assert [p.name for p in turns] == ["turn_1", "turn_2"]
    assert [p.name for p in retracts] == ["retract_1", "retract_2"]
    for p in turns:
        assert all(p.command.fingers[k].mark for k in sd.PAIR)
    for p in retracts:
        assert all(p.command.fingers[k].to_mark for k in sd.PAIR)


def test_finger_2_goes_with_the_freed_tool_in_every_release():
    from hom.experiments import screwdriver as sd

    releases = [p for p in sd.regrasp_phases("0", to_mark=False) + sd.wield_cycle("1", False)
                if p.name.startswith("release_")]
    assert [p.name for p in releases] == ["release_0", "release_1"]
    for p in releases:
        f2 = p.command.fingers[sd.PUSHER]
        assert f2 is sd.FOLLOW and f2.mode == "free" and f2.force > 0.0
        assert all(p.command.fingers[k] is sd.LET_GO for k in sd.PAIR)


def test_the_run_stops_once_the_tool_has_fallen_but_not_while_it_lies_in_the_pick():
    from hom.experiments import screwdriver as sd
    from hom.hands.search import load_hand
    from hom.objects.screwdriver import ScrewdriverSpec

    tl = sd.timeline(load_hand("custom_a"), ScrewdriverSpec(), np.eye(3))
    lying = np.eye(4)
    lying[:3, :3] = rotation_from_rpy((np.pi / 2, 0.0, 0.0))  # as it lies on the rest, lifted

    def obs(tp, X=lying):
        return Observation(t=0.0, t_phase=tp, distances={1: 0.0, 2: 0.05, 3: 0.0},
                           in_contact={1: True, 2: False, 3: True}, object_height=0.05,
                           object_pose=X, palm_pose=np.eye(4))

    t, seen = 0.0, []
    while not tl.finished and t < 60.0:  # lying in the timed pick phases is no fall
        t += 0.05
        tl.update(obs, t)
        seen.append(tl.phase.name)
    assert tl.aborted is not None and tl.aborted[1] == "approach_2"
    assert seen[-1] == "approach_2" and "swing" in seen and seen.count("approach_2") == 1
    upright = np.eye(4)
    tl2 = sd.timeline(load_hand("custom_a"), ScrewdriverSpec(), np.eye(3))
    for i in range(400):  # upright, the run goes on through the approach
        X = upright if i > 200 else lying
        tl2.update(lambda tp, X=X: obs(tp, X), 0.05 * (i + 1))
    names = [p.name for p in tl2.phases]
    assert tl2.aborted is None and tl2.index > names.index("approach_2")


def test_the_palm_turn_twist_turns_the_hand_about_the_pinch_axis():
    """The palm body twist of a turn about the pinch axis: the point of the axis stays still
    (its velocity in the palm, v + w x c, is zero), the hand turns at the rate about it, and
    integrated for a quarter turn it takes the palm where a rotation about that line does."""
    from hom.experiments.screwdriver import palm_turn_twist

    a = np.array([0.0, 0.6, 0.8])
    c = np.array([0.02, -0.01, 0.09])
    V = palm_turn_twist(a, c, 0.35)
    assert np.allclose(V[:3], 0.35 * a)
    assert np.allclose(V[3:] + np.cross(V[:3], c), 0.0, atol=1e-15)
    # Integrate the body twist (palm pose in the world starts at identity) over pi/2 / 0.35 s.
    R, p = np.eye(3), np.zeros(3)
    n = 4000
    dt = (np.pi / 2) / 0.35 / n
    for _ in range(n):
        p = p + R @ V[3:] * dt
        R = R @ exp_so3(V[:3] * dt)
    Ra = exp_so3(a * np.pi / 2)
    assert np.allclose(R, Ra, atol=1e-9)
    assert np.allclose(p, c - Ra @ c, atol=2e-5)


def test_an_oblique_pinch_holds_the_tool_firmer_in_the_palm_turn():
    """The palm turn's pinch is the loosest unless the pregrasp predicts the tool to hang
    from it more than OBLIQUE_HANG_DEG from vertical; the timeline's palm_turn uses it."""
    from hom.experiments import screwdriver as sd
    from hom.hands.search import load_hand
    from hom.objects.screwdriver import ScrewdriverSpec

    assert sd.palm_turn_depth(np.deg2rad(28.0)) == sd.SWING_DEPTH
    assert sd.palm_turn_depth(np.deg2rad(7.7)) == sd.LOOSEST_DEPTH
    assert sd.palm_turn_depth(np.deg2rad(sd.OBLIQUE_HANG_DEG)) == sd.LOOSEST_DEPTH
    assert sd.palm_turn_depth(float("nan")) == sd.LOOSEST_DEPTH
    assert sd.SWING_DEPTH > sd.LOOSEST_DEPTH
    turn = (0.4, (1.0, 0.0, 0.0), (0.0, 0.0, 0.1))
    for hang, depth in ((np.deg2rad(28.0), sd.SWING_DEPTH), (np.deg2rad(4.5), sd.LOOSEST_DEPTH)):
        tl = sd.timeline(load_hand("custom_a"), ScrewdriverSpec(), np.eye(3), palm_turn=turn,
                         hang_tilt=hang)
        ph = next(p for p in tl.phases if p.name == "palm_turn")
        assert all(ph.command.fingers[k].force == depth for k in sd.PAIR)


def _turn_obs(tp: float, angle: float, apart_deg: float = 0.0,
              start_apart_deg: float = 0.0, extra: dict | None = None) -> Observation:
    """Fingers 1 and 3 ``start_apart_deg`` from opposite at the turn's start, then
    ``apart_deg``."""
    X = np.eye(4)
    X[:3, :3] = exp_so3(np.array([0.0, 0.0, angle]))
    a1 = 0.3
    apart = start_apart_deg if tp <= 1e-9 else apart_deg
    extra = {"azimuth_1": a1, "azimuth_3": a1 + np.pi + np.deg2rad(apart), **(extra or {})}
    return Observation(t=tp, t_phase=tp, distances={1: -0.001, 2: -0.001, 3: -0.001},
                       in_contact={1: True, 2: True, 3: True}, object_height=0.0,
                       extra=extra, object_pose=X, palm_pose=np.eye(4))


@pytest.mark.parametrize(("rate_frac", "start", "apart_deg", "ended", "t_end"), [
    (1.0, 0.0, 0.0, "turned", None),  # TURN_DEG at the reference rate
    (0.1, 0.0, 0.0, "stalled", 0.6),  # a tenth of the rate: stalled once 2 STALL_S have passed
    (1.0, 0.0, 50.0, "apart", 0.1),  # fingers 1 and 3 50 deg from opposite: ends after 0.1 s
    (1.0, 40.0, 48.0, "turned", None),  # started 40 deg apart: 48 is within APART_BEYOND_DEG
    (1.0, 40.0, 51.0, "apart", 0.1),  # ... and 51 beyond it
])
def test_a_turn_reports_why_it_ended(rate_frac, start, apart_deg, ended, t_end):
    from hom.experiments import screwdriver as sd

    assert sd.APART_DEG < 40.0 + sd.APART_BEYOND_DEG < 51.0
    turn = sd.wield_cycle("1", last=False)[0]
    assert turn.name == "turn_1"
    dt, t = 0.002, 0.0
    while not turn.done(_turn_obs(t, rate_frac * sd.TURN_RATE * t, apart_deg, start)):
        t += dt
        assert t < turn.duration
    assert turn.memo["ended"] == ended
    if t_end is None:
        t_end = np.deg2rad(sd.TURN_DEG) / sd.TURN_RATE
    assert t == pytest.approx(t_end, abs=2 * dt)


def test_joints_at_limits_names_each_joint_near_its_range_end():
    from hom.experiments.screwdriver import joints_at_limits, turn_summary

    limits = {"a": (0, -0.5, 0.5), "b": (1, 0.0, 1.6), "c": (2, -1.0, 1.0)}
    q = np.array([0.49, 0.01, 0.3])
    assert joints_at_limits(q, limits) == ["a=0.49 (upper)", "b=0.01 (lower)"]
    assert joints_at_limits(q, limits, near=0.005) == []

    class Row:
        def __init__(self, phase, q):
            self.phase, self.q = phase, np.asarray(q, float)

    class Ph:
        def __init__(self, name, ended):
            self.name, self.memo = name, {"ended": ended}

    class Tl:
        phases = [Ph("turn_1", "stalled"), Ph("turn_2", "turned")]

    log = [Row("press", q), Row("turn_1", [0.0, 0.8, 0.0]), Row("turn_1", q),
           Row("upright_1", q), Row("turn_2", [0.0, 1.6, 0.0]), Row("turn_2", [0.0, 0.8, 0.0])]
    s = turn_summary(log, Tl(), limits)
    assert s == {"turn_1": {"ended": "stalled", "at_limit_start": [],
                            "at_limit_end": ["a=0.49 (upper)", "b=0.01 (lower)"]},
                 "turn_2": {"ended": "turned", "at_limit_start": ["b=1.60 (upper)"],
                            "at_limit_end": []}}


def test_an_oblique_pinch_turns_softer_and_regrasps_further_back():
    """wield_style: the default turn pinch and first regrasp, or OBLIQUE_* for a pinch the
    tool hangs from more than OBLIQUE_HANG_DEG; the timeline's turns, eases, tightens and
    seats pinch at its depth."""
    from hom.experiments import screwdriver as sd
    from hom.hands.search import load_hand
    from hom.objects.screwdriver import ScrewdriverSpec

    assert sd.wield_style(np.deg2rad(28.0)) == sd.WieldStyle(
        sd.OBLIQUE_TURN_DEPTH, np.deg2rad(sd.OBLIQUE_REGRASP_BACK_DEG))
    for hang in (np.deg2rad(7.7), np.deg2rad(sd.OBLIQUE_HANG_DEG), float("nan")):
        assert sd.wield_style(hang) == sd.WieldStyle(sd.TURN_DEPTH,
                                                     np.deg2rad(sd.REGRASP_BACK_DEG))
    assert sd.OBLIQUE_TURN_DEPTH < sd.TURN_DEPTH
    assert sd.OBLIQUE_REGRASP_BACK_DEG > sd.REGRASP_BACK_DEG
    for hang, depth in ((np.deg2rad(28.0), sd.OBLIQUE_TURN_DEPTH),
                        (np.deg2rad(4.5), sd.TURN_DEPTH)):
        tl = sd.timeline(load_hand("custom_a"), ScrewdriverSpec(), np.eye(3), hang_tilt=hang)
        gripped = [p for p in tl.phases
                   if p.name.split("_")[0] in ("turn", "tighten", "ease")]
        assert len(gripped) == 3 * sd.CYCLES
        for p in gripped:
            assert all(p.command.fingers[k].force == depth for k in sd.PAIR), p.name
        seat = next(p for p in tl.phases if p.name == "seat_1")
        cmd = seat.steer(_turn_obs(0.0, 0.0), seat)
        assert all(cmd.fingers[k].force == depth for k in sd.PAIR)


def test_finger_2_marks_the_first_turn_and_goes_back_there_once_it_drifted():
    """turn_1 marks finger 2's joints (later turns do not); every regrasp after a turn has a
    restore phase between tighten and seat, with finger 2 held, pressing, going to its mark;
    the phase is skipped if finger 2 starts it within MARK_DRIFT of its mark, and ends once it
    is within MARK_TOL (after 0.1 s)."""
    from hom.experiments import screwdriver as sd

    first, second = sd.wield_cycle("1", last=False), sd.wield_cycle("2", last=False)
    assert first[0].command.fingers[sd.PUSHER].mark
    assert not second[0].command.fingers[sd.PUSHER].mark
    for cycle in (first, second):
        names = [p.name for p in cycle]
        i = names.index(f"restore_{cycle[0].name[-1]}")
        assert names[i - 1].startswith("tighten_") and names[i + 1].startswith("seat_")
        f2 = cycle[i].command.fingers[sd.PUSHER]
        assert f2.mode == "hold" and f2.to_mark and f2.force == sd.PUSH_DEPTH
        assert all(cycle[i].command.fingers[k].mode == "pinch" for k in sd.PAIR)
    assert not any(p.name.startswith("restore_") for p in sd.regrasp_phases("0", False))

    def obs(tp, err):
        return _turn_obs(tp, 0.0, extra=None if err is None else {"mark_error_2": err})

    assert sd.restored(obs(0.0, None))  # no mark
    assert sd.restored(obs(0.0, 0.5 * sd.MARK_DRIFT))  # skipped
    assert not sd.restored(obs(0.0, 2.0 * sd.MARK_DRIFT))
    assert not sd.restored(obs(0.05, 0.5 * sd.MARK_TOL))  # not before 0.1 s
    assert not sd.restored(obs(0.2, 2.0 * sd.MARK_TOL))
    assert sd.restored(obs(0.2, 0.5 * sd.MARK_TOL))
