"""Objects the hand manipulates: the cylinder (experiments 1-3) and the screwdriver (4).

Every object is a frozen dataclass with the same small interface (:class:`ObjectSpec`):
its inertia, how it registers its geometry on a plant, its rest pose on the table, a surface
for contact estimation (or ``None``: remesh the registered Drake shapes) and a plain dict.
"""

from __future__ import annotations

from typing import Protocol


class ObjectSpec(Protocol):
    name: str
    mass: float

    def spatial_inertia(self): ...

    def register(self, plant, body, *, dissipation: float, relaxation_time: float) -> list: ...

    def rest_pose(self, table_z: float = 0.0): ...

    def lowest_point_z(self, X_WO) -> float: ...

    def surface(self): ...

    def to_dict(self) -> dict: ...
