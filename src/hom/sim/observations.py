"""An update's named observations (``Observation.extra``), computed when a condition reads them.

A phase condition or a steering function reads a few of the controller's named observations
(``pinch_angle``, ``facing_3``, ``azimuth_1``, ...), and most phases read none of a group.
Each group (the pin-pusher's pinch and pusher guidance, the tool's long axis) is one function
of the update's state; it runs the first time one of its names is read during the update, at
most once, and not at all if none is. The values are those the eager computation gives, to
the bit: the group's function is the same, on the same inputs.

Names are ``base`` or ``base_k`` (``k`` a finger number); a group declares its bases. Reading
a name no group declares looks it up among the values given up front (``eager``), and is a
``KeyError`` (``get``: the default; ``in``: false) if absent, as in a dict.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping

from hom.errors import HomError

_ENDED = object()  # in the place of a group not computed when its update ended


def base_name(key: str) -> str:
    """``key`` without a trailing ``_<finger number>``: ``facing_3`` -> ``facing``."""
    head, sep, tail = key.rpartition("_")
    return head if sep and tail.isdigit() else key


class LazyObservations(Mapping):
    """A read-only mapping name -> value; a group's values are computed on its first read.

    ``groups``: ``(bases, compute)`` pairs: ``compute()`` returns the group's values (a dict)
    and may use only names whose base is in ``bases`` (checked: a name outside them is an
    error, for it could never be found). :meth:`end` closes the mapping when the update
    ends: values already computed stay readable, and reading a group not computed is an
    error (its inputs are gone), as for the update's witness pairs.
    """

    __slots__ = ("_values", "_groups", "_owner")

    def __init__(self, eager: dict, groups: tuple[tuple[frozenset, Callable[[], dict]], ...]):
        self._values = dict(eager)
        self._groups: list = [c for _, c in groups]  # a function, None (computed) or _ENDED
        self._owner: dict[str, int] = {}
        for i, (bases, _) in enumerate(groups):
            for b in bases:
                if b in self._owner:
                    raise ValueError(f"observation name {b!r} is declared by two groups")
                self._owner[b] = i

    def _compute(self, i: int) -> None:
        compute = self._groups[i]
        if compute is None:
            return
        if compute is _ENDED:
            raise HomError("an observation was read after its update ended: an Observation's "
                           "named values are read while the phase condition runs, not after")
        self._groups[i] = None
        values = compute()
        stray = [k for k in values if self._owner.get(base_name(k)) != i]
        if stray:
            raise ValueError(f"observation group {i} made names it does not declare: {stray}")
        self._values.update(values)

    def __getitem__(self, key: str):
        try:
            return self._values[key]
        except KeyError:
            i = self._owner.get(base_name(key))
            if i is None:
                raise
        self._compute(i)
        return self._values[key]

    def computed(self) -> tuple[int, ...]:
        """The groups computed so far (their indices in ``groups``)."""
        return tuple(i for i, c in enumerate(self._groups) if c is None)

    def end(self) -> None:
        """The update is over: the groups not computed can no longer be (their functions,
        and what they hold of the update, are let go)."""
        self._groups = [None if c is None else _ENDED for c in self._groups]

    def _all(self) -> dict:
        """Every value there is: each group not computed is, unless its update has ended."""
        for i, c in enumerate(self._groups):
            if c is not _ENDED:
                self._compute(i)
        return self._values

    def __iter__(self) -> Iterator[str]:
        return iter(self._all())

    def __len__(self) -> int:
        return len(self._all())

    def __repr__(self) -> str:
        return f"LazyObservations({self._values!r}, computed groups {self.computed()})"
