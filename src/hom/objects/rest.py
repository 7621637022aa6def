"""A tool lying on a tool rest: a narrow rigid rail on the table under part of its handle.

A precision screwdriver is 12 mm across; fingertips are 15-20 mm across. Lying flat on the
table it can only be pinched well above its equator, where the pinch presses it into the
table and the fingers slide off when the palm lifts (measured: wuji and custom_a, issue 8
notes). On a rail narrower than the handle the fingertips reach the equator beside the rail.
The rail spans ``span`` of the tool's body z (the front of the handle, around the centre of
mass) so that the tool hangs clear of it once lifted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class OnRest:
    """``tool`` (an object, :mod:`hom.objects`) lying on a rail of ``height`` and ``width``."""

    tool: object
    height: float = 0.014
    width: float = 0.006
    span: tuple[float, float] = (0.062, 0.100)  # body z range of the tool the rail supports

    def __getattr__(self, name):  # everything else is the tool's
        return getattr(self.tool, name)

    @property
    def name(self) -> str:
        return self.tool.name

    @property
    def mass(self) -> float:
        return self.tool.mass

    def spatial_inertia(self):
        return self.tool.spatial_inertia()

    def register(self, plant, body, *, dissipation: float, relaxation_time: float) -> list:
        return self.tool.register(plant, body, dissipation=dissipation,
                                  relaxation_time=relaxation_time)

    def rest_pose(self, table_z: float = 0.0):
        """The tool's rest pose raised onto the rail."""
        return self.tool.rest_pose(table_z + self.height)

    def lowest_point_z(self, X_WO) -> float:
        return self.tool.lowest_point_z(X_WO)

    def surface(self):
        return self.tool.surface()

    def fixtures(self) -> list:
        """``(name, Box, X_W)``: the rail, its top where the tool's lowest point rests."""
        from pydrake.geometry import Box
        from pydrake.math import RigidTransform

        X = self.tool.rest_pose(self.height)
        a = X.multiply(np.array([0.0, 0.0, self.span[0]]))
        b = X.multiply(np.array([0.0, 0.0, self.span[1]]))
        d = b - a
        length = float(np.linalg.norm(d[:2]))
        yaw = float(np.arctan2(d[1], d[0]))
        from pydrake.math import RollPitchYaw

        centre = 0.5 * (a + b)
        X_rail = RigidTransform(RollPitchYaw(0.0, 0.0, yaw),
                                [centre[0], centre[1], self.height / 2])
        return [("tool_rest", Box(length, self.width, self.height), X_rail)]

    def to_dict(self) -> dict:
        return {**self.tool.to_dict(), "rest": {"height": self.height, "width": self.width,
                                                "span": list(self.span)}}
