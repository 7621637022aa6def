"""A tool on its rest: raised by the rail's height, the rail under the handle only."""

from __future__ import annotations

import numpy as np

from hom.objects.rest import OnRest
from hom.objects.screwdriver import ScrewdriverSpec


def test_rest_pose_raised_onto_the_rail():
    sd = ScrewdriverSpec()
    r = OnRest(sd, height=0.014)
    X0, X = sd.rest_pose(0.0), r.rest_pose(0.0)
    assert np.allclose(X.translation() - X0.translation(), [0.0, 0.0, 0.014])
    assert abs(r.lowest_point_z(X.GetAsMatrix4()) - 0.014) < 1e-9
    assert r.name == sd.name and r.mass == sd.mass
    assert r.to_dict()["rest"]["height"] == 0.014


def test_rail_top_under_the_handle_span():
    sd = ScrewdriverSpec()
    r = OnRest(sd, height=0.014, width=0.006, span=(0.062, 0.100))
    ((name, box, X_rail),) = r.fixtures()
    assert name == "tool_rest"
    assert abs(box.height() - 0.014) < 1e-12 and abs(box.width() - 0.038) < 1e-9
    assert abs(box.depth() - 0.006) < 1e-12
    assert abs(X_rail.translation()[2] - 0.007) < 1e-12
    # The rail's ends are the tool's body z 62 and 100 mm, projected on the table.
    X = r.rest_pose(0.0)
    ends = [X.multiply([0.0, 0.0, z])[:2] for z in (0.062, 0.100)]
    assert np.allclose(X_rail.translation()[:2], 0.5 * (ends[0] + ends[1]))
