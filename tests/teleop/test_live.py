"""The live timeline, the sliders' units, and a scripted driver setting sliders in Meshcat."""

from __future__ import annotations

import numpy as np
import pytest

from hom.commands import Command, FingerCommand, Timeline
from hom.teleop.live import LiveTimeline
from hom.teleop.sliders import command_from_values, slider_set

from .conftest import click

F2 = "F2 index"


def test_slider_units_to_si():
    sl = slider_set(["thumb", "index", "middle"])
    assert len(sl) == 8 * 3 + 6 + 1 + 6
    vals = {s.name: 0.0 for s in sl}
    vals["F1 thumb mode 0-4"] = 2.0  # pinch
    vals["F1 thumb force [mm pen.]"] = 12.0
    vals["F1 thumb spin [deg/s]"] = 40.0
    vals["F1 thumb sep [mm/s]"] = 20.0
    vals["F3 middle slide_z [mm/s]"] = -5.0  # finger 3 in hold: ignored
    vals["object wz [deg/s]"] = -90.0
    vals["s pusher [deg/s]"] = 30.0
    vals["palm vz [mm/s]"] = 10.0
    cmd = command_from_values([vals[s.name] for s in sl], 3)
    f1 = cmd.finger(1)
    assert f1.mode == "pinch" and f1.force == pytest.approx(0.012)
    np.testing.assert_allclose(f1.v_ref, [np.deg2rad(40), 0, 0, 0.02, 0, 0])
    assert set(cmd.fingers) == {1}
    np.testing.assert_allclose(cmd.object_twist, [0, 0, -np.pi / 2, 0, 0, 0])
    assert cmd.s == pytest.approx(np.deg2rad(30))
    np.testing.assert_allclose(cmd.palm_twist, [0, 0, 0, 0, 0, 0.01])
    with pytest.raises(ValueError):
        command_from_values([0.0] * 5, 3)


def test_live_timeline_records_changes_that_replay_identically():
    a = Command(fingers={2: FingerCommand("free", v_ref=[0, 0, 0, 0.02, 0, 0])})
    b = Command(palm_twist=[0, 0, 0, 0, 0, 0.01])
    live = LiveTimeline()
    live.set_command(a)  # before the first update: replaces the initial command
    assert not live.set_command(Command(fingers={2: FingerCommand(
        "free", v_ref=[0, 0, 0, 0.02, 0, 0])}))  # equal values: no change
    times = np.round(np.arange(0, 100) * 0.002, 6)
    seen = []
    for t in times:
        if t == 0.1:
            live.set_command(b)
        if t == 0.15:
            live.set_command(Command())
        seen.append(live.update(None, t).to_dict())
    assert [n for _, n in live.transitions] == ["teleop_000", "teleop_001", "teleop_002"]
    assert [t for t, _ in live.transitions] == [0.0, 0.1, 0.15]
    phases = live.recorded_phases(0.2)
    assert [p.duration for p in phases] == pytest.approx([0.1, 0.05, 0.05])
    tl = Timeline(phases)
    replayed = [tl.update(lambda tp: _obs(tp), t).to_dict() for t in times]
    assert replayed == seen
    assert not tl.finished and not live.finished and live.total_duration == float("inf")


def _obs(tp):
    from hom.commands import Observation

    return Observation(t=0.0, t_phase=tp, distances={}, in_contact={}, object_height=0.0)


@pytest.fixture
def session(meshcat):
    from hom.hands.search import load_hand
    from hom.teleop.session import TeleopSession

    meshcat.DeleteAddedControls()
    s = TeleopSession(load_hand("custom_a"), meshcat, realtime_rate=0.0, log=lambda m: None)
    yield s
    s.close()


def _mean_meas(session, k: int, t_from: float) -> np.ndarray:
    rows = [r.v_meas[k] for r in session.run.controller.log if r.t >= t_from and k in r.v_meas]
    return np.mean(rows, axis=0)


def test_scripted_driver_moves_finger_as_commanded(session, meshcat):
    m = meshcat
    session.serve(0.1)
    q0 = session.run.controller.log[-1].q.copy()
    m.SetSliderValue(f"{F2} mode 0-4", 1)  # free
    m.SetSliderValue(f"{F2} slide_y [mm/s]", 20.0)
    session.serve(0.35)
    v = _mean_meas(session, 2, 0.2)
    assert v[4] == pytest.approx(0.020, rel=0.25)  # slide_y follows
    assert np.abs(v[[3, 5]]).max() < 0.005  # sep, slide_z stay near zero
    m.SetSliderValue(f"{F2} slide_y [mm/s]", 0.0)
    m.SetSliderValue(f"{F2} spin [deg/s]", -40.0)
    t1 = session.t
    session.serve(t1 + 0.25)
    v = _mean_meas(session, 2, t1 + 0.1)
    assert v[0] == pytest.approx(-np.deg2rad(40), rel=0.25)
    # Fingers 1 and 3 were held: no references, joints where they were.
    log = session.run.controller.log
    assert all(1 not in r.v_ref and 3 not in r.v_ref for r in log)
    idx = np.r_[session.run.sim.fingers[0].q_idx, session.run.sim.fingers[2].q_idx]
    assert np.abs(log[-1].q[idx] - q0[idx]).max() < 0.01
    assert session.errors == []


def test_buttons_and_bad_moments(session, meshcat, tmp_path, monkeypatch):
    m = meshcat
    session.record_path = tmp_path / "rec.yaml"
    # A finger driven into its joint limits (backing off at 50 mm/s) keeps running.
    m.SetSliderValue(f"{F2} mode 0-4", 1)
    m.SetSliderValue(f"{F2} sep [mm/s]", -50.0)
    session.serve(0.4)
    assert session.errors == [] and session.t == pytest.approx(0.4)
    click(m, "Pause / resume")
    t = session.t
    for _ in range(3):
        session.step()
    assert session.paused and session.t == t
    click(m, "Pause / resume")
    session.step()
    assert not session.paused and session.t > t
    click(m, "Record (save session)")
    session.step()
    assert session.saved and session.saved[-1].is_file()
    # A step that raises is reported, pauses the session, and Reset starts over.
    def boom(obs_fn, t):
        raise FloatingPointError("injected")

    monkeypatch.setattr(session.timeline, "update", boom)
    session.step()
    assert session.paused and "injected" in session.errors[-1]
    click(m, "Reset")
    click(m, "Pause / resume")
    session.step()
    assert session.t == pytest.approx(session.chunk) and not session.paused
    click(m, "Zero sliders")
    session.step()
    assert m.GetSliderValue(f"{F2} sep [mm/s]") == 0.0


def test_a_reset_frees_the_replaced_run(session):
    """Resets once kept every replaced run (diagram, Meshcat visualizer and all) for the life
    of the process; closed, a replaced run's diagram goes."""
    import gc
    import weakref

    session.serve(0.05)
    old = session.run
    parts = [weakref.ref(o) for o in (old.diagram, old.simulator, old.sim.plant)]
    session.reset()
    assert session.run is not old and old.closed and session.t == 0.0
    del old
    gc.collect()
    assert [p() for p in parts] == [None] * len(parts)
    session.serve(0.05)  # the new run simulates
    assert session.errors == [] and session.t == pytest.approx(0.05)
