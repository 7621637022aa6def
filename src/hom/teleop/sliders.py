"""The paper's teleoperation slider set (Methods E) and its conversion to a :class:`Command`.

Per finger: a sub-assembly selector, the applied force (the impedance controller's
reference penetration distance, in mm) and the six scalars of ``V^b_L0L1,ref`` in eq. 1
order (deg/s for spin and roll, mm/s for separation and slide); six for the reference
object body twist ``V^b_PB0,ref`` (deg/s, mm/s); one for the pusher's reduced-order speed
``s`` of eq. 3 (deg/s); six for the palm body twist. Meshcat has no drop-down, so the
selector is an integer slider 0..4 over :data:`hom.commands.SUBASSEMBLIES`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hom.commands import SUBASSEMBLIES, TWIST_KEYS, Command, FingerCommand

DEG = np.pi / 180.0
MM = 1e-3
REL_KEYS = ("spin", "roll_y", "roll_z", "sep", "slide_y", "slide_z")  # eq. 1 order
MODE_LEGEND = "modes: " + " ".join(f"{i}={m}" for i, m in enumerate(SUBASSEMBLIES))
ANGULAR_MAX = 90.0  # deg/s
LINEAR_MAX = 50.0  # mm/s
FORCE_MAX = 20.0  # mm of reference penetration


@dataclass(frozen=True)
class Slider:
    """One slider: its label, range and step in display units, and the factor to SI."""

    name: str
    lo: float
    hi: float
    step: float
    to_si: float
    value: float = 0.0


def _twist_sliders(prefix: str, keys) -> list[Slider]:
    out = []
    for i, key in enumerate(keys):
        if i < 3:
            out.append(Slider(f"{prefix} {key} [deg/s]", -ANGULAR_MAX, ANGULAR_MAX, 1.0, DEG))
        else:
            out.append(Slider(f"{prefix} {key} [mm/s]", -LINEAR_MAX, LINEAR_MAX, 0.5, MM))
    return out


def finger_sliders(k: int, name: str) -> list[Slider]:
    """Finger ``k``'s eight sliders: mode, force, then ``V^b_L0L1,ref``."""
    p = f"F{k} {name}"
    return [Slider(f"{p} mode 0-4", 0.0, float(len(SUBASSEMBLIES) - 1), 1.0, 1.0),
            Slider(f"{p} force [mm pen.]", 0.0, FORCE_MAX, 0.1, MM),
            *_twist_sliders(p, REL_KEYS)]


def slider_set(finger_names: list[str]) -> list[Slider]:
    """All sliders, in panel order (8 per finger, 6 object, 1 for ``s``, 6 palm)."""
    out = []
    for k, n in enumerate(finger_names, start=1):
        out.extend(finger_sliders(k, n))
    out.extend(_twist_sliders("object", TWIST_KEYS))
    out.append(Slider("s pusher [deg/s]", -ANGULAR_MAX, ANGULAR_MAX, 1.0, DEG))
    out.extend(_twist_sliders("palm", TWIST_KEYS))
    return out


def command_from_values(values: list[float], n_fingers: int) -> Command:
    """The SI :class:`Command` for slider values given in :func:`slider_set` order.

    Fingers in ``hold`` are left out of the command (its default), so their references do
    not matter; a selector value is rounded to the nearest sub-assembly.
    """
    n = 8 * n_fingers + 13
    if len(values) != n:
        raise ValueError(f"expected {n} slider values, got {len(values)}")
    x = np.asarray(values, dtype=float) * _factors(n_fingers)
    fingers = {}
    for k in range(1, n_fingers + 1):
        b = 8 * (k - 1)
        mode = SUBASSEMBLIES[int(np.clip(round(x[b]), 0, len(SUBASSEMBLIES) - 1))]
        if mode == "hold":
            continue
        fingers[k] = FingerCommand(mode=mode, force=float(x[b + 1]), v_ref=x[b + 2:b + 8])
    b = 8 * n_fingers
    return Command(fingers=fingers, object_twist=x[b:b + 6], s=float(x[b + 6]),
                   palm_twist=x[b + 7:b + 13])


def _factors(n_fingers: int) -> np.ndarray:
    per_finger = [1.0, MM, DEG, DEG, DEG, MM, MM, MM]
    twist = [DEG, DEG, DEG, MM, MM, MM]
    return np.array(per_finger * n_fingers + twist + [DEG] + twist)
