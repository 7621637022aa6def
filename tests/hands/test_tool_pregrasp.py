"""The pregrasp across a lying tool: pinch distances, antipodal normals, clearances, cache."""

from __future__ import annotations

import time

import numpy as np
import pytest

from hom.errors import HomError
from hom.experiments.screwdriver import request, spec
from hom.hands.search import load_hand
from hom.hands.tool_pregrasp import ToolPinchRequest, solve_tool_pregrasp, tool_pregrasp


@pytest.fixture(scope="module")
def solved():
    cfg = load_hand("custom_a")
    sd = spec()
    return cfg, sd, solve_tool_pregrasp(cfg, sd, request(sd))


def test_pinch_across_the_tool_at_clearance(solved):
    cfg, sd, res = solved
    req = request(sd)
    assert all(abs(d - req.clearance) < 0.0025 for d in res.distances), res.distances
    assert res.antipodal < -0.85  # normals within ~30 deg of opposite
    assert res.table_clearance > 0.0  # no hand geometry in the table or the rest
    assert res.other_clearance > req.clearance
    # Only the pinching fingers moved from the config's pregrasp.
    moved = {n for n, v in res.pregrasp.joints.items()
             if abs(v - {**cfg.healthy, **cfg.pregrasp.joints}.get(n, 0.0)) > 1e-6}
    pair_joints = set(cfg.fingers[0].joints) | set(cfg.fingers[2].joints)
    assert moved and moved <= pair_joints


def test_cached_by_content(solved):
    cfg, sd, res = solved
    first = tool_pregrasp(cfg, sd, request(sd))  # solves and stores
    t0 = time.perf_counter()
    again = tool_pregrasp(cfg, sd, request(sd))
    assert time.perf_counter() - t0 < 0.5
    assert again.pregrasp.joints == first.pregrasp.joints == res.pregrasp.joints
    assert np.allclose(again.pregrasp.palm_xyz, res.pregrasp.palm_xyz)



def test_missing_finger_is_a_clear_error():
    cfg = load_hand("custom_a")
    with pytest.raises(HomError, match="finger 5"):
        solve_tool_pregrasp(cfg, spec(), ToolPinchRequest(pair=(1, 5)))
