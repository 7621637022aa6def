"""Hydroelastic contact properties (Drake ``ProximityProperties``) for scene geometry."""

from __future__ import annotations

from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    ProximityProperties,
)
from pydrake.multibody.plant import CoulombFriction


def hydro_props(modulus: float, friction: float, dissipation: float, relax: float,
                resolution: float | None = None, rigid: bool = False) -> ProximityProperties:
    """Compliant (``modulus`` Pa) or rigid hydroelastic properties with Hunt-Crossley
    ``dissipation`` (s/m), Coulomb ``friction`` and SAP's ``relax`` (s)."""
    props = ProximityProperties()
    if rigid:
        AddRigidHydroelasticProperties(resolution if resolution else 1.0, props)
    else:
        AddCompliantHydroelasticProperties(resolution if resolution else 1.0, modulus, props)
    AddContactMaterial(dissipation=dissipation, friction=CoulombFriction(friction, friction),
                       properties=props)
    props.AddProperty("material", "relaxation_time", relax)
    return props
