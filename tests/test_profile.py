"""hom run --profile: the parts of the wall time add up to it."""

from __future__ import annotations

import numpy as np
import pytest

from hom.experiments.common import format_profile, profile_summary
from hom.sim.controller import StepLog


def test_profile_parts_add_up_to_the_wall():
    rng = np.random.default_rng(0)
    log = []
    for i in range(50):
        w = rng.uniform(0, 2e-4)
        wg = rng.uniform(0, w)
        patch = rng.uniform(0, 3e-4)
        gcf = patch + wg + rng.uniform(0, 2e-4)
        solve = rng.uniform(0, 1e-4)
        upd = gcf + solve + (w - wg) + rng.uniform(0, 3e-4)
        log.append(StepLog(t=i * 0.002, phase="p", q=np.zeros(1), v=np.zeros(1),
                           theta_ref=np.zeros(1), u_ref=np.zeros(1), gcf_s=gcf, patch_s=patch,
                           witness_s=w, witness_gcf_s=wg, solve_s=solve, update_s=upd,
                           witness_fallbacks=i // 10))
    wall = 0.1
    p = profile_summary(log, wall)
    parts = ("simulation_s", "contact_patches_s", "witness_queries_s",
             "estimation_and_frames_s", "planner_s", "controller_other_s")
    assert sum(p[k] for k in parts) == pytest.approx(wall, abs=1e-2)
    assert p["controller_s"] == pytest.approx(sum(x.update_s for x in log), abs=1e-3)
    assert p["witness_fallbacks"] == 4  # cumulative: the last update's count
    text = format_profile(p)
    assert "centres of pressure" in text and "witness pairs" in text
    assert "left to Drake's query: 4" in text
