"""A short end-to-end pinch-and-lift (experiment 2's pick), kept in the default suite."""

from __future__ import annotations

import numpy as np

from hom.experiments import pinch_twist
from hom.hands.search import load_hand


def test_pinch_lift_custom_a():
    cfg = load_hand("custom_a")
    r, tl = pinch_twist.pick_up(cfg)
    log = r.controller.log
    names = [n for _, n in tl.transitions]
    # Events fired: the fingers stopped by the anti-windup clamp before contact, then touched.
    assert names[:6] == ["settle", "close", "squeeze", "grip", "lift", "hold"]
    closing = [x for x in log if x.phase == "close"]
    assert min(min(x.distance[k] for k in (1, 2)) for x in closing) > 0.0
    end = log[-1]
    assert end.contact[1] and end.contact[2]
    # Equal and opposite pinch forces (the pinch sub-assembly), and the object lifted with the
    # palm: 40 mm of palm travel, the object's lowest point well above the table.
    assert end.force[1] == end.force[2] > 0.5
    low = pinch_twist.lowest_point_z(end.object_pose, r.sim.cylinder.radius,
                                     r.sim.cylinder.height)
    assert low > 0.025
    cosine = -end.normal[1] @ end.normal[2]
    assert cosine > np.cos(np.deg2rad(45.0))  # inside a 45 deg friction cone (mu = 1)
    # The contact frames come from the hydroelastic contact (CoP) and the action point filter.
    assert 1 in end.action_point and 2 in end.action_point
