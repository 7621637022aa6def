"""Experiment 4 end to end: the pick (short, default suite) and the whole run (slow)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from hom.commands import Timeline
from hom.experiments import screwdriver as S
from hom.hands.search import load_hand
from hom.sim.runner import advance, build_run


def _timeline(hand: str):
    cfg, sd, _, tl = S.prepare(load_hand(hand))
    return cfg, sd, tl


def test_wuji_picks_the_screwdriver_off_its_rest(hands_dir):
    """Fingers 1 and 3 close, squeeze and the palm lifts: the tool leaves the rest, held."""
    cfg, sd, tl = _timeline("wuji")
    names = [p.name for p in tl.phases]
    phases = tl.phases[: names.index("lift") + 1]
    lift = phases[-1]
    phases[-1] = type(lift)(lift.name, lift.command, 1.0)  # 30 mm of the lift
    short = Timeline(phases)
    r = build_run(cfg, short, obj=sd, observe_tool_axis=True)
    try:
        advance(r, short.total_duration, progress=False)
        log = r.controller.log
    finally:
        r.close()
    assert [n for _, n in short.transitions][:4] == ["settle", "close", "squeeze", "grip"]
    end = log[-1]
    assert all(end.contact.get(k) for k in S.PAIR)
    rest_low = sd.rest_pose(0.0).translation()[2]
    low = sd.lowest_point_z(end.object_pose)
    assert low > sd.height + 0.010, (low, rest_low)  # lifted clear of the rest
    assert np.isfinite(end.q).all()


def _assert_issue_checks(res) -> None:
    """Issue 8's checks on a run's result, and finger 2 still on the cap at the end of every
    release (at least three)."""
    m = res.metrics
    assert m["picked"] and m["loaded_tilt_deg"] <= 10.0 and m["tip_on_table"] >= 0.9, m
    assert m["turn_cycles"] >= 3 and m["turned_deg"] >= 90.0 and not m["dropped"], m
    assert res.success
    released = [p for p in m["phases"] if p["phase"].startswith("release_")]
    assert len(released) >= 3 and all(p["contact"]["2"] for p in released), released


def _run(tmp_path_factory, hand: str):
    """The screwdriver run on ``hand`` and its folder."""
    out = tmp_path_factory.mktemp(f"screwdriver-{hand}")
    return S.run(load_hand(hand), out, progress=False), out


def _vendor_run(tmp_path_factory, hand: str):
    """:func:`_run` on a vendor hand (skipped without the hand data)."""
    from conftest import vendor_hands_dir

    d = vendor_hands_dir()
    if d is None:
        pytest.skip("vendor hand data not found (HOM_HAND_PATH)")
    os.environ.setdefault("HOM_HAND_PATH", str(d))  # as the hands_dir fixture does
    return _run(tmp_path_factory, hand)


@pytest.fixture(scope="module")
def wuji_full(tmp_path_factory):
    return _vendor_run(tmp_path_factory, "wuji")


@pytest.mark.slow
def test_wuji_screwdriver_picked_and_lowered(wuji_full):
    """The pick, the load upright (measured 0.03 deg: the palm turns the tool upright across
    the pinch axis, then, gripped, about any axis), the descent to the table, the files."""
    res, out = wuji_full
    m = res.metrics
    assert (out / "animation.html").is_file() and (out / "screwdriver-snapshots.png").is_file()
    assert m["picked"], m
    assert m["loaded_tilt_deg"] < 2.0, m
    names = [n for _, n in m["transitions"]]
    assert "press" in names and "turn_1" in names


@pytest.mark.slow
def test_wuji_screwdriver_meets_the_issue_checks(wuji_full):
    """Issue 8's checks on wuji (measured 0.03 deg, 1.0, 4 cycles, 99.9 deg), finger 2 on the
    cap at the end of every release."""
    res, _ = wuji_full
    _assert_issue_checks(res)


@pytest.fixture(scope="module")
def custom_a_full(tmp_path_factory):
    return _run(tmp_path_factory, "custom_a")


@pytest.mark.slow
def test_custom_a_screwdriver_meets_the_issue_checks(custom_a_full):
    """custom_a picks, loads and wields the tool (issue 8's checks; measured 0.12 deg, 1.0,
    4 cycles, 99.9 deg), finger 2 pressing the cap whenever fingers 1 and 3 have let go."""
    res, out = custom_a_full
    m = res.metrics
    _assert_issue_checks(res)
    assert m["pregrasp"]["hang_tilt_deg"] < 10.0  # the level pinch axis


@pytest.fixture(scope="module")
def custom_b_full(tmp_path_factory):
    return _run(tmp_path_factory, "custom_b")


@pytest.mark.slow
def test_custom_b_screwdriver_meets_the_issue_checks(custom_b_full):
    """custom_b picks, loads and wields the tool (issue 8's checks; measured 0.05 deg, 1.0,
    4 cycles, 92.2 deg): the palm turned 32 deg about the pinch axis once the tool hangs,
    finger 2 on the cap's flat top (its pregrasp 1.6 mm off the centre) and still touching
    it in every release."""
    res, _ = custom_b_full
    m = res.metrics
    assert m["pregrasp"]["cap_offset_mm"] < 3.0, m["pregrasp"]
    _assert_issue_checks(res)


@pytest.fixture(scope="module")
def orca_full(tmp_path_factory):
    return _vendor_run(tmp_path_factory, "orca_v2")


@pytest.mark.slow
def test_orca_v2_loads_the_screwdriver_and_keeps_it_through_the_wield(orca_full):
    """orca_v2's pinch is oblique (the tool predicted to hang 28 deg from it): the palm turn
    holds it at SWING_DEPTH, and the tool is loaded upright (measured 1.3 deg) and stays on
    the table and in the hand through every release (before, it fell out of the loosest
    pinch in the palm turn). Its index, going with the cap, drifts more than MARK_DRIFT in
    every turn and goes back to its first turn's joints before the next (restore_k)."""
    res, _ = orca_full
    m = res.metrics
    assert m["pregrasp"]["hang_tilt_deg"] > S.OBLIQUE_HANG_DEG, m["pregrasp"]
    assert m["picked"] and m["loaded_tilt_deg"] <= 10.0 and m["tip_on_table"] >= 0.9, m
    assert not m["dropped"] and m["stopped"] is None, m
    assert set(m["turns"]) == {f"turn_{i}" for i in range(1, S.CYCLES + 1)}
    restores = {p["phase"]: p["t"][1] - p["t"][0] for p in m["phases"]
                if p["phase"].startswith("restore_")}
    assert len(restores) == S.CYCLES - 1 and min(restores.values()) > 0.1, restores
    stalled = [v for v in m["turns"].values() if v["ended"] == "stalled"]
    assert all(v["at_limit_end"] for v in stalled), m["turns"]


@pytest.mark.slow
def test_orca_v2_screwdriver_meets_the_issue_checks(orca_full):
    """Issue 8's checks on orca_v2 (measured 1.29 deg, 1.0, 4 cycles, 93.5 deg): its oblique
    pinch turns at OBLIQUE_TURN_DEPTH after a first regrasp OBLIQUE_REGRASP_BACK_DEG back."""
    res, _ = orca_full
    _assert_issue_checks(res)
