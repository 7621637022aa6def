"""hom.sim.observations: an update's named observations, computed when first read."""

from __future__ import annotations

import numpy as np
import pytest

from hom.errors import HomError
from hom.sim.observations import LazyObservations, base_name


def _counted(values: dict, calls: list, tag: str):
    def compute():
        calls.append(tag)
        return dict(values)
    return compute


def _lazy(calls):
    return LazyObservations(
        {"mark_error_2": 0.25},
        ((frozenset({"pinch_angle", "tilt_about_pinch"}),
          _counted({"pinch_angle": 0.1, "tilt_about_pinch": -0.2}, calls, "pinch")),
         (frozenset({"facing", "below"}), _counted({"facing_3": 0.9, "below_3": 0.01}, calls,
                                                    "guidance"))))


def test_base_name_drops_only_a_trailing_finger_number():
    assert base_name("facing_3") == "facing"
    assert base_name("axis_offset_x_12") == "axis_offset_x"
    assert base_name("pinch_axis_x") == "pinch_axis_x"
    assert base_name("pusher_side") == "pusher_side"
    assert base_name("angle") == "angle"
    assert base_name("_3") == ""


def test_a_group_is_computed_once_and_only_when_one_of_its_names_is_read():
    calls: list = []
    obs = _lazy(calls)
    assert obs["mark_error_2"] == 0.25  # given up front: nothing computed
    assert obs.get("unknown", 7.0) == 7.0 and "unknown" not in obs
    assert calls == [] and obs.computed() == ()
    assert obs.get("facing_3") == 0.9
    assert "below_3" in obs and obs["below_3"] == 0.01
    assert calls == ["guidance"] and obs.computed() == (1,)
    # a name of a computed group that it did not make is absent, as in a dict
    assert "facing_1" not in obs and obs.get("facing_1", -1.0) == -1.0
    with pytest.raises(KeyError):
        obs["facing_1"]
    assert calls == ["guidance"]
    assert obs.get("pinch_angle") == 0.1
    assert calls == ["guidance", "pinch"]
    assert dict(obs) == {"mark_error_2": 0.25, "pinch_angle": 0.1, "tilt_about_pinch": -0.2,
                         "facing_3": 0.9, "below_3": 0.01}
    assert calls == ["guidance", "pinch"]


def test_iterating_computes_every_group():
    calls: list = []
    obs = _lazy(calls)
    assert len(obs) == 5 and sorted(calls) == ["guidance", "pinch"]


def test_after_the_update_a_group_not_computed_is_an_error_and_the_rest_stays():
    calls: list = []
    obs = _lazy(calls)
    assert obs["pinch_angle"] == 0.1
    obs.end()
    assert obs["tilt_about_pinch"] == -0.2 and obs["mark_error_2"] == 0.25
    with pytest.raises(HomError, match="after its update ended"):
        obs.get("facing_3")
    assert calls == ["pinch"]
    assert dict(obs) == {"mark_error_2": 0.25, "pinch_angle": 0.1, "tilt_about_pinch": -0.2}


def test_a_group_making_a_name_it_does_not_declare_is_an_error():
    obs = LazyObservations({}, ((frozenset({"facing"}), lambda: {"facing_3": 1.0,
                                                                 "azimuth_3": 0.0}),))
    with pytest.raises(ValueError, match="azimuth_3"):
        obs.get("facing_3")
    with pytest.raises(ValueError, match="two groups"):
        LazyObservations({}, ((frozenset({"a"}), dict), (frozenset({"a", "b"}), dict)))


def test_the_controller_declares_every_name_its_groups_make():
    """The controller's four groups declare disjoint names, and the names its conditions
    read (the experiments' keys) are declared by one of them."""
    from hom.sim import controller as c
    from hom.subassembly import GUIDANCE_NAMES, pusher_guidance

    groups = (c.PINCH_OBSERVATIONS, c.GUIDANCE_OBSERVATIONS, c.AZIMUTH_OBSERVATIONS,
              c.TOOL_AXIS_OBSERVATIONS)
    assert sum(len(g) for g in groups) == len(frozenset().union(*groups))
    e = np.eye(3)
    g = pusher_guidance(e[0], np.zeros(3), e[2], e[1], np.array([0, 0.01, -0.02]), -e[1], e[2])
    assert set(g) == set(GUIDANCE_NAMES)
    for name in ("pinch_angle", "pusher_side", "tilt_about_pinch", "pinch_axis_z", "facing",
                 "to_push_y", "around_z", "azimuth", "circ_y", "axis_offset_x",
                 "axis_distance"):
        assert any(name in grp for grp in groups), name


def test_an_ended_mapping_lets_go_of_its_groups():
    """After the update a group not computed holds nothing of it: its function is gone."""
    import gc

    def compute():
        return {"a": 1.0}

    obs = LazyObservations({}, ((frozenset({"a"}), compute),))

    def holds() -> bool:
        return any(r is compute for g in gc.get_referents(obs) for r in gc.get_referents(g))

    assert holds()
    obs.end()
    assert not holds() and obs.computed() == ()
