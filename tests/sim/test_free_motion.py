"""A short end-to-end simulation of experiment 1 (kept in the default suite)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hom.experiments import free_motion
from hom.hands.search import load_hand


@pytest.mark.parametrize("hand", ["wuji"])
def test_free_motion_short(tmp_path: Path, hands_dir, hand: str, monkeypatch):
    # Shorter steps than the experiment (0.15 s halves): the same checks must hold.
    monkeypatch.setattr(free_motion, "HALF_S", 0.15)
    monkeypatch.setattr(free_motion, "REST_S", 0.05)
    res = free_motion.run(load_hand(hand), tmp_path, progress=False)
    d = json.loads((tmp_path / "result.json").read_text())
    assert d["success"], d["notes"]
    assert d["metrics"]["min_clearance_m"] > 0
    assert set(d["metrics"]["rmse_ratio"]) == {"wx", "wy", "wz", "vx", "vy", "vz"}
    # The stepped axes the finger can follow cleanly (flexion, approach) track to within 70%.
    assert d["metrics"]["rmse_ratio"]["vx"] < 0.7
    assert d["real_time_factor"] == pytest.approx(d["sim_time_s"] / d["wall_time_s"], rel=1e-2)
    tr = np.load(tmp_path / "trajectory.npz")
    assert tr["v_ref"].shape == tr["v_meas"].shape and tr["v_ref"].shape[1] == 6
    assert np.isfinite(tr["q"]).all()
    assert (tmp_path / "free-motion.png").stat().st_size > 10_000
    assert res.sim_time_s == pytest.approx(free_motion.timeline().total_duration)
