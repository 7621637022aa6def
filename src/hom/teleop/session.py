"""``hom teleop``: the simulation driven live from Meshcat sliders (paper Methods E).

The loop advances the simulator in short chunks of sim time (real time, or as fast as it
can), and between chunks reads the sliders and buttons: the slider values become the
:class:`LiveTimeline`'s command, which the controller picks up at its next 2 ms update.
Buttons: pause/resume, reset (a fresh run from the pregrasp; the recording restarts),
record (save the session since the last reset as a replayable timeline file), and zero
sliders. A step that raises (a numerical failure, say) is reported in the terminal and
pauses the session; the server keeps serving and Reset starts over.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from hom.commands import Command
from hom.hands.config import HandConfig
from hom.objects.cylinder import CylinderSpec
from hom.recording import Recording, object_dict, save_recording
from hom.sim.runner import Run, build_run
from hom.teleop.live import LiveTimeline
from hom.teleop.sliders import MODE_LEGEND, command_from_values, slider_set
from hom.teleop.viz import visualizer_hook

PAUSE = "Pause / resume"
RESET = "Reset"
RECORD = "Record (save session)"
ZERO = "Zero sliders"
BUTTONS = (PAUSE, RESET, RECORD, ZERO)

def hand_reference(config: HandConfig) -> str:
    """How a recording names the hand: its builtin name, else its config's absolute path."""
    from hom.hands.search import builtin_hand_names, load_hand

    if config.name in builtin_hand_names():
        try:
            if load_hand(config.name).path.resolve() == Path(config.path).resolve():
                return config.name
        except Exception:  # noqa: BLE001 - fall back to the path
            pass
    return str(Path(config.path).resolve())


class TeleopSession:
    """One hand and object in Meshcat with the paper's slider set."""

    def __init__(self, config: HandConfig, meshcat, *, obj=None,
                 hand_path: list[str] | None = None, record_path: Path | None = None,
                 record_dir: Path = Path("recordings"), chunk: float = 0.01,
                 realtime_rate: float = 1.0, log: Callable[[str], None] | None = None):
        self.config = config
        self.meshcat = meshcat
        self.obj = obj or CylinderSpec()
        self.hand_path = hand_path
        self.record_path = Path(record_path) if record_path else None
        self.record_dir = Path(record_dir)
        self.chunk = chunk
        self.realtime_rate = realtime_rate
        self.log = log or (lambda s: print(s, file=sys.stderr, flush=True))
        self.sliders = slider_set([f.name for f in config.fingers])
        self.n_fingers = len(config.fingers)
        self.paused = False
        self.errors: list[str] = []
        self.saved: list[Path] = []
        self.run: Run | None = None
        self.timeline: LiveTimeline | None = None
        self._add_controls()
        self._clicks = {b: meshcat.GetButtonClicks(b) for b in BUTTONS}
        self.reset()
        self._aim_camera()

    def _aim_camera(self) -> None:
        """Look at the object from the front-right, a hand's length away."""
        from hom.sim.scene import object_pose_on_table

        p = object_pose_on_table(self.obj).translation()
        self.meshcat.SetCameraPose(p + np.array([0.28, -0.30, 0.18]), p)

    # ------------------------------------------------------------------ controls
    def _add_controls(self) -> None:
        m = self.meshcat
        m.AddButton(PAUSE, "Space")
        m.AddButton(RESET)
        m.AddButton(RECORD)
        m.AddButton(ZERO)
        m.AddButton(MODE_LEGEND)  # a label: Meshcat has no drop-down or text widget
        for s in self.sliders:
            m.AddSlider(s.name, s.lo, s.hi, s.step, s.value)

    def slider_values(self) -> list[float]:
        return [self.meshcat.GetSliderValue(s.name) for s in self.sliders]

    def read_command(self) -> Command:
        """The command the sliders show, in SI units."""
        return command_from_values(self.slider_values(), self.n_fingers)

    def zero_sliders(self) -> None:
        for s in self.sliders:
            self.meshcat.SetSliderValue(s.name, s.value)

    def _new_clicks(self, name: str) -> int:
        c = self.meshcat.GetButtonClicks(name)
        n, self._clicks[name] = c - self._clicks[name], c
        return n

    def poll(self) -> None:
        """Handle button clicks and pass the sliders' command to the live timeline."""
        if self._new_clicks(PAUSE) % 2:
            self.paused = not self.paused
            self.log(f"teleop: {'paused' if self.paused else 'running'} at t={self.t:.3f} s")
        if self._new_clicks(ZERO):
            self.zero_sliders()
        if self._new_clicks(RECORD):
            self.save()
        if self._new_clicks(RESET):
            self.reset()
        try:
            self.timeline.set_command(self.read_command())
        except Exception as e:  # noqa: BLE001 - a bad value must not stop the session
            self._report("reading the sliders", e)

    # ------------------------------------------------------------------ the run
    @property
    def t(self) -> float:
        return float(self.run.simulator.get_context().get_time()) if self.run else 0.0

    def reset(self) -> None:
        """A fresh run from the pregrasp with a fresh (empty) recording."""
        if self.run is not None:
            # (Closed, the run lets go of its diagram: hom.sim.runner.Run.close. Resets once
            # kept every replaced run, +13 MB each, for fear of stale pydrake wrappers; their
            # cause is handled in hom.sim.lifetime.)
            self.run.close()
        self.timeline = LiveTimeline(self.read_command())
        self.run = build_run(self.config, self.timeline, obj=self.obj,
                             hand_path=self.hand_path, extra=visualizer_hook(self.meshcat))
        self.run.simulator.set_target_realtime_rate(self.realtime_rate)
        self.log(f"teleop: reset ({self.config.name}, t=0)")

    def _report(self, what: str, e: Exception) -> None:
        import os
        import traceback

        msg = f"teleop: {what} failed at t={self.t:.3f} s: {type(e).__name__}: {e}"
        if os.environ.get("HOM_DEBUG"):
            msg += "\n" + traceback.format_exc()
        self.errors.append(msg)
        self.log(msg + " -- paused; press Reset (or Pause to retry)")
        self.paused = True

    def step(self, until: float | None = None) -> float:
        """Poll once and, unless paused, advance one chunk (not past ``until``); return the
        sim time advanced."""
        self.poll()
        if self.paused:
            time.sleep(0.03)
            return 0.0
        t0 = self.t
        # On a grid of whole microseconds: accumulated float error must not slip a
        # controller update into a chunk (a replay advances to the same times).
        target = round(t0 + self.chunk if until is None else min(t0 + self.chunk, until), 6)
        try:
            self.run.simulator.AdvanceTo(target)
        except Exception as e:  # noqa: BLE001 - keep serving through bad moments
            self._report("a simulation step", e)
        return self.t - t0

    def serve(self, duration: float | None = None, status_every: float = 5.0) -> None:
        """Run until ``duration`` of sim time has passed (forever if None) or Ctrl-C."""
        wall0, sim0, last = time.perf_counter(), 0.0, time.perf_counter()
        advanced = 0.0
        while duration is None or self.t < duration - 1e-9:
            advanced += self.step(duration)
            now = time.perf_counter()
            if now - last >= status_every:
                rtf = (advanced - sim0) / (now - last)
                self.log(f"teleop: t={self.t:7.2f} s  rtf {rtf:.2f}"
                         f"{'  (paused)' if self.paused else ''}")
                last, sim0 = now, advanced
            if duration is not None and self.paused and self.errors:
                break  # scripted runs do not wait for a person to press Reset
        self.wall_s = time.perf_counter() - wall0

    # ------------------------------------------------------------------ recording
    def recording(self) -> Recording:
        """The session since the last reset as a replayable timeline."""
        return Recording(hand=hand_reference(self.config),
                         phases=self.timeline.recorded_phases(self.t),
                         object=object_dict(self.obj),
                         meta={"source": "hom teleop", "sim_time_s": self.t})

    def save(self, path: Path | None = None) -> Path:
        if path is None:
            path = self.record_path or (
                self.record_dir / time.strftime("teleop-%Y%m%d-%H%M%S.yaml"))
        p = save_recording(path, self.recording())
        self.saved.append(p)
        self.log(f"teleop: recorded {len(self.timeline.changes)} command changes, "
                 f"{self.t:.3f} s -> {p}")
        return p

    def close(self) -> None:
        if self.run is not None:
            self.run.close()
