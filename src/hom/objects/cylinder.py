"""The paper's cylinder: radius 15 mm, height 100 mm, 50 g (Results A-C)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class CylinderSpec:
    """A solid cylinder; its body frame is at its centre with z along its axis.

    Like every object (:mod:`hom.objects`), it knows its inertia, how to register its
    geometry on a plant, and its rest pose on the table.
    """

    radius: float = 0.015
    height: float = 0.10
    mass: float = 0.05
    friction: float = 1.0
    hydroelastic_modulus: float = 5.0e6  # used when compliant
    # Drake's tessellation: 16 sides at 6 mm, faces at most 0.3 mm inside the true surface (as
    # the hand's 5 mm capsules); 4 mm (24 sides) costs 10-20 % more per pinch step.
    resolution_hint: float = 0.006
    # Rigid against the compliant fingers (the finger-cylinder contact stays hydroelastic; on
    # the rigid table it falls back to point contact): a compliant cylinder on the rigid table
    # costs ~0.7 ms more per 1 ms step, and a compliant-compliant pinch more too, for the same
    # experiment metrics (benchmarks/bench_plant.py, README "Contact settings").
    compliant: bool = False

    name = "cylinder"

    def spatial_inertia(self):
        from pydrake.multibody.tree import SpatialInertia

        return SpatialInertia.SolidCylinderWithMass(self.mass, self.radius, self.height,
                                                    [0.0, 0.0, 1.0])

    def register(self, plant, body, *, dissipation: float, relaxation_time: float) -> list:
        """One hydroelastic cylinder (rigid by default) and its visual; the collision ids."""
        from pydrake.geometry import Cylinder
        from pydrake.math import RigidTransform

        from hom.sim.materials import hydro_props

        shape = Cylinder(self.radius, self.height)
        gid = plant.RegisterCollisionGeometry(
            body, RigidTransform(), shape, "cylinder",
            hydro_props(self.hydroelastic_modulus, self.friction, dissipation, relaxation_time,
                        resolution=self.resolution_hint, rigid=not self.compliant))
        plant.RegisterVisualGeometry(body, RigidTransform(), shape, "cylinder",
                                     np.array([0.2, 0.5, 0.9, 1.0]))
        return [gid]

    def rest_pose(self, table_z: float = 0.0):
        """Standing upright on the table at the world origin."""
        from pydrake.math import RigidTransform

        return RigidTransform([0.0, 0.0, table_z + self.height / 2])

    def lowest_point_z(self, X_WO: np.ndarray) -> float:
        """The lowest world height of the cylinder at pose ``X_WO`` (its rim)."""
        z = X_WO[:3, 2]
        c = X_WO[2, 3]
        return float(c - abs(z[2]) * self.height / 2 - np.sqrt(max(1 - z[2] ** 2, 0.0))
                     * self.radius)

    def surface(self):
        """No surface of its own: the estimator remeshes the registered Drake cylinder."""
        return None

    def to_dict(self) -> dict:
        return {"name": self.name, **asdict(self)}
