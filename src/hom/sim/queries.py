"""Geometry queries between finger bodies and the object (witness points, signed distance).

A finger body may carry several collision geometries (and welded bodies may add more); the
witness pair of the body is the pair of the geometry closest to the object (Methods B:
"the points on each body's surface closest to the other body").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class WitnessPair:
    """Closest points (world) and the unit normal from the finger toward the object."""

    distance: float
    p_W1: np.ndarray
    p_W0: np.ndarray
    n_W: np.ndarray


def witness_pair(query, finger_ids, object_id) -> WitnessPair:
    """Signed distance and witness points between a finger body's geometries and the object."""
    best = None
    for gid in finger_ids:
        r = query.ComputeSignedDistancePairClosestPoints(gid, object_id)
        if best is None or r.distance < best[0].distance:
            best = (r, gid)
    r, gid = best
    inspector = query.inspector()
    X_WA = query.GetPoseInWorld(r.id_A)
    X_WB = query.GetPoseInWorld(r.id_B)
    p_A = X_WA.multiply(r.p_ACa)
    p_B = X_WB.multiply(r.p_BCb)
    n_BA = np.asarray(r.nhat_BA_W)  # from B toward A
    del inspector
    if r.id_A == gid:  # A = finger, B = object: finger→object normal is -n_BA
        return WitnessPair(float(r.distance), p_A, p_B, -n_BA)
    return WitnessPair(float(r.distance), p_B, p_A, n_BA)


def min_distance(query, ids, object_id) -> float:
    """The smallest signed distance between any of ``ids`` and the object."""
    return min(query.ComputeSignedDistancePairClosestPoints(g, object_id).distance for g in ids)
