"""Wrappers of Drake objects and their lifetimes (hom.sim.lifetime)."""

import pytest

from hom.errors import HomError
from hom.sim.lifetime import fresh_context, release, weak_callback


def test_fresh_context_gives_new_contexts():
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import SpatialInertia

    plant = MultibodyPlant(0.001)
    plant.AddRigidBody("box", SpatialInertia.SolidBoxWithMass(1.0, 0.1, 0.1, 0.1))
    plant.Finalize()
    a, b = fresh_context(plant), fresh_context(plant)
    assert a is not b
    q = plant.GetPositions(a)
    q[4] += 1.0
    plant.SetPositions(a, q)
    assert plant.GetPositions(b)[4] == q[4] - 1.0


class _Counter:
    def __init__(self):
        self.calls = 0

    def bump(self, by):
        self.calls += by
        return self.calls

    def fail(self, context):
        raise ValueError("failed")


def test_weak_callback_calls_the_method_and_holds_its_object_weakly():
    import gc
    import weakref

    c = _Counter()
    bump = weak_callback(c, "bump")
    assert bump(2) == 2 and bump(3) == 5 and bump.__name__ == "bump"
    ref = weakref.ref(c)
    del c
    gc.collect()
    assert ref() is None  # the callback does not keep it


def test_weak_callback_clears_a_failures_frames():
    import gc
    import weakref

    class Context:  # stands in for a wrapper of a context the simulator owns
        pass

    ctx = Context()
    ref = weakref.ref(ctx)
    fail = weak_callback(_Counter(), "fail")
    try:
        fail(ctx)
    except ValueError as e:
        kept = e  # kept, as pytest.raises or a REPL keeps it
    del ctx
    gc.collect()
    assert ref() is None and kept.__traceback__ is not None


class _HandsOutAKeptObject:
    """A system whose ``CreateDefaultContext`` returns an object held elsewhere: what
    pybind11 does when a stale wrapper sits at the new context's address."""

    def __init__(self):
        self.kept = object()

    def CreateDefaultContext(self):  # noqa: N802 - Drake's name
        return self.kept


def test_a_context_wrapper_already_in_use_is_a_clear_error():
    """Seen in a run (nineteenth session): a wrapper of a controller context kept on purpose
    past its simulator, the next run's first two contexts came back as that wrapper, and
    the first use of one crashed the process (glibc's allocator)."""
    with pytest.raises(HomError, match="returned a Python wrapper already in use"):
        fresh_context(_HandsOutAKeptObject())


def test_release_keeps_only_the_named_attributes():
    from pydrake.systems.framework import LeafSystem

    s = LeafSystem()
    s.log, s.plant, s.ports = [1, 2], object(), (3,)
    release(s, frozenset({"log"}))
    assert vars(s) == {"log": [1, 2]}
    release(s)
    assert vars(s) == {}
