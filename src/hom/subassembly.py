"""Sub-assemblies: constraints beyond eq. 1 that couple fingers (Methods B).

* **free**: a finger follows its own ``V^b_L0L1,ref`` and the object twist reference.
* **pinch**: two fingers share ``v_sep`` while apart (they approach or leave together); in
  contact they apply equal and opposite forces and share the object body twist reference.
* **pusher**: one finger acting on the object about the pinch axis; its object twist
  reference is ``Ad(T_B0M) [s, 0, 0, 0, 0, 0]`` (eq. 3), while the pinching fingers keep a
  zero object twist.
* **tripod**: three fingers in contact sharing the object (each as in a pinch).

The functions here are pure: the controller gives them poses and commands and uses what
they return.
"""

from __future__ import annotations

import numpy as np

from hom.commands import Command
from hom.gcf import SEP
from hom.spatial import adjoint, inv_T, make_T


def fingers_in(cmd: Command, mode: str) -> list[int]:
    """The finger numbers commanded in a sub-assembly, in order."""
    return sorted(k for k, fc in cmd.fingers.items() if fc.mode == mode)


def shared_separation(cmd: Command, mode: str = "pinch") -> float | None:
    """The pinch's common ``v_sep,ref``: the first pinching finger's (None without a pinch)."""
    ks = fingers_in(cmd, mode)
    return float(cmd.finger(ks[0]).v_ref[SEP]) if ks else None


def pinch_frame(p_W1: np.ndarray, p_W2: np.ndarray, T_WB0: np.ndarray,
                y_hint_W: np.ndarray | None = None) -> np.ndarray:
    """The pinch frame ``M`` in the object frame, ``T_B0M`` (eq. 3).

    Origin at the midpoint of the two pinch contacts, x along the line from contact 1 to 2,
    fixed to the object. ``y`` is ``y_hint_W`` (default: the object's z axis) made orthogonal.
    """
    x = np.asarray(p_W2, float) - np.asarray(p_W1, float)
    nx = np.linalg.norm(x)
    if nx < 1e-9:
        raise ValueError("pinch contacts coincide; the pinch axis is undefined")
    x /= nx
    hint = T_WB0[:3, 2] if y_hint_W is None else np.asarray(y_hint_W, float)
    y = hint - x * (hint @ x)
    if np.linalg.norm(y) < 1e-9:
        y = np.cross(x, [1.0, 0.0, 0.0]) if abs(x[0]) < 0.9 else np.cross(x, [0.0, 1.0, 0.0])
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    T_WM = make_T(np.column_stack([x, y, z]), 0.5 * (np.asarray(p_W1) + np.asarray(p_W2)))
    return inv_T(T_WB0) @ T_WM


def pusher_object_twist(T_B0M: np.ndarray, s: float) -> np.ndarray:
    """Eq. 3: the pusher's reference object body twist ``Ad(T_B0M) [s, 0, 0, 0, 0, 0]``."""
    return adjoint(T_B0M) @ np.array([s, 0.0, 0.0, 0.0, 0.0, 0.0])


def equal_pinch_force(forces: dict[int, float], pair: list[int]) -> dict[int, float]:
    """Equal magnitudes for the fingers of a pinch (their mean), others unchanged."""
    out = dict(forces)
    present = [k for k in pair if k in forces]
    if len(present) >= 2:
        mean = float(np.mean([forces[k] for k in present]))
        for k in present:
            out[k] = mean
    return out
