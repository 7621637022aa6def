"""The command value and timelines of commands.

Everything a person sets in the paper's teleoperation interface (Methods E) is one
:class:`Command`: per finger a sub-assembly, a force (a reference penetration distance) and
the six scalars of the reference relative contact velocity ``V^b_L0L1,ref`` (eq. 1 order
``[spin, roll_y, roll_z, sep, slide_y, slide_z]``); the reference object body twist
``V^b_PB0,ref`` (six); the pusher's reduced-order speed ``s`` (eq. 3); the palm body twist
(six). A scripted experiment is a :class:`Timeline` of phases, each holding a command until
its condition holds (after a duration, or on an event); a recorded teleoperation session is
the same thing. All values are SI.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hom.errors import HomError

SUBASSEMBLIES = ("hold", "free", "pinch", "pusher", "tripod")
TWIST_KEYS = ("wx", "wy", "wz", "vx", "vy", "vz")


def _vec6(value: Any, what: str) -> np.ndarray:
    v = np.asarray(value if value is not None else np.zeros(6), dtype=float).reshape(-1)
    if v.shape != (6,):
        raise HomError(f"{what} must have six numbers, got {v.size}")
    if not np.all(np.isfinite(v)):
        raise HomError(f"{what} has a non-finite value ({v.tolist()}); commands must be finite")
    return v


@dataclass(frozen=True)
class FingerCommand:
    """One finger's command: its sub-assembly, force and ``V^b_L0L1,ref``."""

    mode: str = "hold"
    v_ref: np.ndarray = field(default_factory=lambda: np.zeros(6))
    force: float = 0.0  # reference penetration distance (m) of the impedance controller
    zero_weights: tuple[str, ...] = ()  # planner weights set to zero, e.g. ("roll",)
    # At the start of the phase, the finger's joint reference becomes its measured joints
    # (what built up against a contact no longer pushes once the force changes).
    settle: bool = False
    # At the start of the phase, the controller keeps the finger's measured joints as its
    # mark (a pose to come back to, e.g. where a turn started).
    mark: bool = False
    # With mode "hold": the finger's joint reference goes back to its mark (Results D's
    # retract: "move back around the screwdriver to an offset pose").
    to_mark: bool = False

    def __post_init__(self) -> None:
        if self.mode not in SUBASSEMBLIES:
            raise HomError(f"unknown sub-assembly {self.mode!r}; use one of {SUBASSEMBLIES}")
        if self.to_mark and self.mode != "hold":
            raise HomError(f"to_mark moves a held finger's joints; its mode is {self.mode!r}, "
                           "use mode 'hold'")
        object.__setattr__(self, "v_ref", _vec6(self.v_ref, "finger v_ref"))
        if not np.isfinite(self.force):
            raise HomError("finger force must be finite")

    def to_dict(self) -> dict:
        d = {"mode": self.mode, "v_ref": self.v_ref.tolist(), "force": float(self.force),
             "zero_weights": list(self.zero_weights)}
        for flag in ("settle", "mark", "to_mark"):
            if getattr(self, flag):
                d[flag] = True
        return d

    @classmethod
    def from_dict(cls, d: dict) -> FingerCommand:
        return cls(mode=d.get("mode", "hold"), v_ref=d.get("v_ref"),
                   force=float(d.get("force", 0.0)),
                   zero_weights=tuple(d.get("zero_weights", ())),
                   settle=bool(d.get("settle", False)), mark=bool(d.get("mark", False)),
                   to_mark=bool(d.get("to_mark", False)))


HOLD = FingerCommand()


@dataclass(frozen=True)
class Command:
    """The whole command value at one instant (fingers are numbered from 1, thumb first)."""

    fingers: dict[int, FingerCommand] = field(default_factory=dict)
    object_twist: np.ndarray = field(default_factory=lambda: np.zeros(6))
    s: float = 0.0
    palm_twist: np.ndarray = field(default_factory=lambda: np.zeros(6))

    def __post_init__(self) -> None:
        object.__setattr__(self, "object_twist", _vec6(self.object_twist, "object_twist"))
        object.__setattr__(self, "palm_twist", _vec6(self.palm_twist, "palm_twist"))
        if not np.isfinite(self.s):
            raise HomError("s must be finite")

    def finger(self, k: int) -> FingerCommand:
        """Finger ``k``'s command (``hold`` if none is given)."""
        return self.fingers.get(k, HOLD)

    def with_finger(self, k: int, fc: FingerCommand) -> Command:
        fingers = dict(self.fingers)
        fingers[k] = fc
        return replace(self, fingers=fingers)

    def to_dict(self) -> dict:
        return {"fingers": {str(k): v.to_dict() for k, v in sorted(self.fingers.items())},
                "object_twist": self.object_twist.tolist(), "s": float(self.s),
                "palm_twist": self.palm_twist.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> Command:
        fingers = {int(k): FingerCommand.from_dict(v) for k, v in (d.get("fingers") or {}).items()}
        return cls(fingers=fingers, object_twist=d.get("object_twist"), s=float(d.get("s", 0.0)),
                   palm_twist=d.get("palm_twist"))


# Events a phase may wait for; the controller evaluates them on what it observes.
Condition = Callable[["Observation"], bool]


@dataclass
class Observation:
    """What phase conditions see: time in the phase and the controller's estimates."""

    t: float
    t_phase: float
    distances: dict[int, float]
    in_contact: dict[int, bool]
    object_height: float
    # named values (``pinch_angle``, ``facing_3``, ...): a mapping; the controller's
    # computes each group of them when a condition first reads it (hom.sim.observations)
    extra: Mapping[str, float] = field(default_factory=dict)
    object_pose: np.ndarray | None = None  # X_WO (4x4), the object's world pose
    palm_pose: np.ndarray | None = None  # X_WP (4x4), the palm's world pose


@dataclass
class Phase:
    """A command held until ``until`` holds or ``duration`` has passed (whichever first)."""

    name: str
    command: Command
    duration: float = float("inf")
    until: Condition | None = None
    until_name: str = ""

    def done(self, obs: Observation) -> bool:
        if obs.t_phase >= self.duration - 1e-9:
            return True
        return bool(self.until is not None and self.until(obs))


class Timeline:
    """Phases in order; :meth:`command` advances on their conditions and returns the command."""

    def __init__(self, phases: list[Phase], abort: Condition | None = None,
                 abort_name: str = "", abort_from: str | None = None):
        """``abort``: an event that ends the run in whatever phase it holds (a tool that has
        fallen: nothing the remaining phases do can matter), watched from the phase named
        ``abort_from`` on (from the first by default); ``aborted`` then gives its time and
        that phase's name."""
        if not phases:
            raise HomError("a timeline needs at least one phase")
        self.phases = phases
        self.index = 0
        self.t_start = 0.0
        self.transitions: list[tuple[float, str]] = [(0.0, phases[0].name)]
        self.abort = abort
        self.abort_name = abort_name
        names = [p.name for p in phases]
        if abort_from is not None and abort_from not in names:
            raise HomError(f"abort_from names no phase of the timeline: {abort_from!r}")
        self._abort_index = 0 if abort_from is None else names.index(abort_from)
        self.aborted: tuple[float, str] | None = None

    @property
    def phase(self) -> Phase:
        return self.phases[self.index]

    @property
    def finished(self) -> bool:
        """The last phase is done, or the run was aborted."""
        return self.aborted is not None or (self.index >= len(self.phases) - 1
                                            and self._last_done)

    _last_done = False

    def update(self, obs_fn: Callable[[float], Observation], t: float) -> Command:
        """Advance through finished phases at time ``t``; return the current command."""
        while True:
            obs = obs_fn(t - self.t_start)
            if (self.aborted is None and self.abort is not None
                    and self.index >= self._abort_index and self.abort(obs)):
                self.aborted = (t, self.phase.name)
            if self.aborted is not None:
                break
            if not self.phase.done(obs):
                break
            if self.index == len(self.phases) - 1:
                self._last_done = True
                break
            self.index += 1
            self.t_start = t
            self.transitions.append((t, self.phase.name))
        return self.phase.command

    @property
    def total_duration(self) -> float:
        """The sum of phase durations (infinite if any phase waits only on an event)."""
        return float(sum(p.duration for p in self.phases))
