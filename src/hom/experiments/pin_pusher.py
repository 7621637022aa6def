"""Experiment 3 (Results C): rotate the cylinder about the pinch axis, then a tripod grasp.

Fingers 1 and 2 pick the cylinder up in a pinch (as in experiment 2, with ``w_spin`` zero
so the object can turn between them: the pinch acts as a revolute joint), from the pusher
pregrasp (:mod:`hom.hands.pusher_pregrasp`: finger 3 already below the pinch on the palm
side). The pinch then eases (``ROT_DEPTH``) so that gravity can swing the cylinder back
against its torsional friction. Finger 3 becomes a pusher, the pinch's actuator: its object
twist reference is eq. 3 with the single scalar ``s``.

1. *place*: finger 3, free, slides over the cylinder at a constant distance (``v_slide``
   references steered by the observations ``facing_3``, ``below_3`` of
   :func:`hom.subassembly.pusher_guidance`) until its normal is across the pinch axis on
   the palm side, at the lever arm ``BELOW`` under the pinch (or lower, where the pusher
   pregrasp placed it: a hand whose finger 3 presses only lower down, orca_v2 at 53 mm,
   would run into its abduction limit pushing higher); it approaches and touches;
2. *push*: ``s`` = 40 deg/s (signed by ``pusher_side``, into the finger) until the rotation
   about the pinch axis reaches ``PUSH_DEG`` or stalls in contact (the finger out of reach);
3. *return*: ``s`` negated; finger 3 keeps contact while the cylinder swings back under
   gravity to near vertical;
4. *release*, *place* on the other side of the pinch axis (``ABOVE`` over it, still on the
   palm side: no hand reaches the far side with the pinch fixed), and the same push turns
   the cylinder toward the palm; it returns (the second cycle);
5. finger 3 switches sides again, pushes, and the three fingers form a **tripod** grasp.

Phases change on events (contact made or lost, angle reached, a stall, the lever arm
reached), with time limits so a hand that cannot reach still ends the run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from hom.commands import TWIST_KEYS, Command, FingerCommand, Observation, Phase, Timeline
from hom.experiments.common import (
    ANGULAR_STEP,
    LINEAR_STEP,
    Result,
    execute,
    plot_tracking,
    profile_summary,
    step_magnitude,
    timed_out_phases,
)
from hom.experiments.pinch_twist import PAIR, PINCH_DEPTH, lowest_point_z, pick_phases
from hom.gcf import contact_velocity as _v
from hom.hands.config import HandConfig
from hom.hands.pusher_pregrasp import pusher_pregrasp

NAME = "pin-pusher"
PUSHER = 3
PUSH_DEG = 30.0  # the push ends here, or where finger 3 runs out of reach (it stalls)
RETURN_DEG = 4.0
MIN_CYCLE_DEG = 12.0  # a push that turned the cylinder this far (from where it began) counts
PUSH_DEPTH = 0.008  # m, the pusher's reference penetration
ROT_DEPTH = 0.005  # m, the pinch's reference penetration while the cylinder turns in it
LOOSEN_S = 1.0  # s, the ramp from PINCH_DEPTH to ROT_DEPTH
PLACE_SPEED = 0.03  # m/s, v_slide while finger 3 moves around the cylinder
PLACE_DISTANCE = 0.008  # m, the distance kept while moving around
BELOW = 0.03  # m, finger 3's lever arm below the pinch axis (push away from the palm)
ABOVE = 0.012  # m, its lever arm above the pinch axis (the other side: toward the palm)
PLACED_TOL = 0.004  # m, how close to the wanted lever arm a placed finger is
FACING = 0.7  # n3 . (push direction) wanted before approaching
STALL_S = 0.4  # s in contact without STALL_DEG of rotation ends a push
STALL_DEG = 1.0


@dataclass
class Steered(Phase):
    """A phase whose command follows the observations, as an operator moves the sliders.

    ``steer(obs, phase)`` returns the command at each update (``phase.memo`` keeps what it
    decided at the phase's start, e.g. the sign of ``s``).
    """

    steer: Callable | None = None
    memo: dict = field(default_factory=dict)

    def done(self, obs: Observation) -> bool:
        if obs.t_phase <= 1e-9:
            self.memo.clear()
        if self.steer is not None:
            self.command = self.steer(obs, self)
        return super().done(obs)


def _cmd(pusher: FingerCommand | None = None, s: float = 0.0, tripod: bool = False,
         depth: float = ROT_DEPTH) -> Command:
    pinch = FingerCommand("tripod" if tripod else "pinch", force=depth,
                          zero_weights=("spin", "roll"))
    fingers = {k: pinch for k in PAIR}
    if pusher is not None:
        fingers[PUSHER] = pusher
    return Command(fingers=fingers, s=s)


def _g(o: Observation, key: str, default: float = 0.0) -> float:
    return float(o.extra.get(f"{key}_{PUSHER}", default))


def loosen_steer(o: Observation, ph: Phase) -> Command:
    """The pinch eases from the pick's force to the rotation's on a ``LOOSEN_S`` ramp: its
    torsional friction must let gravity swing the cylinder back (Results C)."""
    a = min(1.0, o.t_phase / LOOSEN_S)
    return _cmd(depth=PINCH_DEPTH + a * (ROT_DEPTH - PINCH_DEPTH))


def place_steer(lever: float) -> Callable:
    """Finger 3 free: slide over the cylinder (at ``PLACE_DISTANCE``) until its normal faces
    the push direction (the palm side) with its closest point ``lever`` below the pinch
    axis (negative: above it, where the same push turns the cylinder the other way)."""

    def steer(o: Observation, ph: Phase) -> Command:
        if f"facing_{PUSHER}" not in o.extra:
            return _cmd(FingerCommand("free"))
        facing = _g(o, "facing")
        ty, tz = _g(o, "to_push_y"), _g(o, "to_push_z")
        if facing < -0.5:  # (nearly) opposite: go around the side first
            ty += _g(o, "around_y")
            tz += _g(o, "around_z")
        if facing >= FACING:
            ty, tz = 0.0, 0.0
        err = _g(o, "below") - lever  # > 0: too far down, slide up (against "down")
        gain = float(np.clip(err / 0.01, -1.0, 1.0))
        dy, dz = -gain * _g(o, "down_y"), -gain * _g(o, "down_z")
        vy, vz = ty + dy, tz + dz
        m = np.hypot(vy, vz)
        scale = PLACE_SPEED * min(1.0, m) / m if m > 1e-6 else 0.0
        sep = float(np.clip(5.0 * (o.distances[PUSHER] - PLACE_DISTANCE), -LINEAR_STEP,
                            LINEAR_STEP))
        return _cmd(FingerCommand("free", v_ref=_v(sep, vy * scale, vz * scale)))

    return steer


def placed(lever: float) -> Callable:
    """Finger 3 facing the push direction, at the lever arm and near the cylinder (the pick
    can leave the cylinder elsewhere in the pinch than the pregrasp had it)."""
    return lambda o: (f"facing_{PUSHER}" in o.extra and _g(o, "facing") >= FACING
                      and abs(_g(o, "below") - lever) <= PLACED_TOL
                      and o.distances[PUSHER] <= PLACE_DISTANCE + PLACED_TOL)


def push_steer(sign: float) -> Callable:
    """Finger 3 a pusher: ``s`` pushes into the cylinder (by ``pusher_side`` at the phase's
    start), times ``sign`` (+1 push, -1 let it return)."""

    def steer(o: Observation, ph: Steered) -> Command:
        # One command for the phase: the same object each update (the controller keeps
        # what it derives from a command while the command stays the same).
        cmd = ph.memo.get("command")
        if cmd is None:
            side = o.extra.get("pusher_side", 1.0)
            cmd = ph.memo["command"] = _cmd(PUSH, s=sign * side * ANGULAR_STEP)
        return cmd

    return steer


def stalled(o: Observation, ph: Steered) -> bool:
    """Finger 3 in contact for the last ``STALL_S`` and the rotation about the pinch axis
    moved less than ``STALL_DEG`` meanwhile (finger 3 at the end of its reach, or gravity
    balanced by the pinch's friction)."""
    hist = ph.memo.setdefault("hist", [])
    a = float(o.extra.get("pinch_angle", 0.0))
    if not o.in_contact[PUSHER]:
        hist.clear()
        return False
    hist.append((o.t_phase, a))
    while hist and hist[0][0] < o.t_phase - STALL_S:
        hist.pop(0)
    return bool(o.t_phase - hist[0][0] >= STALL_S - 0.01
                and abs(a - hist[0][1]) < np.deg2rad(STALL_DEG))


PUSH = FingerCommand("pusher", force=PUSH_DEPTH, zero_weights=("roll",))


def cycle(tag: str, lever: float, with_return: bool = True) -> list[Phase]:
    """Place, approach, touch, push (to ``PUSH_DEG`` or a stall), return (one cycle).

    ``lever`` > 0: finger 3 below the pinch axis on the palm side pushes the cylinder away
    from the palm; < 0: above it, the same push turns the cylinder toward the palm.
    """
    near = lambda o: o.distances[PUSHER] < 0.0035  # noqa: E731
    touching = lambda o: o.in_contact[PUSHER]  # noqa: E731
    free_in = FingerCommand("free", v_ref=_v(sep=LINEAR_STEP))
    where = "below" if lever > 0 else "above"
    push = Steered(f"push_{tag}", _cmd(PUSH), 2.5, until_name=f"{PUSH_DEG} deg about the pinch "
                   "axis or stalled", steer=push_steer(1.0))
    push.until = lambda o, ph=push: (abs(o.extra.get("pinch_angle", 0.0))
                                     >= np.deg2rad(PUSH_DEG) or stalled(o, ph))
    phases = [
        Steered(f"place_{tag}", _cmd(FingerCommand("free")), 6.0, until=placed(lever),
                until_name=f"finger 3 facing the push direction {where} the pinch",
                steer=place_steer(lever)),
        Phase(f"approach_{tag}", _cmd(free_in), 1.5, until=near, until_name="finger 3 near"),
        # Touching at the push's force: until contact the controller releases a pusher's
        # normal to it (hom.sim.controller), so it closes the last millimetres.
        Phase(f"touch_{tag}", _cmd(PUSH), 1.0, until=touching, until_name="finger 3 touches"),
        push,
    ]
    if with_return:
        back = lambda o: (o.t_phase > 0.1  # noqa: E731
                          and abs(o.extra.get("tilt_about_pinch", 1.0)) <= np.deg2rad(RETURN_DEG))
        phases.append(Steered(f"return_{tag}", _cmd(PUSH), 2.5, until=back,
                              until_name="back to near vertical", steer=push_steer(-1.0)))
    return phases


def release(tag: str) -> Phase:
    """Finger 3 breaks contact (free, ``v_sep`` negative) before switching sides."""
    lost = lambda o: o.distances[PUSHER] > 0.006  # noqa: E731
    return Phase(f"release_{tag}", _cmd(FingerCommand("free", v_ref=_v(sep=-LINEAR_STEP))),
                 1.0, until=lost, until_name="finger 3 clear of the cylinder")


def timeline(config: HandConfig, below: float = BELOW) -> Timeline:
    """The whole run; ``below``: finger 3's lever arm under the pinch for the pushes away
    from the palm."""
    pick = pick_phases(config)
    for ph in pick:  # the pinch as a revolute joint: the object may spin between the fingers
        ph.command = Command(fingers={k: FingerCommand(fc.mode, fc.v_ref, fc.force, ("spin",))
                                      for k, fc in ph.command.fingers.items()},
                             palm_twist=ph.command.palm_twist)
    touching3 = lambda o: o.t_phase > 0.2 and all(o.in_contact[k] for k in (1, 2, 3))  # noqa: E731
    tripod = FingerCommand("tripod", force=PUSH_DEPTH, zero_weights=("spin", "roll"))
    final = [
        Phase("tripod_close", _cmd(tripod, tripod=True, depth=PINCH_DEPTH), 1.0,
              until=touching3, until_name="three fingers in contact"),
        Phase("tripod_hold", _cmd(tripod, tripod=True, depth=PINCH_DEPTH), 1.0),
    ]
    loosen = Steered("loosen", _cmd(depth=PINCH_DEPTH), LOOSEN_S, steer=loosen_steer)
    return Timeline([*pick, loosen, *cycle("1", below), release("a"), *cycle("2", -ABOVE),
                     release("b"), *cycle("3", below, with_return=False), *final])


def lever_arm(pregrasp_below: float) -> float:
    """Finger 3's lever arm for the pushes away from the palm: ``BELOW``, or, if the pusher
    pregrasp presses lower, ``PLACED_TOL`` above that (the placed band then ends where the
    pregrasp presses, which the finger reaches with its joints inside their limits)."""
    return float(max(BELOW, pregrasp_below - PLACED_TOL))


SNAPSHOT_PHASES = ("hold", "push_1", "return_1", "place_2", "push_2", "return_2", "push_3",
                   "tripod_hold")


def run(config: HandConfig, out: Path, hand_path=None, progress: bool = True) -> Result:
    pp = pusher_pregrasp(config, hand_path=hand_path)
    config = replace(config, pregrasp=pp.pregrasp)
    tl = timeline(config, below=lever_arm(pp.below))
    ex = execute(NAME, config, tl, out, hand_path=hand_path, progress=progress,
                 snapshot_phases=SNAPSHOT_PHASES, align_object_to_pinch=PAIR)
    r, log, wall, build_s = ex.run, ex.log, ex.wall_s, ex.build_s
    metrics, ok, notes = pin_pusher_metrics(log, r.sim.cylinder, r.controller.timeline)
    sim_time = float(r.simulator.get_context().get_time())
    metrics["pregrasp"] = {"distances_mm": [round(d * 1e3, 2) for d in pp.distances],
                           "antipodal": round(pp.antipodal, 3),
                           "push_alignment": round(pp.push_alignment, 3),
                           "below_mm": round(pp.below * 1e3, 1)}
    metrics["transitions"] = [(round(t, 3), n) for t, n in r.controller.timeline.transitions]
    metrics["build_s"] = round(build_s, 2)
    metrics["profile"] = profile_summary(log, wall)
    metrics["controller_update_median_ms"] = float(np.median([x.update_s for x in log]) * 1e3)
    res = Result(NAME, config.name, ok, sim_time, wall, metrics, notes)
    res.write(out)
    t, ref, meas = pinch_velocity(log)
    np.savez_compressed(out / "trajectory.npz", t=t, phase=np.array([x.phase for x in log]),
                        pinch_velocity_ref=ref, pinch_velocity=meas,
                        object_pose=np.array([x.object_pose for x in log]),
                        q=np.array([x.q for x in log]), v=np.array([x.v for x in log]),
                        v_meas_pusher=np.array([x.v_meas.get(PUSHER, np.zeros(6)) for x in log]))
    plot_tracking(out / f"{NAME}.png", t, ref, meas,
                  f"{config.name}: object pinch velocity V_PM (pusher finger 3)")
    # The paper's Fig. 3 bottom block also shows the pusher's relative contact velocities:
    # small linear parts while the cylinder turns mean finger 3 rolls rather than slides.
    v3 = np.array([x.v_meas.get(PUSHER, np.full(6, np.nan)) for x in log])
    r3 = np.array([x.v_ref.get(PUSHER, np.full(6, np.nan)) for x in log])
    plot_tracking(out / f"{NAME}-finger3.png", t, r3, v3,
                  f"{config.name}: finger 3 relative contact velocity V_L0L1")
    return res


def pinch_velocity(log):
    """The object's pinch velocity ``V^b_PM = Ad(T_MB0) V^b_PB0`` and its reference."""
    from hom.spatial import adjoint, inv_T

    t = np.array([x.t for x in log])
    ref, meas = np.zeros((len(log), 6)), np.zeros((len(log), 6))
    for i, x in enumerate(log):
        if x.pinch_frame is None or PUSHER not in x.object_ref:
            continue
        Ad = adjoint(inv_T(x.pinch_frame))
        meas[i] = Ad @ x.object_twist
        ref[i] = Ad @ x.object_ref[PUSHER]
    return t, ref, meas


def pin_pusher_metrics(log, cyl, tl: Timeline):
    """Rotation per cycle, pinch-velocity tracking, the pusher's sliding, cycles, tripod.

    ``rotation_push_deg`` / ``rotation_pull_deg``: the largest rotation about the pinch axis,
    away from / toward the palm, in the first / second push, from where the cylinder hung
    when finger 3 first touched it (M set: the pinch joint's zero); ``tilt_from_vertical_deg``
    the same from the vertical (they differ where the pinch held the cylinder off vertical);
    ``turned_per_push_deg`` (and ``cycles``) the rotation from where each push began.

    ``rmse_ratio`` is over the rotating phases (push, return), per component of the object
    pinch velocity ``V^b_PM`` divided by the step size (40 deg/s, 20 mm/s);
    ``max_slide_speed_mps`` is finger 3's ``|v_slide|`` in contact while rotating.
    """
    phase = np.array([x.phase for x in log])
    _, ref, meas = pinch_velocity(log)
    angles = np.array(_angles(log))  # rad about M's x, from the pose where M was set
    m: dict = {}
    away = _push_sign(angles, phase)
    turned = {tag: _turned(angles, phase, f"push_{tag}", away * (-1.0 if tag == "2" else 1.0))
              for tag in ("1", "2", "3")}
    tilts = _tilts(log)
    m["tilt_from_vertical_deg"] = {}
    for key, name, sign in (("push", "push_1", away), ("pull", "push_2", -away)):
        sel = phase == name
        if not sel.any():
            m[f"rotation_{key}_deg"], m["tilt_from_vertical_deg"][key] = 0.0, None
            continue
        m[f"rotation_{key}_deg"] = float(np.degrees((sign * angles[sel]).max()))
        m["tilt_from_vertical_deg"][key] = round(float(np.degrees(np.nanmax(sign * tilts[sel]))),
                                                 2)
    m["turned_per_push_deg"] = {tag: round(float(np.degrees(v)), 2) for tag, v in turned.items()}
    rotating = np.array([p.startswith(("push_", "return_")) for p in phase])
    m["rmse_ratio"] = {}
    if rotating.any():
        for k, key in enumerate(TWIST_KEYS):
            err = meas[rotating, k] - ref[rotating, k]
            m["rmse_ratio"][key] = float(np.sqrt(np.mean(err**2)) / step_magnitude(k))
    slide = [float(np.linalg.norm(x.v_meas[PUSHER][4:6])) for x, rot in zip(log, rotating,
                                                                            strict=True)
             if rot and x.contact.get(PUSHER) and PUSHER in x.v_meas]
    m["max_slide_speed_mps"] = float(max(slide)) if slide else None
    m["mean_slide_speed_mps"] = float(np.mean(slide)) if slide else None
    names = [n for _, n in tl.transitions]
    m["cycles"] = sum(1 for tag in ("1", "2")
                      if f"return_{tag}" in names and turned[tag] >= np.deg2rad(MIN_CYCLE_DEG))
    tail = log[-10:]
    low = lowest_point_z(log[-1].object_pose, cyl.radius, cyl.height)
    held3 = all(all(x.contact.get(k, False) for k in (1, 2, 3)) for x in tail)
    m["tripod"] = bool(held3 and low > 0.002 and "tripod_hold" in names)
    held2 = all(all(x.contact.get(k, False) for k in PAIR) for x in tail)
    m["dropped"] = bool(not held2 or low < 0.001)
    completed = tl.finished or names[-1] == "tripod_hold"
    notes: list[str] = []
    if m["cycles"] < 2:
        notes.append(f"{m['cycles']} rotation cycle(s) completed; phases: {' > '.join(names)}")
    timed_out = timed_out_phases(tl)
    if timed_out:
        notes.append("phases ended on their time limit: " + ", ".join(timed_out))
    ok = bool(completed and m["tripod"] and not m["dropped"] and m["cycles"] >= 2)
    return m, ok, notes



def _angles(log):
    from hom.spatial import log_so3

    out, R0, frame = [], None, None
    for x in log:
        if x.pinch_frame is None:
            R0, frame = None, None
            out.append(0.0)
            continue
        R_WM = x.object_pose[:3, :3] @ x.pinch_frame[:3, :3]
        if R0 is None or frame is not x.pinch_frame and not np.allclose(frame, x.pinch_frame):
            R0, frame = R_WM, x.pinch_frame
        out.append(float(log_so3(R0.T @ R_WM)[0]))
    return out


def _tilts(log) -> np.ndarray:
    """The cylinder's axis from the vertical about the pinch axis (M's x), rad, signed as the
    rotation about it (0 upright; NaN while M is not set): ``tilt_about_pinch``."""
    from hom.subassembly import tilt_about

    out = np.full(len(log), np.nan)
    for i, x in enumerate(log):
        if x.pinch_frame is not None:
            out[i] = tilt_about(x.object_pose[:3, :3] @ x.pinch_frame[:3, 0],
                                x.object_pose[:3, 2])
    return out


def _push_sign(angles: np.ndarray, phase: np.ndarray) -> float:
    """+1 if the first push turned the cylinder to positive angles about M's x (away from the
    palm), -1 otherwise."""
    sel = phase == "push_1"
    return 1.0 if not sel.any() or angles[sel][-1] >= angles[sel][0] else -1.0


def _turned(angles: np.ndarray, phase: np.ndarray, phase_name: str, sign: float) -> float:
    """How far (rad) a push phase turned the cylinder in its direction ``sign`` from where the
    phase began."""
    sel = np.flatnonzero(phase == phase_name)
    if sel.size == 0:
        return 0.0
    a = sign * angles[sel]
    return float(a.max() - a[0])
