"""Experiment 4 (Results D, the paper's Fig. 1): pick up, load and wield a precision screwdriver.

The screwdriver (:class:`hom.objects.screwdriver.ScrewdriverSpec`, non-convex: compliant
convex parts for contact and GCFs, its own mesh for the geodesic tracer) lies on the table.
The same weights and gains as the other experiments; every phase change is an event.

* **pick**: fingers 1 and 3 close as a pinch (``v_sep``) near the cap end of the handle (the
  pregrasp's best of ``STATIONS_FROM_BACK``), at
  diametral places on a level line (the pregrasp's ``diametral`` and ``level`` terms; the
  tool lies on a rest high enough for the fingertips to reach its equator), and squeeze hard
  enough to immobilize the tool (``GRIP_DEPTH``); the palm lifts it clear of the table.
  Finger 2 starts, and waits, with its pad over where the cap's top will be once the tool
  hangs from that pinch (the pregrasp's ``cap_finger``);
* **load**: the pinch loosens (``w_spin`` zero: a revolute joint) until the tool swings about
  the pinch axis to within ``HANG_DEG`` of vertical under gravity, its cap rising under
  finger 2; the palm turns about the pinch axis by the pregrasp's ``palm_turn`` (the
  loose tool keeps hanging; :func:`palm_turn_twist`; an oblique pinch holds it firmer,
  :func:`palm_turn_depth`); finger 2 comes down on the cap,
  centring itself over the tool's axis on the way
  (:func:`cap_approach_steer`), and, as a pusher (eq. 3), turns the tool with
  ``s`` toward vertical while the palm turns it upright about the horizontal normal to the
  pinch axis; the pinch grips again and the palm, keeping the tool upright, moves down until
  the tip touches the table;
* **wield**: finger 2 presses the tool against the table through the cap's flat top;
  fingers 1 and 3 first regrasp at opposite places around the handle, ``REGRASP_BACK_DEG``
  back against the turns' sense (ease, let go, slide around it, close:
  :func:`retract_targets`; an oblique pinch goes further back and turns in a softer pinch,
  :func:`wield_style`), then turn the tool about its long axis
  (object body ``w_z`` reference, with corrections that keep it upright and on the table,
  :func:`turn_twist`) while finger 2, pressing, goes with the cap (:data:`FOLLOW`), until
  the turn reaches ``TURN_DEG`` (or stalls); they ease the pinch and let go, go back in
  joint space to their pose when that turn started (:data:`TO_MARK`), close and pinch
  again (finger 2 going back to its joints of the first turn once it has drifted
  ``MARK_DRIFT`` from them, :func:`restored`; the palm setting the tool back on the table if
  the pinch lifted it, :func:`seat_steer`), and turn again: ``CYCLES`` turns. Between a
  turn and the release the palm, the tool still gripped, sets it upright about its tip
  (:func:`upright_about_tip_twist`).

From finger 2's approach on, a tool more than ``FALLEN_DEG`` from vertical has fallen: the
run stops there (``Timeline.abort``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from itertools import groupby
from pathlib import Path

import numpy as np

from hom.commands import Command, FingerCommand, Observation, Phase, Timeline
from hom.experiments.common import (
    ANGULAR_STEP,
    LINEAR_STEP,
    Result,
    execute,
    profile_summary,
    timed_out_phases,
)
from hom.experiments.pin_pusher import Steered
from hom.gcf import contact_velocity as _v
from hom.hands.config import HandConfig
from hom.hands.tool_pregrasp import ToolPinchRequest, tool_pregrasp
from hom.objects.rest import OnRest
from hom.objects.screwdriver import ScrewdriverSpec
from hom.spatial import cross3
from hom.subassembly import tilt_about

NAME = "screwdriver"
PAIR = (1, 3)
PUSHER = 2
CLOSE_SPEED = 0.02  # m/s, v_sep,ref while closing
GRIP_DEPTH = 0.03  # m, reference penetration while immobilized (~7 N)
LOOSE_DEPTH = 0.008  # m, while the tool swings about the pinch axis
LOOSEN_S = 2.0  # s, the ramp from GRIP_DEPTH to LOOSE_DEPTH
SWING_DEPTH = 0.0035  # m, a looser pinch (a pinch at the handle's equator has long contact
# patches whose friction torque about the pinch axis outweighs gravity's at LOOSE_DEPTH)
LOOSEST_DEPTH = 0.0015  # m, the loosest (custom_b's tool only starts to swing below 3.5 mm)
# deg: a pinch from which the tool is predicted to hang further than this from vertical (the
# pregrasp's hang_tilt: the pinch axis oblique to the tool, its contacts at different
# heights) holds it in the palm turn at SWING_DEPTH, not LOOSEST_DEPTH. In orca_v2's pinch
# (28 deg predicted) the tool slid 10 mm along its axis through the thumb's contact in the
# swing, to the cap's rim, and fell out of the loosest pinch in the palm turn; the other
# hands' pinches (0.7-7.7 deg) keep the loosest.
OBLIQUE_HANG_DEG = 15.0
# An oblique pinch also wields the tool its own way (wield_style): the tool turned in it at
# OBLIQUE_TURN_DEPTH (less sideways squeeze from contacts 40-75 deg from opposite; orca_v2's
# turns in the 16 mm pinch stalled at 13 deg, in a 6 mm one they make 25), the first regrasp's
# places OBLIQUE_REGRASP_BACK_DEG back (more room for the thumb, whose joints end orca_v2's
# turns). On wuji the 6 mm pinch and 30 deg back stalled its first turns (1.6-2.7 deg).
OBLIQUE_TURN_DEPTH = 0.006  # m
OBLIQUE_REGRASP_BACK_DEG = 30.0
PUSH_DEPTH = 0.006  # m, finger 2 as pusher / pressing
LIFT_SPEED = 0.03  # m/s
DESCEND_SPEED = 0.03  # m/s
LIFT_MARGIN = 0.025  # m, the hanging tool's tip above the table after the lift
REST_HEIGHT = 0.022  # m, the tool rest (fingertips reach below the handle's equator)
DIAMETRAL = 100.0  # the pregrasp's weight on the pinch contacts being diametral (1/m)
LEVEL = 200.0  # the pregrasp's weight on the pinch axis being level (1/m)
STATION_FROM_BACK = 0.018  # m, pinch station from the cap top (at 40 mm the tool slipped out)
# m, the stations (from the cap top) the pregrasp tries, keeping the best fit of pinch and cap
# finger (custom_a's cap finger ends 4.5 mm off the top's centre at 18 mm, 0.6 mm at 14).
# (From 12 to 20 mm every 2 mm, custom_b's best was 16 mm, where its turns stalled after two.)
STATIONS_FROM_BACK = (0.014, 0.018)
CAP_JOINT_MARGIN = 0.0  # rad, finger 2's waiting joints inside their limits
# rad, at most this turn of the palm about the pinch axis once the tool hangs (the pregrasp's
# palm_turn: where finger 2 reaches over the cap depends on it; custom_b's pad ends 0.04 mm
# from the top's centre with a 34 deg turn, 3.8 mm without), at PALM_TURN_RATE (rad/s)
CAP_PALM_TURN = 0.6
PALM_TURN_RATE = 0.35
TURN_DEPTH = 0.016  # m, the pinch while turning (~4 N): less sideways push if not antipodal
TURN_RATE = ANGULAR_STEP  # rad/s, the object body w_z reference while turning
UPRIGHT_GAIN = 1.0  # 1/s, the turn's correction of the tool's tilt
UPRIGHT_MAX = 0.1  # rad/s
TIP_GAIN = 2.0  # 1/s, the turn's correction of the tip's height
TIP_MAX = 0.005  # m/s
TURN_DEG = 25.0  # per turn, at most
# deg, the first regrasp's places (made opposite) this far back against the turns' sense from
# where fingers 1 and 3 let go: from the places themselves wuji's first three turns stalled at
# 3-4 deg each (its later ones turned 21-24); from 15 deg back they turn 25 each
REGRASP_BACK_DEG = 15.0
APART_DEG = 45.0  # a turn also ends when fingers 1 and 3 are this far from opposite, ...
APART_BEYOND_DEG = 10.0  # ... or this much further from it than when it started, if later
CYCLES = 4  # turns (the paper: "repeated multiple times"; the issue asks for 3; at 6 custom_a
# and wuji, 4 x 25 deg turned, dropped the tool in their fifth release, release_4: finger 2,
# going with the cap, pressed 48-49 deg off the tool's axis by then, against 16-18 at the
# first turn; see MARK_DRIFT)
STALL = 0.2  # a turn ends when it turns less than this fraction of TURN_RATE ...
STALL_S = 0.3  # s, ... over this long
ALIGNED_DEG = 3.0
REGRIP_S = 0.5  # s, the pinch tightening once the tool is upright
HANG_DEG = 8.0  # the swing ends this near vertical: finger 2 then comes down on the cap
CAP_WAIT = 0.008  # m, finger 2's pad over where the cap's top will be once the tool hangs
TIP_CONTACT = 0.0008  # m, tip height that counts as touching the table
# deg: from the approach of finger 2 on, a tool this far from vertical has fallen and the run
# stops there (the rest of a run that fell in its first release took half its wall time)
FALLEN_DEG = 60.0
SNAPSHOT_PHASES = ("settle", "lift", "swing", "align", "cap_press", "descend", "turn_1",
                   "retract_1", "turn_2", "turn_4")


def spec() -> OnRest:
    """The screwdriver on a tool rest (:mod:`hom.objects.rest`: lying flat on the table, it
    cannot be pinched at its equator by fingertips wider than it is tall)."""
    return OnRest(ScrewdriverSpec(), height=REST_HEIGHT)


def planning_spec(sd: OnRest) -> OnRest:
    """The tool as the pregrasp search sees it: its CoACD convex parts as they are
    (``contact_tolerance`` 0), whatever parts the plant touches. The search's optimum moves
    with any change of the geometry it queries (at 50 um, custom_b's palm turn went from 32
    to 11 degrees), so a tool simplified for speed keeps the pregrasp of the exact one."""
    return replace(sd, tool=replace(sd.tool, contact_tolerance=0.0))


def request(sd) -> ToolPinchRequest:
    return ToolPinchRequest(pair=PAIR, station=sd.length - STATION_FROM_BACK,
                            diametral=DIAMETRAL, level=LEVEL, cap_finger=PUSHER, cap_hover=CAP_WAIT,
                            stations=tuple(sd.length - d for d in STATIONS_FROM_BACK),
                            cap_joint_margin=CAP_JOINT_MARGIN, cap_palm_turn=CAP_PALM_TURN)


# ---------------------------------------------------------------------- observations
def tilt(o: Observation) -> float:
    """The tool's long axis from the vertical (rad); its z points from the tip to the cap."""
    return float(np.arccos(np.clip(o.object_pose[2, 2], -1.0, 1.0)))


def tip_height(o: Observation) -> float:
    """Height of the blade's end (the body origin) above the table."""
    return float(o.object_pose[2, 3])


# ---------------------------------------------------------------------- commands
def _cmd(pinch: FingerCommand | None = None, f2: FingerCommand | None = None, *,
         s: float = 0.0, object_twist=None, palm_twist=None) -> Command:
    fingers = {}
    if pinch is not None:
        fingers = {k: pinch for k in PAIR}
    if f2 is not None:
        fingers[PUSHER] = f2
    return Command(fingers=fingers, s=s,
                   object_twist=np.zeros(6) if object_twist is None else object_twist,
                   palm_twist=np.zeros(6) if palm_twist is None else palm_twist)


def _pinch(force: float, v_sep: float = 0.0, zero: tuple[str, ...] = (),
           settle: bool = False, mark: bool = False) -> FingerCommand:
    return FingerCommand("pinch", v_ref=_v(sep=v_sep), force=force, zero_weights=zero,
                         settle=settle, mark=mark)


# Fingers 1 and 3 letting go: only v_sep counts (wuji's thumb, asked to keep its slide and
# rolls too, slid along the tool instead of leaving it, and dragged it off finger 2).
LET_GO = FingerCommand("free", v_ref=_v(sep=-LINEAR_STEP), zero_weights=("angular", "slide"))
# Finger 2 as a pusher with s = 0 presses along its normal; the tool may spin under it.
PRESS = FingerCommand("pusher", force=PUSH_DEPTH, zero_weights=("roll", "spin"))
# Finger 2 while fingers 1 and 3 turn the tool: it presses as in PRESS and its contact goes
# with the cap (a free finger follows the object twist reference), as under a swivel cap. Held
# still, its friction on the cap turning under it pushed the top sideways and tipped the tool
# in the turn (wuji, custom_b: 2 -> 9 deg; custom_a, whose finger 2 stayed 3.5 mm above the
# cap, turned upright).
FOLLOW = FingerCommand("free", force=PUSH_DEPTH, zero_weights=("roll", "spin"))
EASE_S = 0.4  # s, the pinch eases to EASED_DEPTH before letting go (no kick at the release)
EASED_DEPTH = 0.002  # m (~0.5 N)


def _palm_up(R_WP: np.ndarray, speed: float) -> np.ndarray:
    return np.concatenate([np.zeros(3), R_WP.T @ np.array([0.0, 0.0, speed])])


def loosen_depth(t_phase: float) -> float:
    """The pinch's reference penetration while it loosens: ``LOOSEN_S`` from the grip to
    ``LOOSE_DEPTH``, as long again to ``SWING_DEPTH`` and again to ``LOOSEST_DEPTH``."""
    knots = (GRIP_DEPTH, LOOSE_DEPTH, SWING_DEPTH, LOOSEST_DEPTH)
    return float(np.interp(t_phase, LOOSEN_S * np.arange(len(knots)), knots))


def loosen_steer(o: Observation, ph: Phase) -> Command:
    """The pinch loosens gradually (:func:`loosen_depth`) until the tool hangs: it starts to
    swing when the pinch's friction torque falls below gravity's, and swings slowly rather
    than dropping out of an abrupt release. (Holding the force once the swing had started
    stalled wuji's tool at 79 deg: gravity's torque falls as the tool nears vertical.)"""
    return _cmd(_pinch(loosen_depth(o.t_phase), zero=("spin",)))


CENTRE_GAIN = 5.0  # 1/s, finger 2's sideways velocity toward the axis per metre off it
CENTRE_FULL = 0.002  # m, finger 2 comes down at full speed this near the axis ...
CENTRE_STOP = 0.004  # m, ... and at CENTRE_SLOW of it this far from it or further (a finger
CENTRE_SLOW = 0.25  # that cannot move across, orca_v2's, still comes down, if slowly)


def cap_approach_steer(o: Observation, ph: Phase) -> Command:
    """Finger 2, free, comes down on the hanging tool's cap: across toward the tool's axis
    (``CENTRE_GAIN`` times its offset ``axis_offset_*_2``, capped at the 20 mm/s step) and
    along its normal (``v_sep``) fast only near the axis (full speed within ``CENTRE_FULL``,
    ``CENTRE_SLOW`` of it from ``CENTRE_STOP`` on), so that it lands on the cap's flat top,
    not on its rim or the handle's side, whatever the pregrasp left it off the centre and
    however far from the predicted hang the tool came to rest. (It does not look at the
    finger's other links: wuji's index, centred so, met the handle with its middle link.)"""
    off = np.array([o.extra.get(f"axis_offset_{c}_{PUSHER}", 0.0) for c in "xyz"])
    dist = float(o.extra.get(f"axis_distance_{PUSHER}", 0.0))
    v = CENTRE_GAIN * off
    n = float(np.linalg.norm(v))
    if n > LINEAR_STEP:
        v *= LINEAR_STEP / n
    v[0] += LINEAR_STEP * float(np.clip((CENTRE_STOP - dist) / (CENTRE_STOP - CENTRE_FULL),
                                        CENTRE_SLOW, 1.0))
    return _cmd(_pinch(LOOSE_DEPTH, zero=("spin",)),
                FingerCommand("free", v_ref=_v(sep=v[0], slide_y=v[1], slide_z=v[2])))


def align_steer(o: Observation, ph: Phase) -> Command:
    """Finger 2 turns the tool about the pinch axis toward vertical: ``s`` proportional to the
    signed tilt about M's x, capped at the paper's 40 deg/s step. The palm meanwhile sets the
    tool upright about the horizontal normal to the pinch axis (:func:`upright_palm_twist`),
    the tilt no ``s`` reaches. (Levelling the pinch axis instead left wuji's tool 13 deg off
    vertical: its pinch is not perpendicular to the tool.)"""
    return _cmd(_pinch(LOOSE_DEPTH, zero=("spin",)), PRESS, s=align_s(o),
                palm_twist=upright_palm_twist(o))


def align_s(o: Observation) -> float:
    """The pusher's ``s`` that turns the tool toward vertical about the pinch axis: four
    times its signed tilt about M's x, capped at the paper's 40 deg/s step."""
    a = float(o.extra.get("tilt_about_pinch", 0.0))
    return float(np.clip(-4.0 * a, -ANGULAR_STEP, ANGULAR_STEP))


def tilt_across_pinch(o: Observation) -> tuple[float, np.ndarray] | None:
    """The tool's long axis from the vertical about ``h = z x x_M``, the horizontal normal to
    the pinch axis (rad, signed about ``h``: 0 upright), and ``h`` (world); None before the
    pinch axis is observed. A pinch whose contacts sit at different heights along the tool
    holds it off perpendicular to ``x_M``: with ``x_M`` level it then leans about ``h`` by
    that much (wuji: 13 deg), which no ``s`` (a turn about ``x_M``) can take out."""
    x = np.array([o.extra.get(f"pinch_axis_{c}", np.nan) for c in "xyz"])
    if not np.all(np.isfinite(x)):
        return None
    h = cross3((0.0, 0.0, 1.0), x)
    n = float(np.linalg.norm(h))
    if n < 1e-6:
        return None
    h = h / n
    return tilt_about(h, o.object_pose[:3, 2]), h


def upright_palm_twist(o: Observation) -> np.ndarray:
    """The palm body twist that sets the tool upright about ``h`` (:func:`tilt_across_pinch`):
    the pinch holds the tool about every axis but ``x_M``, so the tool turns with the palm
    about ``h``, here at twice its tilt about ``h`` (rad/s), capped at 40 deg/s; the pinch
    axis then slopes by what the pinch lacks of being perpendicular to the tool (the tool
    still hangs vertical from it: its swing about ``x_M`` is ``s``'s and gravity's)."""
    th = tilt_across_pinch(o)
    if o.palm_pose is None or th is None:
        return np.zeros(6)
    a, h = th
    rate = float(np.clip(-2.0 * a, -ANGULAR_STEP, ANGULAR_STEP))
    return np.concatenate([o.palm_pose[:3, :3].T @ (rate * h), np.zeros(3)])


def held_upright_twist(o: Observation, speed: float = 0.0) -> np.ndarray:
    """The palm body twist while the pinch grips the tool (it turns with the palm about every
    axis): a turn that sets the tool upright, at twice its tilt (rad/s, capped at 40 deg/s),
    and a vertical velocity ``speed`` (m/s, world z) of the palm."""
    if o.palm_pose is None:
        return np.zeros(6)
    z = o.object_pose[:3, 2]
    a = cross3(z, (0.0, 0.0, 1.0))  # a turn about z x up takes z toward up
    n = float(np.linalg.norm(a))
    w = np.zeros(3)
    if n > 1e-9:
        w = a / n * min(2.0 * float(np.arctan2(n, z[2])), ANGULAR_STEP)
    R = o.palm_pose[:3, :3]
    return np.concatenate([R.T @ w, R.T @ np.array([0.0, 0.0, speed])])


def upright_about_tip_twist(o: Observation) -> np.ndarray:
    """The palm body twist that sets the gripped, standing tool upright about its tip (the
    blade's end, the body origin, on the table): the rotation of :func:`held_upright_twist`
    about an axis through the tip, so the palm also moves (``w x (p_palm - p_tip)``)."""
    if o.palm_pose is None:
        return np.zeros(6)
    V = held_upright_twist(o)
    R, p = o.palm_pose[:3, :3], o.palm_pose[:3, 3]
    w_W = R @ V[:3]
    v_W = cross3(w_W, p - o.object_pose[:3, 3])
    return np.concatenate([V[:3], R.T @ v_W])


def regrip_steer(o: Observation, ph: Phase) -> Command:
    """The pinch tightens from ``LOOSE_DEPTH`` to ``GRIP_DEPTH`` over ``REGRIP_S`` while
    finger 2 and the palm keep the tool upright as in :func:`align_steer` (an abrupt squeeze
    tipped wuji's upright tool 3.5 deg)."""
    depth = float(np.interp(o.t_phase, (0.0, REGRIP_S), (LOOSE_DEPTH, GRIP_DEPTH)))
    return _cmd(_pinch(depth, zero=("spin",)), PRESS, s=align_s(o),
                palm_twist=upright_palm_twist(o))


def held_steer(speed: float) -> Callable:
    """Gripped, finger 2 pressing: the palm keeps the tool upright and moves at ``speed``
    vertically (:func:`held_upright_twist`)."""
    return lambda o, ph: _cmd(_pinch(GRIP_DEPTH), PRESS,
                              palm_twist=held_upright_twist(o, speed))


def retract_targets(az1: float, az3: float, back: float = 0.0) -> dict[int, float]:
    """Where fingers 1 and 3 go around the tool in a retract (azimuths about ``z_O`` in the
    world, rad): back to where they started the turn (``az1``, ``az3``), each moved by half
    of what those places lack of being opposite, so the next pinch is antipodal (contacts
    that drift apart push the tool sideways under the pinching force) and each finger
    travels as little as it can (a finger asked to go much further stalled at its limits);
    both then ``back`` (rad) against the turns' sense, room for the next turn."""
    e = _wrapped(az3 - az1 - np.pi)
    b = float(np.sign(TURN_RATE)) * back
    return {PAIR[0]: _wrapped(az1 + 0.5 * e - b), PAIR[1]: _wrapped(az3 - 0.5 * e - b)}


def retract_to_steer(memo: dict, hover: float = 0.005,
                     home: dict[int, float] | None = None, back: float = 0.0) -> Callable:
    """Fingers 1 and 3, free, slide around the handle to :func:`retract_targets` of ``home``
    (azimuths by finger; by default theirs at the phase's start, where they let go; the
    targets, ``back`` against the turns' sense, are decided then and kept in ``memo``) at
    ``hover`` from it, each along the shorter way, slowing within 10 deg of its target."""

    def steer(o: Observation, ph: Phase) -> Command:
        if o.t_phase <= 1e-9:
            memo.pop("targets", None)
        az = {k: o.extra.get(f"azimuth_{k}") for k in PAIR}
        if any(v is None for v in az.values()):
            return ph.command
        if "targets" not in memo:
            h = home or az
            memo["targets"] = retract_targets(h[PAIR[0]], h[PAIR[1]], back)
        fingers = {}
        for k in PAIR:
            err = _wrapped(memo["targets"][k] - az[k])
            cy = float(o.extra.get(f"circ_y_{k}", 0.0))
            cz = float(o.extra.get(f"circ_z_{k}", 0.0))
            speed = LINEAR_STEP * float(np.clip(err / np.deg2rad(10.0), -1.0, 1.0))
            # no sliding around before clear of the handle (wuji's thumb, still touching
            # after letting go, dragged the tool off finger 2 and toppled it)
            speed *= float(np.clip((o.distances[k] - 0.002) / 0.002, 0.0, 1.0))
            sep = float(np.clip(5.0 * (o.distances[k] - hover), -LINEAR_STEP, LINEAR_STEP))
            fingers[k] = FingerCommand("free", v_ref=_v(sep, speed * cy, speed * cz))
        fingers[PUSHER] = PRESS
        return Command(fingers=fingers)

    return steer


def at_targets(memo: dict, tol: float = np.deg2rad(4.0)) -> Callable:
    """The retract's event: fingers 1 and 3 within ``tol`` of their targets (``memo``, shared
    with :func:`retract_to_steer`)."""

    def cond(o: Observation) -> bool:
        tg = memo.get("targets")
        if tg is None:
            return False
        return all(abs(_wrapped(tg[k] - o.extra.get(f"azimuth_{k}", np.inf))) < tol
                   for k in PAIR)

    return cond


def turn_twist(o: Observation, rate: float) -> np.ndarray:
    """The reference object body twist of a turn: ``rate`` about the tool's long axis ``z_O``,
    plus what keeps the tool standing on its tip as an operator would: an angular velocity
    turning ``z_O`` back toward the vertical (``UPRIGHT_GAIN`` times the tilt) and a
    velocity of the body origin (the blade's end) down to the table (``TIP_GAIN`` times its
    height), both capped (``UPRIGHT_MAX``, ``TIP_MAX``; the pinch is ~120 mm above the
    tip). With only the axial rate the fingers
    turned the tool about its tilted axis, which tilted and lifted it further."""
    R = o.object_pose[:3, :3]
    z = R[:, 2]
    w = rate * z + UPRIGHT_GAIN * cross3(z, (0.0, 0.0, 1.0))
    n = np.linalg.norm(w - rate * z)
    if n > UPRIGHT_MAX:
        w = rate * z + (w - rate * z) * (UPRIGHT_MAX / n)
    vz = -float(np.clip(TIP_GAIN * tip_height(o), -TIP_MAX, TIP_MAX))
    return np.concatenate([R.T @ w, R.T @ np.array([0.0, 0.0, vz])])


def antipodal_error(o: Observation) -> float | None:
    """How far (rad) fingers 1 and 3 are from opposite each other around the tool's axis:
    ``azimuth_3 - azimuth_1 - pi``, wrapped (None before the azimuths are observed)."""
    a1, a3 = (o.extra.get(f"azimuth_{k}") for k in PAIR)
    if a1 is None or a3 is None:
        return None
    return _wrapped(a3 - a1 - np.pi)


def _wrapped(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


def palm_turn_twist(axis_P, centre_P, rate: float) -> np.ndarray:
    """The palm body twist that turns the hand at ``rate`` (rad/s) about the pinch axis (unit
    ``axis_P`` through ``centre_P``, palm frame): the tool, hanging loose in the pinch, stays
    where it hangs while the hand turns about it."""
    a, c = np.asarray(axis_P, float), np.asarray(centre_P, float)
    return np.concatenate([rate * a, rate * cross3(c, a)])


def is_oblique(hang_tilt: float) -> bool:
    """Whether a pinch is oblique: the tool hangs from it more than ``OBLIQUE_HANG_DEG`` from
    vertical (``hang_tilt``, rad, the pregrasp's prediction; NaN: none predicted)."""
    return bool(np.isfinite(hang_tilt) and hang_tilt > np.deg2rad(OBLIQUE_HANG_DEG))


def palm_turn_depth(hang_tilt: float) -> float:
    """The pinch's reference penetration while the palm turns about the pinch axis: the
    loosest (the tool keeps hanging while the hand turns about it), or ``SWING_DEPTH`` for an
    oblique pinch (:func:`is_oblique` of ``hang_tilt``)."""
    return SWING_DEPTH if is_oblique(hang_tilt) else LOOSEST_DEPTH


@dataclass(frozen=True)
class WieldStyle:
    """How fingers 1 and 3 wield the tool: the turn's pinch (reference penetration, m) and how
    far back against the turns' sense the first regrasp puts them (rad)."""

    turn_depth: float = TURN_DEPTH
    regrasp_back: float = float(np.deg2rad(REGRASP_BACK_DEG))


def wield_style(hang_tilt: float) -> WieldStyle:
    """The default :class:`WieldStyle`, or for an oblique pinch (:func:`is_oblique` of
    ``hang_tilt``) a softer turn and a first regrasp further back (``OBLIQUE_*``)."""
    if is_oblique(hang_tilt):
        return WieldStyle(OBLIQUE_TURN_DEPTH, float(np.deg2rad(OBLIQUE_REGRASP_BACK_DEG)))
    return WieldStyle()


def timeline(config: HandConfig, sd: ScrewdriverSpec, R_WP: np.ndarray,
             station: float | None = None, palm_turn=None,
             hang_tilt: float = float("nan")) -> Timeline:
    """The phases; ``station``: the pinch's along the tool (m, object z; by default
    :func:`request`'s), from which the lift clears the table; ``palm_turn``: ``(angle,
    axis_P, centre_P)``, the pregrasp's turn of the palm about the pinch axis once the tool
    hangs (none if None or 0), made in the pinch of :func:`palm_turn_depth` of
    ``hang_tilt`` (rad, the pregrasp's predicted hang)."""
    station = request(sd).station if station is None else station
    lift_h = station + LIFT_MARGIN
    both_near = lambda o: all(o.distances[k] < 0.0035 for k in PAIR)  # noqa: E731
    both_touch = lambda o: o.t_phase > 0.2 and all(o.in_contact[k] for k in PAIR)  # noqa: E731
    hang = lambda o: o.t_phase > 0.4 and tilt(o) < np.deg2rad(HANG_DEG)  # noqa: E731
    near2 = lambda o: o.distances[PUSHER] < 0.0035  # noqa: E731
    touch2 = lambda o: o.in_contact[PUSHER]  # noqa: E731
    upright = lambda o: (o.t_phase > 0.3  # noqa: E731
                         and abs(o.extra.get("tilt_about_pinch", 1.0)) < np.deg2rad(ALIGNED_DEG)
                         and abs((tilt_across_pinch(o) or (1.0,))[0]) < np.deg2rad(ALIGNED_DEG))
    on_table = lambda o: tip_height(o) < TIP_CONTACT  # noqa: E731
    grip = _pinch(GRIP_DEPTH)
    phases: list[Phase] = [
        Phase("settle", Command(), 0.2),
        Phase("close", _cmd(_pinch(0.0, CLOSE_SPEED)), 2.5, until=both_near,
              until_name="fingers 1 and 3 within the anti-windup distance"),
        Phase("squeeze", _cmd(grip), 1.5, until=both_touch,
              until_name="fingers 1 and 3 in contact"),
        Phase("grip", _cmd(grip), 0.3),
        Phase("lift", _cmd(grip, palm_twist=_palm_up(R_WP, LIFT_SPEED)),
              lift_h / LIFT_SPEED),
        Steered("swing", _cmd(_pinch(GRIP_DEPTH, zero=("spin",))), 3 * LOOSEN_S + 1.0,
                until=hang,
                until_name=f"hanging within {HANG_DEG} deg of vertical", steer=loosen_steer),
    ]
    if palm_turn is not None and abs(palm_turn[0]) > 1e-3:
        angle, axis_P, centre_P = palm_turn
        rate = float(np.sign(angle)) * PALM_TURN_RATE
        phases.append(Phase("palm_turn", _cmd(_pinch(palm_turn_depth(hang_tilt),
                                                     zero=("spin",)),
                                              palm_twist=palm_turn_twist(axis_P, centre_P,
                                                                         rate)),
                            abs(angle) / PALM_TURN_RATE))
    phases += [
        Steered("approach_2", _cmd(_pinch(LOOSE_DEPTH, zero=("spin",)),
                                   FingerCommand("free", v_ref=_v(sep=LINEAR_STEP))), 3.0,
                until=near2, until_name="finger 2 near", steer=cap_approach_steer),
        Phase("touch_2", _cmd(_pinch(LOOSE_DEPTH, zero=("spin",)), PRESS), 1.5, until=touch2,
              until_name="finger 2 touches"),
        Steered("align", _cmd(_pinch(LOOSE_DEPTH, zero=("spin",)), PRESS), 4.0,
                until=lambda o: touch2(o) and upright(o),
                until_name=f"finger 2 in contact, within {ALIGNED_DEG} deg of vertical about "
                "the pinch axis and about the horizontal normal to it",
                steer=align_steer),
        Steered("regrip", _cmd(grip, PRESS), REGRIP_S, steer=regrip_steer),
        Steered("cap_touch", _cmd(grip, PRESS), 1.5, until=touch2,
                until_name="finger 2 touches the cap", steer=held_steer(0.0)),
        Steered("cap_press", _cmd(grip, PRESS), 0.3, steer=held_steer(0.0)),
        Steered("descend", _cmd(grip, PRESS), (lift_h + 0.02) / DESCEND_SPEED, until=on_table,
                until_name="tip on the table", steer=held_steer(-DESCEND_SPEED)),
        Steered("press", _cmd(grip, PRESS), 0.3, steer=held_steer(-0.005)),
    ]
    # The wield starts with a regrasp to opposite places (a turn in a pinch ~140 deg apart
    # tilts and lifts the tool, and turned it the wrong way on wuji). (Fingers 1 and 3
    # sliding there in contact instead tilted the upright tool: wuji 0.4 -> 5.2 deg.)
    style = wield_style(hang_tilt)
    wield = regrasp_phases("0", to_mark=False, style=style)
    for i in range(1, CYCLES + 1):
        wield += wield_cycle(str(i), last=i == CYCLES, style=style)
    fallen = lambda o: tilt(o) > np.deg2rad(FALLEN_DEG)  # noqa: E731
    return Timeline(phases + wield, abort=fallen, abort_from="approach_2",
                    abort_name=f"the tool fell (more than {FALLEN_DEG:g} deg from vertical)")


def wield_cycle(tag: str, last: bool, style: WieldStyle = WieldStyle()) -> list[Phase]:
    """Turn (fingers 1 and 3 roll the tool about its z in the pinch of ``style``, finger 2
    pressing and going with the cap, :data:`FOLLOW`; the first turn, ``tag`` "1", marks
    finger 2's joints too), then :func:`regrasp_phases` back to the pinch's joints at the
    turn's start; the last cycle ends holding."""
    turn = np.zeros(6)
    turn[2] = TURN_RATE
    memo: dict = {}

    def turned(o: Observation) -> bool:
        az = float(np.arctan2(o.object_pose[1, 0], o.object_pose[0, 0]))
        err = antipodal_error(o)
        if o.t_phase <= 1e-9 or "turn" not in memo:
            memo["turn"] = az
            memo["apart"] = max(np.deg2rad(APART_DEG), (abs(err) if err is not None else 0.0)
                                + np.deg2rad(APART_BEYOND_DEG))
        memo["turned"] = _wrapped(az - memo["turn"])
        # A turn also ends when it stalls (a pinching finger at a joint limit, or slipping):
        # less than STALL of the reference rate over the last STALL_S.
        hist = memo.setdefault("hist", [])
        if o.t_phase <= 1e-9:
            hist.clear()
        hist.append((o.t_phase, abs(memo["turned"])))
        while len(hist) > 1 and hist[1][0] <= o.t_phase - STALL_S:
            hist.pop(0)
        stalled = (o.t_phase > 2 * STALL_S and hist[0][0] <= o.t_phase - STALL_S
                   and hist[-1][1] - hist[0][1] < STALL * abs(TURN_RATE) * STALL_S)
        # The contacts roll around the handle as it turns, and not alike on every hand:
        # the turn also ends when they come too far from opposite (the pinch would squeeze
        # the tool out sideways; measured on wuji at ~70 deg apart): APART_DEG, or
        # APART_BEYOND_DEG further than at the start (orca_v2's turns start 30-48 deg apart,
        # and at 45 some ended at once).
        apart = err is not None and o.t_phase > 0.1 and abs(err) > memo["apart"]
        reached = abs(memo["turned"]) >= np.deg2rad(TURN_DEG)
        if reached or apart or stalled:  # why the turn ended, for the run's report
            turn_phase.memo["ended"] = ("turned" if reached else "apart" if apart
                                        else "stalled")
            return True
        return False

    # Each turn marks its start, where the following retract goes back to. (Keeping the first
    # turn's mark for every retract instead: custom_b 5 cycles, 132.7 deg, against 6, 149.8.)
    grip = _pinch(style.turn_depth, zero=("roll",), settle=True, mark=True)
    f2 = FOLLOW_MARK if tag == "1" else FOLLOW
    turn_phase = Steered(
        f"turn_{tag}", _cmd(grip, f2, object_twist=turn), 2.5, until=turned,
        until_name=f"{TURN_DEG} deg about the long axis, fingers 1 and 3 more than "
        f"{APART_DEG} deg from opposite (or {APART_BEYOND_DEG} deg more than at the start), "
        "or stalled",
        steer=lambda o, ph: _cmd(grip, f2, object_twist=turn_twist(o, TURN_RATE)))
    phases: list[Phase] = [turn_phase]
    held = _pinch(style.turn_depth)
    if last:
        phases.append(Phase("hold", _cmd(held, PRESS), 0.5))
        return phases
    # Still gripped, the palm sets the tool upright about its tip: a turn left wuji's tool at
    # 6.6-6.9 deg, and finger 2 alone on its cap let it fall when fingers 1 and 3 let go.
    phases.append(Steered(
        f"upright_{tag}", _cmd(held, PRESS), 1.0,
        until=lambda o: tilt(o) < np.deg2rad(UPRIGHT_DEG),
        until_name=f"within {UPRIGHT_DEG} deg of vertical",
        steer=lambda o, ph: _cmd(held, PRESS, palm_twist=upright_about_tip_twist(o))))
    return phases + regrasp_phases(tag, to_mark=True, style=style)


# Fingers 1 and 3 going back, in joint space, to the pose they had when the turn started (the
# pinch's ``mark``): the same posture each turn. Going back around the handle to their
# azimuths instead left custom_a's finger 3 at its abduction limit in other postures, where
# its next turns stalled (2.4 and 1.8 deg of 25).
TO_MARK = FingerCommand("hold", to_mark=True)
MARK_TOL = 0.02  # rad
# Finger 2 goes with the cap in the turns (FOLLOW), pressing off the axis (4-5 mm: it lands
# where it can reach), so each turn takes it around the axis and changes its posture. Once it
# is more than MARK_DRIFT (rad, any joint) from its joints when the first turn started, it
# goes back to them (restore_*, RESTORE_TO_MARK: held, pressing) while fingers 1 and 3 grip
# the tool again, before the next turn. orca_v2's index moved 0.54 rad in a turn (its turns:
# 24.9, 24.9, 12.5, 23.2 deg without; 24.9, 25.0, 25.0, 18.6 with); custom_a's 0.06-0.12
# rad in four turns, below MARK_DRIFT (restored after every turn, its third and fourth turns
# stalled). Without it, custom_a and wuji dropped the tool in a fifth release: their fingers
# 2 pressed 48-49 deg off the tool's axis by then.
MARK_DRIFT = 0.2
FOLLOW_MARK = replace(FOLLOW, mark=True)
RESTORE_TO_MARK = FingerCommand("hold", force=PUSH_DEPTH, to_mark=True)
RESTORE_S = 1.0  # s, at most
UPRIGHT_DEG = 1.0
# s, the retract lasts at least this long, finger 2 on the cap as in the turns (FOLLOW): the
# released tool settles on finger 2 and the table before fingers 1 and 3 close again. (With
# finger 2 as a pusher and no wait wuji's tool fell in its third release: 2 cycles, 49.9 deg.)
RETRACT_MIN_S = 0.8
SEAT_S = 1.0  # s, at most, the palm setting the gripped tool back on the table (seat_steer)


def regrasp_phases(tag: str, to_mark: bool, style: WieldStyle = WieldStyle()) -> list[Phase]:
    """Fingers 1 and 3 ease the pinch and let go (finger 2 holds the tool down on its cap,
    going with it, :data:`FOLLOW`: as a pusher it followed its own contact normal and
    custom_b's, on the cap's rounded rim, pushed the freed tool over),
    go back (``to_mark``: to their joints when the turn started, :data:`TO_MARK`; else
    around the handle to opposite places, :func:`retract_targets` of where they let go,
    ``style.regrasp_back`` back), close and pinch again (at ``style.turn_depth``), finger 2
    goes back to its mark if it drifted (``to_mark`` only, :data:`MARK_DRIFT`), and the palm
    sets the tool back on the table if the pinch lifted it (:func:`seat_steer`)."""
    memo: dict = {}
    both_touch = lambda o: o.t_phase > 0.1 and all(o.in_contact[k] for k in PAIR)  # noqa: E731
    both_clear = lambda o: all(o.distances[k] > 0.004 for k in PAIR)  # noqa: E731
    both_near = lambda o: all(o.distances[k] < 0.0035 for k in PAIR)  # noqa: E731
    if to_mark:
        back = Phase(f"retract_{tag}", Command(fingers={**{k: TO_MARK for k in PAIR},
                                                        PUSHER: FOLLOW}), 1.5,
                     until=lambda o: o.t_phase > RETRACT_MIN_S and all(
                         o.extra.get(f"mark_error_{k}", np.inf) < MARK_TOL for k in PAIR),
                     until_name=f"fingers 1 and 3 within {MARK_TOL} rad of their joints when "
                     f"the turn started, after {RETRACT_MIN_S} s")
    else:
        back = Steered(f"retract_{tag}", _cmd(None, PRESS), 2.5, until=at_targets(memo),
                       until_name="fingers 1 and 3 back at their places around the tool, made "
                       "opposite", steer=retract_to_steer(memo, back=style.regrasp_back))
    depth = style.turn_depth

    def ease(o: Observation, ph: Phase) -> Command:
        a = min(1.0, o.t_phase / EASE_S)
        return _cmd(_pinch(depth + a * (EASED_DEPTH - depth), zero=("roll",),
                           settle=True), PRESS)

    restore = []
    if to_mark:
        restore = [Phase(f"restore_{tag}", _cmd(_pinch(depth), RESTORE_TO_MARK), RESTORE_S,
                         until=restored,
                         until_name=f"finger 2 within {MARK_DRIFT} rad of its joints when the "
                         f"first turn started, or back there (within {MARK_TOL} rad)")]
    return [
        Steered(f"ease_{tag}", _cmd(_pinch(depth, settle=True), PRESS), EASE_S,
                steer=ease),
        Phase(f"release_{tag}", Command(fingers={
            **{k: LET_GO for k in PAIR}, PUSHER: FOLLOW}), 0.6, until=both_clear,
              until_name="fingers 1 and 3 clear"),
        back,
        Phase(f"reach_{tag}", _cmd(_pinch(0.0, CLOSE_SPEED), PRESS), 0.8, until=both_near,
              until_name="fingers 1 and 3 near"),
        Phase(f"regrasp_{tag}", _cmd(_pinch(LOOSE_DEPTH), PRESS), 0.8, until=both_touch,
              until_name="fingers 1 and 3 in contact"),
        Phase(f"tighten_{tag}", _cmd(_pinch(depth), PRESS), 0.3),
        *restore,
        Steered(f"seat_{tag}", _cmd(_pinch(depth), PRESS), SEAT_S,
                until=lambda o: tip_height(o) < TIP_CONTACT,
                until_name="tip on the table",
                steer=lambda o, ph: seat_steer(o, ph, depth)),
    ]


def restored(o: Observation) -> bool:
    """The event of a ``restore_*`` phase: at its start, finger 2 is within
    :data:`MARK_DRIFT` of its mark (then the phase is skipped); later, within
    :data:`MARK_TOL` of it (after 0.1 s)."""
    err = o.extra.get(f"mark_error_{PUSHER}")
    if err is None:  # (no mark: nothing to go back to)
        return True
    if o.t_phase <= 1e-9:
        return err < MARK_DRIFT
    return o.t_phase > 0.1 and err < MARK_TOL


def seat_steer(o: Observation, ph: Phase, depth: float = TURN_DEPTH) -> Command:
    """The tool gripped again (pinch ``depth``), the palm sets it back on the table before the
    turn: down at ``TIP_GAIN`` times the tip's height (at most ``DESCEND_SPEED``) while turning
    it upright about its tip (:func:`upright_about_tip_twist`). A pinch closing on the handle
    can lift the tool: custom_a's ``tighten_2`` lifted the tip 11.7 mm and tilted it to 18.7
    deg, and the tool fell from that height in the next release."""
    V = upright_about_tip_twist(o)
    if o.palm_pose is not None:
        vz = -min(TIP_GAIN * max(tip_height(o), 0.0), DESCEND_SPEED)
        V[3:] += o.palm_pose[:3, :3].T @ np.array([0.0, 0.0, vz])
    return _cmd(_pinch(depth), PRESS, palm_twist=V)


# ---------------------------------------------------------------------- run and metrics
def prepare(config: HandConfig, hand_path=None):
    """The tool on its rest, its (cached) pregrasp for ``config``, the config starting from
    that pregrasp and the timeline for it (the pinch at the pregrasp's station): ``(cfg, sd,
    tp, tl)``."""
    from pydrake.math import RigidTransform, RollPitchYaw

    sd = spec()
    tp = tool_pregrasp(config, planning_spec(sd), request(sd), hand_path)
    X_OP = RigidTransform(RollPitchYaw(tp.pregrasp.palm_rpy), tp.pregrasp.palm_xyz)
    R_WP = sd.rest_pose(0.0).multiply(X_OP).rotation().matrix()
    cfg = replace(config, pregrasp=tp.pregrasp)
    return cfg, sd, tp, timeline(cfg, sd, R_WP, station=tp.station,
                                 palm_turn=(tp.palm_turn, tp.pinch_axis_P, tp.pinch_centre_P),
                                 hang_tilt=tp.hang_tilt)


def run(config: HandConfig, out: Path, hand_path=None, progress: bool = True) -> Result:
    cfg, sd, tp, tl = prepare(config, hand_path)
    ex = execute(NAME, cfg, tl, out, hand_path=hand_path, progress=progress,
                 snapshot_phases=SNAPSHOT_PHASES, obj=sd, observe_tool_axis=True)
    log = ex.log
    metrics, ok, notes = screwdriver_metrics(log, sd, ex.run.controller.timeline)
    metrics["pregrasp"] = {"distances_mm": [round(d * 1e3, 2) for d in tp.distances],
                           "antipodal": round(tp.antipodal, 3),
                           "table_clearance_mm": round(tp.table_clearance * 1e3, 2),
                           "hang_tilt_deg": round(float(np.degrees(tp.hang_tilt)), 2),
                           "cap_distance_mm": round(tp.cap_distance * 1e3, 2),
                           "cap_offset_mm": round(tp.cap_offset * 1e3, 2),
                           "cap_alignment": round(tp.cap_alignment, 3),
                           "cap_touch_clearance_mm": round(tp.cap_touch_clearance * 1e3, 2),
                           "station_from_cap_mm": round((sd.length - tp.station) * 1e3, 2),
                           "palm_turn_deg": round(float(np.degrees(tp.palm_turn)), 2)}
    metrics["transitions"] = [(round(t, 3), n) for t, n in ex.run.controller.timeline.transitions]
    metrics["phases"] = phase_summary(log)
    metrics["turns"] = turn_summary(log, ex.run.controller.timeline,
                                    pair_joint_limits(ex.run, cfg))
    metrics["build_s"] = round(ex.build_s, 2)
    metrics["profile"] = profile_summary(log, ex.wall_s)
    metrics["controller_update_median_ms"] = float(np.median([x.update_s for x in log]) * 1e3)
    res = Result(NAME, config.name, ok, ex.sim_time_s, ex.wall_s, metrics, notes)
    res.write(out)
    t = np.array([x.t for x in log])
    poses = np.array([x.object_pose for x in log])
    np.savez_compressed(out / "trajectory.npz", t=t, phase=np.array([x.phase for x in log]),
                        object_pose=poses, q=np.array([x.q for x in log]),
                        v=np.array([x.v for x in log]),
                        object_twist=np.array([x.object_twist for x in log]))
    plot_screwdriver(out / f"{NAME}.png", log, sd, config.name)
    return res


LIMIT_NEAR = 0.02  # rad, a joint this near a limit of its range counts as at it


def pair_joint_limits(run, config: HandConfig) -> dict[str, tuple[int, float, float]]:
    """The pinching fingers' joints: name -> (index in the plant's positions, lower,
    upper limit (rad)), the limits the controller of ``run`` holds."""
    sim, ctrl = run.sim, run.controller
    pos = {n: i for i, n in enumerate(sim.hand_joint_names)}
    return {n: (int(sim.hand_q_idx[pos[n]]), float(ctrl.lower[pos[n]]), float(ctrl.upper[pos[n]]))
            for k in PAIR for n in config.fingers[k - 1].joints}


def joints_at_limits(q: np.ndarray, limits: dict[str, tuple[int, float, float]],
                     near: float = LIMIT_NEAR) -> list[str]:
    """The joints of ``limits`` (:func:`pair_joint_limits`) within ``near`` (rad) of a limit
    at the plant positions ``q``, as ``name=value (lower|upper)``."""
    out = []
    for name, (i, lo, hi) in limits.items():
        v = float(q[i])
        if v - lo <= near or hi - v <= near:
            out.append(f"{name}={v:.2f} ({'lower' if v - lo <= hi - v else 'upper'})")
    return out


def turn_summary(log, tl: Timeline, limits: dict[str, tuple[int, float, float]]) -> dict:
    """Per turn of the wield: why it ended (``turned``: ``TURN_DEG`` reached; ``apart``:
    fingers 1 and 3 too far from opposite; ``stalled``; null if it ran its time out or the
    run ended in it) and the pinching fingers' joints at their limits when it started and
    when it ended (:func:`joints_at_limits`). A turn that stalls with a joint at its limit
    shows which."""
    by_name = {p.name: p for p in tl.phases}
    out: dict = {}
    for name, group in groupby(log, key=lambda x: x.phase):
        if _phase_kind(name) != "turn":
            continue
        rows = list(group)
        ph = by_name.get(name)
        out[name] = {"ended": getattr(ph, "memo", {}).get("ended"),
                     "at_limit_start": joints_at_limits(rows[0].q, limits),
                     "at_limit_end": joints_at_limits(rows[-1].q, limits)}
    return out


def _phase_kind(p: str) -> str:
    return p.split("_")[0]


def turned_about_axis(poses: np.ndarray) -> np.ndarray:
    """Cumulative rotation (rad) about the tool's own long axis, sample by sample."""
    from hom.spatial import log_so3

    out = np.zeros(len(poses))
    for i in range(1, len(poses)):
        dR = poses[i - 1, :3, :3].T @ poses[i, :3, :3]
        out[i] = out[i - 1] + float(log_so3(dR)[2])
    return out


def phase_summary(log) -> list[dict]:
    """Where each phase of the run left the tool and the fingers, in the order they ran: its
    name, start and end time (s), the tool's tilt (deg) and tip height (mm) at both ends, and
    per finger of the experiment whether it was in contact at the end and its distance to the
    tool (mm; negative: penetration). A failing run shows here where it went wrong."""
    out: list[dict] = []
    for name, steps in groupby(log, key=lambda x: x.phase):
        steps = list(steps)
        a, b = steps[0], steps[-1]
        out.append({
            "phase": name, "t": [round(a.t, 3), round(b.t, 3)],
            "tilt_deg": [round(float(np.degrees(tilt(x))), 2) for x in (a, b)],
            "tip_mm": [round(tip_height(x) * 1e3, 2) for x in (a, b)],
            "contact": {str(k): bool(b.contact.get(k, False)) for k in (*PAIR, PUSHER)},
            "distance_mm": {str(k): round(float(b.distance[k]) * 1e3, 2)
                            for k in (*PAIR, PUSHER) if k in b.distance},
        })
    return out


def screwdriver_metrics(log, sd: ScrewdriverSpec, tl: Timeline):
    """picked, loaded_tilt_deg, tip_on_table, turn_cycles, turned_deg, dropped (issue 8)."""
    phase = np.array([x.phase for x in log])
    kind = np.array([_phase_kind(p) for p in phase])
    poses = np.array([x.object_pose for x in log])
    low = np.array([sd.lowest_point_z(X) for X in poses])
    tilt_deg = np.degrees(np.arccos(np.clip(poses[:, 2, 2], -1.0, 1.0)))
    names = [n for _, n in tl.transitions]
    m: dict = {}
    lifted = kind == "lift"
    held = np.array([all(x.contact.get(k, False) for k in PAIR) for x in log])
    m["picked"] = bool(lifted.any() and (low[lifted][-10:] > 0.01).all() and held[lifted][-10:]
                       .all())
    wield = np.isin(kind, ("press", "turn", "upright", "ease", "release", "retract", "reach",
                           "regrasp", "tighten", "seat", "hold"))
    if wield.any():
        first = int(np.argmax(wield))
        m["loaded_tilt_deg"] = float(tilt_deg[first])
        tip = poses[wield, 2, 3]
        m["tip_on_table"] = float(np.mean(np.abs(tip) <= 0.002))
        ang = turned_about_axis(poses)
        turns = {}
        standing_now = tilt_deg < 30.0
        for p in sorted(set(phase[kind == "turn"])):
            sel = np.flatnonzero((phase == p) & standing_now)
            turns[p] = float(np.degrees(ang[sel[-1]] - ang[sel[0]])) if len(sel) else 0.0
        m["turn_deg_per_cycle"] = turns
        m["turn_cycles"] = int(sum(1 for v in turns.values() if v >= 10.0))
        # The turns' rotation while the tool stands (a falling tool also spins about its axis).
        standing = tilt_deg < 30.0
        step = np.diff(ang, prepend=ang[0])
        counted = (kind == "turn") & standing & np.roll(standing, 1)
        m["turned_deg"] = float(np.degrees(step[counted].sum()))
        m["max_tilt_in_wield_deg"] = float(tilt_deg[wield].max())
    else:
        m.update(loaded_tilt_deg=None, tip_on_table=0.0, turn_cycles=0, turned_deg=0.0)
    end = log[-1]
    m["dropped"] = bool(tilt_deg[-1] > 30.0 or not any(end.contact.get(k, False)
                                                       for k in (*PAIR, PUSHER)))
    notes: list[str] = []
    timed_out = timed_out_phases(tl)
    if timed_out:
        notes.append("phases ended on their time limit: " + ", ".join(timed_out))
    if tl.aborted is not None:
        t_ab, where = tl.aborted
        notes.append(f"the run stopped at {t_ab:.2f} s in {where}: {tl.abort_name}")
    m["stopped"] = None if tl.aborted is None else {"t": round(tl.aborted[0], 3),
                                                   "phase": tl.aborted[1]}
    ok = bool(m["picked"] and m["loaded_tilt_deg"] is not None and m["loaded_tilt_deg"] <= 10
              and m["tip_on_table"] >= 0.9 and m["turn_cycles"] >= 3 and m["turned_deg"] >= 90
              and not m["dropped"] and tl.aborted is None
              and (tl.finished or names[-1] == "hold"))
    return m, ok, notes



def plot_screwdriver(path: Path, log, sd: ScrewdriverSpec, hand: str) -> Path:
    """Tilt, tip height, turn angle and finger contacts over the run, phases shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([x.t for x in log])
    poses = np.array([x.object_pose for x in log])
    tilt_deg = np.degrees(np.arccos(np.clip(poses[:, 2, 2], -1.0, 1.0)))
    ang = np.degrees(turned_about_axis(poses))
    fig, axes = plt.subplots(4, 1, figsize=(10, 9), sharex=True)
    axes[0].plot(t, tilt_deg)
    axes[0].set_ylabel("tilt [deg]")
    axes[1].plot(t, poses[:, 2, 3] * 1e3)
    axes[1].set_ylabel("tip height [mm]")
    axes[2].plot(t, ang)
    axes[2].set_ylabel("turned about z [deg]")
    for k in (*PAIR, PUSHER):
        axes[3].plot(t, [x.force.get(k, 0.0) for x in log], label=f"finger {k}")
    axes[3].set_ylabel("impedance force [N]")
    axes[3].legend(fontsize=8)
    phase = [x.phase for x in log]
    starts = [0] + [i for i in range(1, len(phase)) if phase[i] != phase[i - 1]]
    for ax in axes:
        ax.grid(alpha=0.3)
        for j, i0 in enumerate(starts):
            if j % 2:
                i1 = starts[j + 1] if j + 1 < len(starts) else len(t) - 1
                ax.axvspan(t[i0], t[i1], color="0.9", zorder=0)
    for i0 in starts:
        axes[0].text(t[i0], axes[0].get_ylim()[1], phase[i0], rotation=90, fontsize=6,
                     va="top")
    axes[0].set_title(f"{hand}: screwdriver pick, load, wield")
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
