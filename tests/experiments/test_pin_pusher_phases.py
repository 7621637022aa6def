"""Experiment 3's events and metrics, without a simulation: the stall event, the placing
steer, the signed rotations and the cycle count."""

from __future__ import annotations

import numpy as np
import pytest

from hom.commands import Observation
from hom.experiments import pin_pusher as pp
from hom.gcf import SEP


def _obs(t: float, angle: float, contact: bool = True, **extra) -> Observation:
    e = {"pinch_angle": angle}
    e.update({f"{k}_3": v for k, v in extra.items()})
    return Observation(t=t, t_phase=t, distances={1: 0.0, 2: 0.0, 3: 0.0 if contact else 0.01},
                       in_contact={1: True, 2: True, 3: contact}, object_height=0.09, extra=e)


def _run_until(phase, samples):
    for t, a, c in samples:
        if phase.until(_obs(t, a, c)):
            return t
    return None


def _push_phase():
    return [ph for ph in pp.cycle("x", pp.BELOW) if ph.name == "push_x"][0]


def test_push_ends_when_the_rotation_stalls_in_contact():
    ph = _push_phase()
    dt = 0.002
    # Turning at 40 deg/s for 0.5 s, then stuck at 20 deg (finger 3 out of reach).
    ts = np.arange(0.0, 2.0, dt)
    a = np.deg2rad(np.minimum(40.0 * ts, 20.0))
    t_end = _run_until(ph, [(t, x, True) for t, x in zip(ts, a, strict=True)])
    # Ends once the last STALL_S turned less than STALL_DEG (the final STALL_DEG/40 s of the
    # turn are in the window).
    assert t_end == pytest.approx(0.5 + pp.STALL_S - pp.STALL_DEG / 40.0, abs=0.005)


def test_push_does_not_stall_out_of_contact_and_ends_at_the_angle():
    ph = _push_phase()
    ts = np.arange(0.0, 1.0, 0.002)
    assert _run_until(ph, [(t, 0.0, False) for t in ts]) is None  # no contact: no stall
    ph = _push_phase()
    ts = np.arange(0.0, 2.0, 0.002)
    t_end = _run_until(ph, [(t, np.deg2rad(40.0 * t), True) for t in ts])
    assert t_end == pytest.approx(pp.PUSH_DEG / 40.0, abs=0.005)


@pytest.mark.parametrize("lever, below, up", [(pp.BELOW, 0.01, False), (-pp.ABOVE, 0.02, True)])
def test_place_steer_slides_toward_the_lever_arm(lever, below, up):
    """Facing the push direction already, the finger slides along -down (up) when its
    closest point is below the wanted lever arm, along down otherwise, and keeps distance."""
    o = _obs(0.0, 0.0, False, facing=1.0, below=below, to_push_y=0.0, to_push_z=0.0,
             down_y=0.0, down_z=1.0, around_y=0.0, around_z=0.0)
    o.distances[3] = pp.PLACE_DISTANCE
    v = pp.place_steer(lever)(o, None).finger(3).v_ref
    assert v[SEP] == pytest.approx(0.0)
    assert v[4] == pytest.approx(0.0)
    assert np.sign(v[5]) == (-1.0 if up else 1.0)
    assert abs(v[5]) == pytest.approx(pp.PLACE_SPEED)
    assert pp.placed(lever)(o) is False
    o.extra["below_3"] = lever
    assert pp.placed(lever)(o) is True


def test_signed_rotations_and_cycles():
    """Push to +24 deg (away), back, pull to -18 deg (toward the palm), back, push again."""
    seg = [("push_1", 0.0, 24.0), ("return_1", 24.0, 3.0), ("push_2", 3.0, -18.0),
           ("return_2", -18.0, -2.0), ("push_3", -2.0, 10.0)]
    phase, ang = [], []
    for name, a0, a1 in seg:
        n = 50
        phase += [name] * n
        ang += list(np.deg2rad(np.linspace(a0, a1, n)))
    phase, ang = np.array(phase), np.array(ang)
    away = pp._push_sign(ang, phase)
    assert away == 1.0
    assert np.degrees(pp._turned(ang, phase, "push_1", away)) == pytest.approx(24.0)
    assert np.degrees(pp._turned(ang, phase, "push_2", -away)) == pytest.approx(21.0)
    assert pp._turned(ang, phase, "push_9", 1.0) == 0.0
    # The same run mirrored (M's x the other way): the signs follow the first push.
    assert pp._push_sign(-ang, phase) == -1.0
    assert np.degrees(pp._turned(-ang, phase, "push_2", 1.0)) == pytest.approx(21.0)


def test_lever_arm_is_below_or_where_the_pregrasp_presses():
    assert pp.lever_arm(0.0285) == pytest.approx(pp.BELOW)  # custom_b, wuji: 30 mm
    # orca_v2's finger 3 presses 53 mm down: it pushes there (within PLACED_TOL), not higher.
    assert pp.lever_arm(0.0529) == pytest.approx(0.0529 - pp.PLACED_TOL)


@pytest.mark.parametrize("lever", [pp.BELOW, 0.045])
def test_timeline_places_finger_3_at_the_lever_arm(lever):
    from hom.hands.search import load_hand

    tl = pp.timeline(load_hand("custom_b"), below=lever)
    place = {ph.name: ph for ph in tl.phases}["place_1"]
    o = _obs(0.0, 0.0, False, facing=1.0, below=lever)
    o.distances[3] = pp.PLACE_DISTANCE
    assert place.until(o)
    o.extra["below_3"] = lever + 2 * pp.PLACED_TOL
    assert not place.until(o)


class _Entry:
    def __init__(self, X_WO, T_B0M):
        self.object_pose, self.pinch_frame = X_WO, T_B0M


def test_tilts_from_vertical_about_the_pinch_axis():
    """A cylinder turned by a about the pinch axis (world x, level) tilts a from vertical; a
    tilt along the pinch axis (about y) is not counted; no M, no tilt."""
    from hom.spatial import make_T, rotation_from_rpy

    T_B0M = np.eye(4)  # M's x along the body x
    log = [_Entry(make_T(rotation_from_rpy([a, 0.0, 0.0]), [0, 0, 0.1]), T_B0M)
           for a in np.deg2rad([-20.0, 0.0, 15.0])]
    log.append(_Entry(make_T(rotation_from_rpy([0.0, 0.3, 0.0]), [0, 0, 0.1]), T_B0M))
    log.append(_Entry(np.eye(4), None))
    t = pp._tilts(log)
    np.testing.assert_allclose(np.degrees(t[:4]), [-20.0, 0.0, 15.0, 0.0], atol=1e-9)
    assert np.isnan(t[4])
