"""Command timelines on disk: recorded teleoperation sessions and exported experiments.

A recording is a YAML file (``yaml.safe_dump``)::

    format: hom-timeline
    version: 1
    hand: custom_a            # a hand name or a config path
    object: {name: cylinder, radius: 0.015, ...}
    setup: {align_object_to_pinch: null, watch_fingers: []}
    phases:
      - {name: teleop_000, duration: 0.25, command: {...Command.to_dict()...}}
      - ...

Every phase has a finite duration, so a recording replays as a plain :class:`Timeline`
(the paper's Methods E teleoperation commands, eq. 1 order for ``v_ref``; SI units). A
teleoperation session is the sequence of ``(t, command)`` changes it saw; a scripted
experiment's phases that ended on an event are stored with the duration they actually
took (from ``Timeline.transitions``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from hom.commands import Command, Phase, Timeline
from hom.errors import HomError
from hom.objects.cylinder import CylinderSpec

FORMAT = "hom-timeline"
VERSION = 1
OBJECTS = ("cylinder", "screwdriver")


def _object_class(kind: str):
    if kind == "cylinder":
        return CylinderSpec
    if kind == "screwdriver":
        from hom.objects.screwdriver import ScrewdriverSpec

        return ScrewdriverSpec
    raise HomError(f"unknown object {kind!r}; known: {', '.join(OBJECTS)}")


def object_spec(name: str | dict | None):
    """The object a recording (or ``--object``) names: a name, or a dict of its parameters."""
    if name is None:
        return CylinderSpec()
    if isinstance(name, dict):
        d = dict(name)
        cls = _object_class(str(d.pop("name", "cylinder")))
        try:
            return cls(**d)
        except TypeError as e:
            raise HomError(f"bad object description {name!r}: {e}") from None
    return _object_class(str(name))()


def object_dict(spec) -> dict:
    return spec.to_dict()


@dataclass
class Recording:
    """A replayable timeline with what it needs to be replayed (hand, object, set-up)."""

    hand: str
    phases: list[Phase]
    object: dict = field(default_factory=lambda: object_dict(CylinderSpec()))
    align_object_to_pinch: tuple[int, int] | None = None
    watch_fingers: tuple[int, ...] = ()
    meta: dict = field(default_factory=dict)

    def timeline(self) -> Timeline:
        """A fresh :class:`Timeline` of the recorded phases (new each call)."""
        return Timeline([Phase(p.name, p.command, p.duration) for p in self.phases])

    @property
    def duration(self) -> float:
        return float(sum(p.duration for p in self.phases))

    def to_dict(self) -> dict:
        return {
            "format": FORMAT, "version": VERSION, "hand": self.hand, "object": self.object,
            "setup": {"align_object_to_pinch": (list(self.align_object_to_pinch)
                                                if self.align_object_to_pinch else None),
                      "watch_fingers": list(self.watch_fingers)},
            "meta": self.meta,
            "phases": [{"name": p.name, "duration": float(p.duration),
                        "command": p.command.to_dict()} for p in self.phases],
        }


def save_recording(path: Path | str, rec: Recording) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(rec.to_dict(), sort_keys=False, default_flow_style=None))
    return path


def load_recording(path: Path | str) -> Recording:
    """Read a recording; malformed files raise :class:`HomError` naming what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise HomError(f"{path}: no such recording")
    try:
        d = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise HomError(f"{path}: not YAML ({str(e).splitlines()[0]})") from None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise HomError(f"{path}: not a hom timeline (expected 'format: {FORMAT}')")
    if int(d.get("version", 0)) != VERSION:
        raise HomError(f"{path}: timeline version {d.get('version')} (this hom reads {VERSION})")
    if not d.get("hand"):
        raise HomError(f"{path}: no 'hand'")
    phases = []
    for i, p in enumerate(d.get("phases") or []):
        try:
            dur = float(p["duration"])
            cmd = Command.from_dict(p.get("command") or {})
        except (KeyError, TypeError, ValueError) as e:
            raise HomError(f"{path}: phase {i}: {e}") from None
        if not (math.isfinite(dur) and dur >= 0.0):
            raise HomError(f"{path}: phase {i}: duration must be finite and >= 0, got {dur}")
        phases.append(Phase(str(p.get("name", f"phase_{i:03d}")), cmd, dur))
    if not phases:
        raise HomError(f"{path}: no phases")
    setup = d.get("setup") or {}
    pair = setup.get("align_object_to_pinch")
    object_spec(d.get("object"))  # validate
    return Recording(hand=str(d["hand"]), phases=phases,
                     object=d.get("object") or object_dict(CylinderSpec()),
                     align_object_to_pinch=tuple(int(k) for k in pair) if pair else None,
                     watch_fingers=tuple(int(k) for k in setup.get("watch_fingers") or ()),
                     meta=d.get("meta") or {})


def phases_from_changes(changes: list[tuple[float, str, Command]], t_end: float) -> list[Phase]:
    """A session's ``(t, name, command)`` changes up to ``t_end`` as phases with durations.

    Change ``i`` holds from ``t_i`` until ``t_{i+1}`` (the last one until ``t_end``);
    changes at or after ``t_end`` are dropped.
    """
    kept = [c for c in changes if c[0] < t_end - 1e-12] or changes[:1]
    phases = []
    for i, (t, name, cmd) in enumerate(kept):
        t_next = kept[i + 1][0] if i + 1 < len(kept) else t_end
        phases.append(Phase(name, cmd, max(0.0, t_next - t)))
    return phases


def phases_as_run(timeline: Timeline, t_end: float | None = None) -> list[Phase]:
    """A timeline's phases with finite durations, as replayable phases.

    Without ``t_end`` the timeline is taken as written: every phase must have a finite
    duration and no event condition. With ``t_end`` (the simulated time a run reached), the
    phases get the durations they took in that run (``timeline.transitions``; the last
    reached phase lasts until ``t_end``); phases never reached are dropped.
    """
    if t_end is None:
        for p in timeline.phases:
            if p.until is not None or not math.isfinite(p.duration):
                raise HomError(f"phase {p.name!r} ends on an event ({p.until_name or 'until'}) "
                               "or never; run the timeline and pass the time it reached")
        return [Phase(p.name, p.command, p.duration) for p in timeline.phases]
    tr = timeline.transitions
    out = []
    for i, (t, name) in enumerate(tr):
        p = timeline.phases[i]
        if p.name != name:
            raise HomError(f"timeline transitions do not match its phases ({name} vs {p.name})")
        t_next = tr[i + 1][0] if i + 1 < len(tr) else min(t_end, t + p.duration)
        out.append(Phase(p.name, p.command, max(0.0, t_next - t)))
    return out
