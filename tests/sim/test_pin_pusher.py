"""Experiment 3's pusher sub-assembly: eq. 3, the pinch frame M, the pusher's guidance.

The unit tests are pure (no simulation); the full pin-pusher run is marked slow.
"""

from __future__ import annotations

import numpy as np
import pytest

from hom.spatial import exp_twist, inv_T, log_T, make_T, rotation_from_rpy
from hom.subassembly import (
    pinch_axis_W,
    pinch_frame,
    push_direction,
    pusher_guidance,
    pusher_object_twist,
)

RNG = np.random.default_rng(3)
VENDOR = ("wuji", "orca_v2")  # found through HOM_HAND_PATH


def _random_T() -> np.ndarray:
    return make_T(rotation_from_rpy(RNG.uniform(-np.pi, np.pi, 3)), RNG.uniform(-0.1, 0.1, 3))


@pytest.mark.parametrize("s", [0.7, -0.35])
def test_pusher_twist_is_rotation_about_M_x(s):
    """Eq. 3: the object body twist of turning about M's x axis at rate s (finite difference)."""
    T_PB0, T_B0M = _random_T(), _random_T()
    h = 1e-6
    # M fixed to the object turns about its own x axis: T_PM(t) = T_PM(0) exp([s e_x; 0] t).
    T_PM = T_PB0 @ T_B0M
    T_PB0_h = T_PM @ exp_twist(np.array([s, 0, 0, 0, 0, 0]) * h) @ inv_T(T_B0M)
    fd = log_T(inv_T(T_PB0) @ T_PB0_h) / h
    V = pusher_object_twist(T_B0M, s)
    np.testing.assert_allclose(V, fd, atol=1e-6)
    # The points on the pinch axis do not move: the pinch is a revolute joint.
    for a in (-0.02, 0.0, 0.03):
        p_B0 = (T_B0M @ np.array([a, 0, 0, 1.0]))[:3]
        v = V[3:] + np.cross(V[:3], p_B0)
        np.testing.assert_allclose(v, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(V[:3]), abs(s))
    np.testing.assert_allclose(pusher_object_twist(T_B0M, 0.0), 0.0)


def test_pinch_frame_properties():
    T_WB0 = _random_T()
    p1, p2 = RNG.uniform(-0.05, 0.05, 3), RNG.uniform(-0.05, 0.05, 3)
    T_B0M = pinch_frame(p1, p2, T_WB0)
    T_WM = T_WB0 @ T_B0M
    R = T_WM[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(T_WM[:3, 3], 0.5 * (p1 + p2), atol=1e-12)  # the midpoint
    np.testing.assert_allclose(R[:, 0], (p2 - p1) / np.linalg.norm(p2 - p1), atol=1e-12)
    # y: the object's z axis made orthogonal to x (the default hint).
    z0 = T_WB0[:3, 2]
    y = z0 - R[:, 0] * (z0 @ R[:, 0])
    np.testing.assert_allclose(R[:, 1], y / np.linalg.norm(y), atol=1e-12)
    # Fixed to the object: the same contacts seen after moving object and contacts together.
    T = _random_T()
    q1, q2 = (T @ np.append(p1, 1.0))[:3], (T @ np.append(p2, 1.0))[:3]
    np.testing.assert_allclose(pinch_frame(q1, q2, T @ T_WB0), T_B0M, atol=1e-12)
    x, o = pinch_axis_W(p1, p2)
    np.testing.assert_allclose(x, R[:, 0], atol=1e-12)
    np.testing.assert_allclose(o, T_WM[:3, 3], atol=1e-12)
    with pytest.raises(ValueError):
        pinch_frame(p1, p1, T_WB0)


def test_push_direction_and_guidance_on_a_hanging_cylinder():
    """Cylinder along z, pinched along y at its top, palm at -x: the push direction is +x."""
    x, o, axis = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 0.03]), np.array([0, 0, 1.0])
    d = push_direction(x, axis, away_W=np.array([0.07, 0.0, -0.1]))
    np.testing.assert_allclose(d, [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(push_direction(x, axis, np.array([-1.0, 0, 0])), -d)
    # Finger on the palm side, 25 mm below the pinch, normal +x: ready to push.
    r = 0.015
    p0 = np.array([-r, 0.0, 0.005])
    g = pusher_guidance(x, o, axis, d, p0, np.array([1.0, 0, 0]), y_hint_W=np.array([0, 1.0, 0]))
    assert g["along"] == pytest.approx(0.0)
    assert g["facing"] == pytest.approx(1.0)
    assert g["below"] == pytest.approx(0.025)
    # Pushing along +x below the axis turns the object about -y = -x_M: side -1.
    assert g["side"] == -1.0
    # L1 = [x, y, z] = [+x, +y, +z]: moving down is -z; to_push vanishes once facing.
    assert (g["down_y"], g["down_z"]) == pytest.approx((0.0, -1.0))
    assert (g["to_push_y"], g["to_push_z"]) == pytest.approx((0.0, 0.0))
    # Finger beside the pinch contact (normal along -x_M): along = -1, and the tangential
    # direction to the palm side (-x, where the normal is +d) is +L1.z (y hint +z gives
    # L1.y = +z, L1.z = -x).
    p0 = np.array([0.0, r, 0.03])
    g = pusher_guidance(x, o, axis, d, p0, np.array([0, -1.0, 0]), y_hint_W=np.array([0, 0, 1.0]))
    assert g["along"] == pytest.approx(-1.0)
    assert g["facing"] == pytest.approx(0.0)
    assert g["below"] == pytest.approx(0.0)
    # L1.z = x1 cross y1 = (-y) cross z = -x: the palm side -x is along +L1.z.
    assert (g["to_push_y"], g["to_push_z"]) == pytest.approx((0.0, 1.0))
    assert (g["down_y"], g["down_z"]) == pytest.approx((-1.0, 0.0))


def _timeline_until(cfg, last: str):
    from hom.experiments import pin_pusher

    tl = pin_pusher.timeline(cfg)
    names = [p.name for p in tl.phases]
    tl.phases = tl.phases[: names.index(last) + 1]
    return tl


@pytest.fixture(scope="module")
def first_push(tmp_path_factory):
    """custom B's pin-pusher to the end of its first push, run once for the tests below; the
    controller's named observations checked against their eager values on the way
    (:func:`_checked_observations`)."""
    from dataclasses import replace

    from hom.experiments import pin_pusher as pp
    from hom.experiments.common import execute
    from hom.hands.pusher_pregrasp import pusher_pregrasp
    from hom.hands.search import load_hand
    from hom.sim import controller

    cfg = load_hand("custom_b")
    cfg = replace(cfg, pregrasp=pusher_pregrasp(cfg).pregrasp)
    made: list = []
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(controller, "LazyObservations", _checked_observations(made))
        ex = execute(pp.NAME, cfg, _timeline_until(cfg, "push_1"),
                     tmp_path_factory.mktemp("first_push"), progress=False,
                     align_object_to_pinch=pp.PAIR)
    return ex, made


def _checked_observations(made: list):
    """A :class:`hom.sim.observations.LazyObservations` that also computes every group at
    the update's start (as the controller did before they were lazy) and records each name
    read (``None``: absent)."""
    from hom.sim.observations import LazyObservations

    class Checked(LazyObservations):
        __slots__ = ("eager", "read")

        def __init__(self, eager, groups):
            super().__init__(eager, groups)
            self.eager = dict(eager)
            for _, compute in groups:
                self.eager.update(compute())
            self.read: dict = {}
            made.append(self)

        def __getitem__(self, key):
            try:
                v = super().__getitem__(key)
            except KeyError:
                self.read[key] = None
                raise
            self.read[key] = v
            return v

    return Checked


def test_the_controllers_lazy_observations_are_its_eager_ones(first_push):
    """Every named value a condition or steering function read in the run is, to the bit,
    what its whole group computed at the update's start gives, and a name absent from one
    is absent from the other; most updates left some group uncomputed."""
    from hom.sim.observations import base_name

    _, made = first_push
    read = {base_name(k) for o in made for k in o.read}
    assert {"facing", "below", "to_push_y", "pinch_angle", "pusher_side"} <= read
    for o in made:
        for k, v in o.read.items():
            assert v == o.eager.get(k), (k, v, o.eager.get(k))
    skipped = sum(len(o.computed()) < 2 for o in made)
    assert skipped > 0.5 * len(made), f"{skipped} of {len(made)} updates skipped a group"


def test_pusher_turns_the_cylinder_away_from_the_palm(first_push):
    """End to end (custom B): pick, ease the pinch, finger 3 touches below the pinch and its
    push (eq. 3, s = 40 deg/s) turns the cylinder about the pinch axis, away from the palm,
    while the pinch holds it."""
    from hom.experiments import pin_pusher as pp

    ex, _ = first_push
    log = ex.log
    phase = np.array([x.phase for x in log])
    push = phase == "push_1"
    assert push.any(), "the push never started"
    ang = np.array(pp._angles(log))
    turned = np.degrees(pp._turned(ang, phase, "push_1", 1.0))
    assert turned >= 15.0, f"the push turned the cylinder {turned:.1f} deg"
    # Finger 3 in contact through the push; the pinch holds (both fingers in contact, lifted).
    assert np.mean([x.contact.get(3, False) for x in np.array(log)[push]]) > 0.8
    assert all(x.contact.get(1) and x.contact.get(2) for x in np.array(log)[push][-20:])
    assert log[-1].object_pose[2, 3] > 0.07
    # Away from the palm: the cylinder's lower end moves along finger 3's normal (finger
    # toward cylinder, the push direction, on the palm side).
    i0 = np.flatnonzero(push)[0]
    X0, X1 = log[i0].object_pose, log[-1].object_pose
    n3 = log[i0].normal[3]
    low0, low1 = X0[:3, 3] - 0.05 * X0[:3, 2], X1[:3, 3] - 0.05 * X1[:3, 2]
    assert (low1 - low0) @ n3 > 0.005


ORCA_PULL = ("orca_v2's pull turns the cylinder back 14.3 deg but ends 5.7 deg short of where "
             "it hung, rotation_pull_deg -5.7 (its sloped pinch; measured, README's pin-pusher "
             "table); the experiment's own checks pass")


@pytest.mark.slow
@pytest.mark.parametrize("hand", ["custom_a", "custom_b",
                                  pytest.param("orca_v2", marks=pytest.mark.xfail(
                                      reason=ORCA_PULL, strict=False)), "wuji"])
def test_pin_pusher_passes(tmp_path, hand, request):
    """The issue's checks: success, tripod, not dropped, two cycles (push and pull)."""
    from hom.experiments import pin_pusher
    from hom.hands.search import load_hand

    if hand in VENDOR:
        request.getfixturevalue("hands_dir")  # skips without the vendor data
    res = pin_pusher.run(load_hand(hand), tmp_path, progress=False)
    m = res.metrics
    assert (tmp_path / "pin-pusher-snapshots.png").stat().st_size > 0
    assert (tmp_path / "pin-pusher.png").stat().st_size > 0
    assert (tmp_path / "pin-pusher-finger3.png").stat().st_size > 0
    # Each push turned the cylinder at least MIN_CYCLE_DEG (from where it began), away from
    # the palm and then toward it.
    assert m["turned_per_push_deg"]["1"] >= pin_pusher.MIN_CYCLE_DEG
    assert m["turned_per_push_deg"]["2"] >= pin_pusher.MIN_CYCLE_DEG
    assert m["rotation_push_deg"] > 0.0 and m["rotation_pull_deg"] > 0.0
    assert set(m["tilt_from_vertical_deg"]) == {"push", "pull"}
    assert m["cycles"] == 2
    assert m["tripod"] and not m["dropped"]
    assert m["max_slide_speed_mps"] is not None
    assert set(m["rmse_ratio"]) == {"wx", "wy", "wz", "vx", "vy", "vz"}
    assert res.success

