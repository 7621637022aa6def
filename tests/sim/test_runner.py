"""A run's lifetime (hom.sim.runner.Run): closed, its record stays and its Drake objects go."""

import gc
import weakref

import pytest

from hom.commands import Command, Phase, Timeline
from hom.errors import HomError
from hom.hands.search import load_hand
from hom.sim import controller as controller_module
from hom.sim.runner import advance, build_run


def _recording_contexts(monkeypatch) -> list:
    contexts = []
    update = controller_module.HomController._update

    def recording(self, context, discrete_state):
        contexts.append(weakref.ref(context))
        return update(self, context, discrete_state)

    monkeypatch.setattr(controller_module.HomController, "_update", recording)
    return contexts


def test_a_closed_run_keeps_its_record_and_frees_its_diagram(monkeypatch):
    """Before Run.close let go of the controller's Drake objects (and the controller's
    callbacks held it weakly), every run's diagram lived as long as the process: the
    diagram's C++ side held the controller, which held the diagram's plant. And no wrapper
    of a context the controller was called with may outlive the simulator that owns the
    context: pybind11 would hand that stale wrapper out for a new context made at the same
    address, and the new context would be freed at once."""
    contexts = _recording_contexts(monkeypatch)
    r = build_run(load_hand("custom_a"), Timeline([Phase("settle", Command(), 0.02)]))
    advance(r, 0.02, progress=False)
    r.close()
    log, tl = r.controller.log, r.controller.timeline
    assert [round(x.t, 3) for x in log] == [round(0.002 * i, 3) for i in range(len(log))]
    assert len(log) >= 10 and tl.phase.name == "settle"
    assert r.controller.q_start.shape == (r.controller.nq,)
    with pytest.raises(HomError, match="closed"):
        advance(r, 0.04, progress=False)
    assert contexts
    owner = weakref.ref(r.simulator)
    parts = [weakref.ref(o) for o in (r.diagram, r.controller, r.sim.plant, r.sim.scene_graph)]
    del r
    if owner() is None:  # the simulator went with the run: so must its contexts' wrappers
        assert all(c() is None for c in contexts)
    gc.collect()
    assert owner() is None
    assert all(c() is None for c in contexts)
    assert [p() for p in parts] == [None] * len(parts)


def test_an_observation_kept_past_its_update_holds_no_context(monkeypatch):
    """A phase condition may keep its observations; they keep the witness pairs computed
    during the update, not the update's query object (nor, through it, its context)."""
    contexts = _recording_contexts(monkeypatch)
    kept = []

    def until(o):
        kept.append(o)
        return o.distances[1] < 0.0  # finger 1's pair is computed during the update

    r = build_run(load_hand("custom_a"),
                  Timeline([Phase("settle", Command(), 0.02, until=until)]))
    advance(r, 0.02, progress=False)
    r.close()
    del r
    gc.collect()
    assert len(kept) >= 10 and all(c() is None for c in contexts)
    assert kept[-1].distances[1] > 0.0
    with pytest.raises(HomError, match="during its update"):
        kept[-1].distances[2]


def test_a_failed_updates_traceback_holds_no_context(monkeypatch):
    contexts = _recording_contexts(monkeypatch)

    def until(o):
        if o.t > 0.005:
            raise ValueError("a broken phase condition")
        return False

    r = build_run(load_hand("custom_a"),
                  Timeline([Phase("settle", Command(), 0.02, until=until)]))
    with pytest.raises(ValueError, match="broken phase condition") as failed:
        advance(r, 0.02, progress=False)
    r.close()
    del r
    gc.collect()
    assert failed.value.__traceback__ is not None and len(contexts) >= 3
    assert all(c() is None for c in contexts)
