"""The command value and timelines."""

from __future__ import annotations

import numpy as np
import pytest

from hom.commands import Command, FingerCommand, Observation, Phase, Timeline
from hom.errors import HomError


def test_round_trip():
    c = Command(fingers={2: FingerCommand("free", v_ref=[0, 0.1, 0, 0.02, 0, 0], force=1e-3,
                                          zero_weights=("roll",))},
                object_twist=[0, 0, 0.7, 0, 0, 0], s=0.3, palm_twist=[0, 0, 0, 0, 0, 0.01])
    d = Command.from_dict(c.to_dict())
    assert d.finger(2).mode == "free"
    np.testing.assert_array_equal(d.finger(2).v_ref, c.finger(2).v_ref)
    assert d.finger(2).zero_weights == ("roll",)
    np.testing.assert_array_equal(d.object_twist, c.object_twist)
    assert d.s == 0.3 and d.finger(1).mode == "hold"


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_rejected(bad):
    with pytest.raises(HomError, match="non-finite"):
        FingerCommand("free", v_ref=[0, 0, 0, bad, 0, 0])
    with pytest.raises(HomError):
        Command(palm_twist=[bad, 0, 0, 0, 0, 0])


def test_unknown_subassembly():
    with pytest.raises(HomError, match="sub-assembly"):
        FingerCommand("grab")


def _obs(tp, d=1.0):
    return Observation(t=0.0, t_phase=tp, distances={1: d}, in_contact={1: d <= 0},
                       object_height=0.05)


def test_timeline_durations_and_events():
    a, b, c = Command(), Command(s=1.0), Command(s=2.0)
    tl = Timeline([Phase("a", a, 0.5), Phase("b", b, until=lambda o: o.distances[1] < 0.01),
                   Phase("c", c, 1.0)])
    assert tl.update(lambda tp: _obs(tp), 0.2) is a
    assert tl.update(lambda tp: _obs(tp), 0.5) is b  # duration reached
    assert tl.update(lambda tp: _obs(tp, 0.5), 3.0) is b  # event not yet
    assert tl.update(lambda tp: _obs(tp, 0.005), 3.1) is c  # event fired
    assert [n for _, n in tl.transitions] == ["a", "b", "c"]
    assert not tl.finished
    tl.update(lambda tp: _obs(tp), 4.2)
    assert tl.finished


def test_timeline_abort_ends_the_run_only_from_its_phase_on():
    a, b, c = Command(), Command(s=1.0), Command(s=2.0)
    fallen = lambda o: o.object_height < 0.01  # noqa: E731
    tl = Timeline([Phase("a", a, 0.5), Phase("b", b, 1.0), Phase("c", c, 1.0)],
                  abort=fallen, abort_name="fallen", abort_from="b")

    def low(tp):
        return Observation(t=0.0, t_phase=tp, distances={1: 1.0}, in_contact={1: False},
                           object_height=0.0)

    assert tl.update(low, 0.2) is a and not tl.finished  # not watched in "a"
    assert tl.update(low, 0.6) is b  # "b" starts, and the event holds in it
    assert tl.finished and tl.aborted == (0.6, "b")
    assert tl.update(lambda tp: _obs(tp), 2.0) is b  # no further phase once aborted
    assert [n for _, n in tl.transitions] == ["a", "b"]
    with pytest.raises(HomError, match="abort_from"):
        Timeline([Phase("a", a, 0.5)], abort=fallen, abort_from="nope")


def test_mark_flags_round_trip_and_to_mark_needs_hold():
    c = Command(fingers={1: FingerCommand("pinch", force=0.01, mark=True),
                         3: FingerCommand("hold", to_mark=True)})
    d = Command.from_dict(c.to_dict())
    assert d.finger(1).mark and not d.finger(1).to_mark
    assert d.finger(3).to_mark and d.finger(3).mode == "hold"
    assert "mark" not in FingerCommand("free").to_dict()  # unset flags stay out of records
    with pytest.raises(HomError, match="mode 'hold'"):
        FingerCommand("free", to_mark=True)
