"""A timeline whose command is set live (by the teleoperation sliders, Methods E).

:class:`LiveTimeline` has :class:`hom.commands.Timeline`'s interface, so the controller
reads it each 2 ms update like a scripted one. :meth:`LiveTimeline.set_command` (called
between simulation chunks) queues a command; the next controller update at sim time ``t``
makes it current and records the change ``(t, name, command)``. The changes are the
session: :meth:`LiveTimeline.recorded_phases` turns them into phases with durations that
replay as a plain :class:`Timeline` with identical commands at identical update times.
"""

from __future__ import annotations

from collections.abc import Callable

from hom.commands import Command, Observation, Phase
from hom.recording import phases_from_changes


class LiveTimeline:
    """The current command comes from :meth:`set_command`; it never finishes by itself."""

    def __init__(self, command: Command | None = None, prefix: str = "teleop"):
        self.prefix = prefix
        cmd = command or Command()
        self._phase = Phase(self._name(0), cmd)
        self._pending = cmd
        self._pending_key = _key(cmd)
        self._updates_in_phase = 0
        self.t = 0.0
        self.changes: list[tuple[float, str, Command]] = [(0.0, self._phase.name, cmd)]
        self.transitions: list[tuple[float, str]] = [(0.0, self._phase.name)]

    def _name(self, i: int) -> str:
        return f"{self.prefix}_{i:03d}"

    # -------------------------------------------------- Timeline's interface
    @property
    def phase(self) -> Phase:
        return self._phase

    @property
    def phases(self) -> list[Phase]:
        return [Phase(n, c) for _, n, c in self.changes]

    @property
    def finished(self) -> bool:
        return False

    @property
    def total_duration(self) -> float:
        return float("inf")

    def update(self, obs_fn: Callable[[float], Observation], t: float) -> Command:
        """Make a queued command current at ``t`` (no conditions: ``obs_fn`` is unused)."""
        self.t = t
        if self._pending is not self._phase.command:
            if self._updates_in_phase == 0:
                # Nothing has run under the current command yet (t = its start): replace it.
                t0, name, _ = self.changes[-1]
                self.changes[-1] = (t0, name, self._pending)
                self._phase = Phase(name, self._pending)
            else:
                name = self._name(len(self.changes))
                self._phase = Phase(name, self._pending)
                self.changes.append((t, name, self._pending))
                self.transitions.append((t, name))
                self._updates_in_phase = 0
        self._updates_in_phase += 1
        return self._phase.command

    # -------------------------------------------------- live side
    def set_command(self, command: Command) -> bool:
        """Queue ``command`` for the next update; return whether it differs from the last."""
        key = _key(command)
        if key == self._pending_key:
            return False
        self._pending, self._pending_key = command, key
        return True

    @property
    def command(self) -> Command:
        """The command queued last (current from the next update on)."""
        return self._pending

    def recorded_phases(self, t_end: float | None = None) -> list[Phase]:
        """The session so far as phases with durations (until ``t_end``, default: now).

        ``t_end`` is the time the next update would run at, so the last command's
        duration covers every update that used it.
        """
        return phases_from_changes(self.changes, self.t if t_end is None else t_end)


def _key(cmd: Command) -> tuple:
    """A hashable, exact identity of a command's values."""
    d = cmd.to_dict()
    fingers = tuple((k, f["mode"], tuple(f["v_ref"]), f["force"], tuple(f["zero_weights"]))
                    for k, f in d["fingers"].items())
    return fingers, tuple(d["object_twist"]), d["s"], tuple(d["palm_twist"])
