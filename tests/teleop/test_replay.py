"""Record a teleop session, replay it twice (in-process and `hom replay`): identical."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hom.commands import Command, Phase, Timeline
from hom.errors import HomError
from hom.recording import (
    Recording,
    load_recording,
    phases_as_run,
    save_recording,
)


def test_record_then_replay_twice_identical(meshcat, tmp_path: Path):
    from hom.hands.search import load_hand
    from hom.replay import replay_file, trajectory_arrays, trajectory_hash
    from hom.teleop.session import TeleopSession

    meshcat.DeleteAddedControls()
    s = TeleopSession(load_hand("custom_a"), meshcat, realtime_rate=0.0, log=print)
    s.serve(0.1)
    meshcat.SetSliderValue("F2 index mode 0-4", 1)
    meshcat.SetSliderValue("F2 index sep [mm/s]", 20.0)
    s.serve(0.25)
    meshcat.SetSliderValue("F2 index sep [mm/s]", 0.0)
    meshcat.SetSliderValue("F2 index roll_y [deg/s]", 40.0)
    meshcat.SetSliderValue("palm vz [mm/s]", 10.0)
    s.serve(0.4)
    path = s.save(tmp_path / "session.yaml")
    live = trajectory_arrays(s.run.controller.log)
    s.close()
    rec = load_recording(path)
    assert rec.hand == "custom_a" and len(rec.phases) == 3
    assert rec.duration == pytest.approx(0.4)

    r1 = replay_file(path, tmp_path / "a", progress=False)
    p = subprocess.run([sys.executable, "-m", "hom.cli", "replay", str(path), "--out",
                        str(tmp_path / "b"), "--quiet"], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    assert r1.success and r1.sim_time_s == pytest.approx(0.4)
    a = json.loads((tmp_path / "a" / "result.json").read_text())
    b = json.loads((tmp_path / "b" / "result.json").read_text())
    assert a["experiment"] == "replay" and a["success"] and b["success"]
    assert a["metrics"] == b["metrics"]
    ta, tb = np.load(tmp_path / "a" / "trajectory.npz"), np.load(tmp_path / "b" / "trajectory.npz")
    assert set(ta.files) == set(tb.files)
    for k in ta.files:
        np.testing.assert_array_equal(ta[k], tb[k], err_msg=k)
    # The replay is the live session, sample for sample.
    assert a["metrics"]["trajectory_sha256"] == trajectory_hash(live)
    np.testing.assert_array_equal(ta["q"], live["q"])
    assert ta["t"].size == 200 and (tmp_path / "a" / "replay.png").stat().st_size > 10_000
    assert a["metrics"]["finger2"]["mean_relative_twist"][1] > 0.0  # rolled +roll_y


def test_scripted_timeline_exports_with_actual_durations(tmp_path: Path):
    from hom.experiments import free_motion

    tl = free_motion.timeline()
    rec = Recording("custom_a", phases_as_run(tl), watch_fingers=(2,))
    back = load_recording(save_recording(tmp_path / "fm.yaml", rec))
    assert [p.name for p in back.phases] == [p.name for p in tl.phases]
    assert back.duration == pytest.approx(tl.total_duration)
    assert all(a.command.to_dict() == b.command.to_dict() for a, b in zip(back.phases, tl.phases,
                                                                          strict=True))
    assert back.watch_fingers == (2,)
    # An event phase is stored with the duration it took in the run.
    ev = Timeline([Phase("wait", Command(), 1.0, until=lambda o: o.object_height > 0.5),
                   Phase("go", Command(s=0.1), 0.3), Phase("never", Command(), 0.2)])
    for t in np.round(np.arange(0, 60) * 0.002, 6):
        ev.update(lambda tp, t=t: _obs(tp, 1.0 if t >= 0.05 else 0.0), t)
    with pytest.raises(HomError, match="ends on an event"):
        phases_as_run(ev)
    ph = phases_as_run(ev, t_end=0.12)
    assert [p.name for p in ph] == ["wait", "go"]
    assert [p.duration for p in ph] == pytest.approx([0.05, 0.07])


def _obs(tp, h):
    from hom.commands import Observation

    return Observation(t=0.0, t_phase=tp, distances={}, in_contact={}, object_height=h)


def test_bad_recordings_are_clear_errors(tmp_path: Path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: something-else\n")
    with pytest.raises(HomError, match="not a hom timeline"):
        load_recording(bad)
    bad.write_text("format: hom-timeline\nversion: 1\nhand: custom_a\nphases:\n"
                   "  - {name: a, duration: .inf, command: {}}\n")
    with pytest.raises(HomError, match="finite"):
        load_recording(bad)
    bad.write_text("format: hom-timeline\nversion: 1\nhand: custom_a\nobject: {name: cube}\n"
                   "phases:\n  - {name: a, duration: 1, command: {}}\n")
    with pytest.raises(HomError, match="unknown object"):
        load_recording(bad)
    p = subprocess.run([sys.executable, "-m", "hom.cli", "replay", str(tmp_path / "none.yaml")],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "no such recording" in p.stderr and "Traceback" not in p.stderr
