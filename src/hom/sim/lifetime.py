"""Python wrappers of Drake objects, and how long they live.

pybind11 keeps a registry of the live Python wrappers by the address of their C++ object. A
wrapper that does not own its object (a context Drake passes to a system's callback, say)
stays registered when the object is freed, as long as something keeps the wrapper. The next
object of that type made at the same address is then handed out as the old wrapper; when
Python was to own the new object (``CreateDefaultContext``), the new object is freed at once,
and the first use of it crashes the process. mimalloc, which reuses a freed block of the same
size sooner than glibc, meets the stale address more often; glibc meets it too.

hom keeps clear of it in three ways: a system's callbacks leave no wrapper of their arguments
behind (:func:`weak_callback`, and the controller's witness pairs let go of the update's query
object when the update ends); a closed run's diagram goes with the run
(:meth:`hom.sim.runner.Run.close`, :func:`release`); and :func:`fresh_context` checks each
context made, so a breach (a system of a user's, say) is one clear error instead of a crash.
"""

from __future__ import annotations

import sys
import traceback
import weakref

from hom.errors import HomError


def _references_of_a_new_local() -> int:
    x = object()
    return sys.getrefcount(x)


# What sys.getrefcount reports for an object only a local name holds (2 in CPython 3.11).
_NEW = _references_of_a_new_local()


def fresh_context(system):
    """``system.CreateDefaultContext()``, checked to be a new object (see the module's
    docstring): a wrapper handed out again would already be referenced elsewhere."""
    ctx = system.CreateDefaultContext()
    if sys.getrefcount(ctx) > _NEW:
        raise HomError(
            f"Drake's {type(system).__name__}.CreateDefaultContext() returned a Python "
            "wrapper already in use: a wrapper of a context from an earlier simulation "
            "outlived its simulator, and its address was reused (the new context is freed). "
            "Keep no context, query object or contact result a system's callback was given "
            "past the callback, or run each simulation in a process of its own")
    return ctx


def weak_callback(system, name: str):
    """``system.name`` as a callback for one of its own events or output ports: it holds
    the system weakly, and a failure's traceback keeps none of its frames' locals.

    A bound method would be kept by the system's C++ side, which is part of the Python
    object: a cycle Python's collector cannot see, so the system (the controller, with its
    log) would outlive its run. One weak-reference look-up per call (~0.1 us).

    The callback's arguments are wrappers of a context, and of values, that the simulator
    owns; a traceback kept by the caller (``pytest.raises``, a REPL) would keep them through
    the frames' locals past the simulator, so those are cleared.
    """
    ref = weakref.ref(system)
    fn = getattr(type(system), name)

    def call(*args):
        try:
            return fn(ref(), *args)
        except BaseException as e:
            traceback.clear_frames(e.__traceback__)
            del args
            raise

    call.__name__ = name
    return call


def release(system, keep: frozenset[str] = frozenset()) -> None:
    """Drop every attribute of a Python system but those named in ``keep``.

    The diagram owns the system (its C++ side holds this Python object), and the object's
    attributes hold the diagram's plant, frames, ports and pydrake's reference-cycle peers
    (which reach the diagram itself): a cycle through C++ that Python's collector cannot see,
    so the diagram would live as long as the process. Once released, the system cannot run.
    """
    kept = {k: v for k, v in vars(system).items() if k in keep}
    vars(system).clear()
    vars(system).update(kept)
