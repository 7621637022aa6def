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
from hom.gcf import SEP, frame_from_normal
from hom.spatial import adjoint, cross3, inv_T, make_T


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


def pinch_axis_W(p_W1: np.ndarray, p_W2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pinch axis (unit, from contact 1 to 2) and its origin (the midpoint), world frame."""
    x = np.asarray(p_W2, float) - np.asarray(p_W1, float)
    nx = np.linalg.norm(x)
    if nx < 1e-9:
        raise ValueError("pinch contacts coincide; the pinch axis is undefined")
    return x / nx, 0.5 * (np.asarray(p_W1, float) + np.asarray(p_W2, float))


def push_direction(x_W: np.ndarray, axis_W: np.ndarray, away_W: np.ndarray) -> np.ndarray:
    """The unit direction that turns the object about the pinch axis ``x_W``, away from the palm.

    A point on the object's longitudinal axis ``axis_W`` moves along ``x_W x axis_W`` when the
    object turns about ``x_W`` (eq. 3 with M's x along ``x_W``); its sign is chosen so that it
    points along ``away_W`` (e.g. from the palm to the object).
    """
    d = cross3(x_W, axis_W)
    nd = np.linalg.norm(d)
    if nd < 1e-9:
        raise ValueError("the object's axis is along the pinch axis; no push direction")
    d /= nd
    return d if d @ away_W >= 0.0 else -d


def tilt_about(x_W: np.ndarray, z_W: np.ndarray) -> float:
    """The angle (rad) of the object's long axis ``z_W`` from the vertical, about the axis
    ``x_W`` (e.g. the pinch axis, M's x), signed as a rotation about it: 0 upright."""
    up = np.array([0.0, 0.0, 1.0])
    return float(np.arctan2(cross3(up, z_W) @ x_W, up @ z_W))


# The names of :func:`pusher_guidance`'s values.
GUIDANCE_NAMES = ("along", "facing", "below", "side", "to_push_y", "to_push_z", "down_y",
                  "down_z", "around_y", "around_z")


def pusher_guidance(x_W: np.ndarray, o_W: np.ndarray, axis_W: np.ndarray, d_W: np.ndarray,
                    p_W0: np.ndarray, n_W: np.ndarray, y_hint_W: np.ndarray) -> dict[str, float]:
    """Where a free finger is relative to the pinch, for a finger about to become a pusher.

    ``x_W, o_W``: the pinch axis and origin (M's x and origin); ``axis_W``: the object's
    longitudinal axis (from the pinch toward the object's end away from it is ``-axis_W``);
    ``d_W``: the push direction (:func:`push_direction`); ``p_W0, n_W``: the finger's closest
    point on the object and its GCF normal (L1.x, finger toward object); ``y_hint_W``: the
    finger's distal joint axis (L1.y's hint, as in :func:`hom.gcf.gcf_from_witness`).

    Returns ``along`` (``n . x_M``: 0 when pushing can turn the object about the pinch axis),
    ``facing`` (``n . d``: +1 on the palm side pushing away, -1 on the far side), ``below``
    (distance of the closest point below the pinch along the object axis, m, the lever arm),
    ``side`` (the sign of ``(x_M x (p0 - o)) . n``: +1 if pushing along ``n`` turns the object
    positively about ``x_M``), and the tangential directions (in L1's y and z, unit or zero)
    that move the finger toward the object's ``-d`` side, turning the normal toward ``+d``
    (``to_push_y/z``), and move the closest point away
    from the pinch along the object (``down_y/z``), and around the object toward the pinch
    contact on the finger's side (``around_y/z``, to leave a side where ``to_push`` vanishes).
    """
    n = np.asarray(n_W, float)
    R = frame_from_normal(n, y_hint_W)
    ly, lz = R[:, 1], R[:, 2]
    r = np.asarray(p_W0, float) - np.asarray(o_W, float)

    def tangential(v: np.ndarray) -> tuple[float, float]:
        a, b = float(v @ ly), float(v @ lz)
        m = np.hypot(a, b)
        return (a / m, b / m) if m > 1e-9 else (0.0, 0.0)

    ty, tz = tangential(-np.asarray(d_W, float))  # the finger goes to the -d side: n -> +d
    dy, dz = tangential(-np.asarray(axis_W, float))
    ay, az = tangential(x_W * (1.0 if r @ x_W >= 0.0 else -1.0))
    return {"along": float(n @ x_W), "facing": float(n @ d_W), "below": float(-(r @ axis_W)),
            "side": float(np.sign(cross3(x_W, r) @ n)), "to_push_y": ty, "to_push_z": tz,
            "down_y": dy, "down_z": dz, "around_y": ay, "around_z": az}


def equal_pinch_force(forces: dict[int, float], pair: list[int]) -> dict[int, float]:
    """Equal magnitudes for the fingers of a pinch (their mean), others unchanged."""
    out = dict(forces)
    present = [k for k in pair if k in forces]
    if len(present) >= 2:
        # (sum / n on floats: numpy's mean of so few, to the bit, without its ~10 us)
        mean = float(sum(forces[k] for k in present)) / len(present)
        for k in present:
            out[k] = mean
    return out
