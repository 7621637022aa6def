"""The paper's cylinder: radius 15 mm, height 100 mm, 50 g (Results A-C)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CylinderSpec:
    """A solid cylinder; its body frame is at its centre with z along its axis."""

    radius: float = 0.015
    height: float = 0.10
    mass: float = 0.05
    friction: float = 1.0
    hydroelastic_modulus: float = 5.0e6
    resolution_hint: float = 0.004
    compliant: bool = True  # compliant hydroelastic; False: rigid (against compliant fingers)
