"""Experiment 3 (Results C): rotate the cylinder about the pinch axis, then a tripod grasp.

Fingers 1 and 2 pick the cylinder up in a pinch (as in experiment 2, with ``w_spin`` zero
so the object can turn between them: the pinch acts as a revolute joint). Finger 3 becomes
a pusher, the pinch's actuator: its object twist reference is eq. 3 with the single scalar
``s``.

1. *place*: finger 3, free, slides around the cylinder at a constant distance (``v_slide``
   references steered by the observations ``facing_3``, ``below_3`` of
   :func:`hom.subassembly.pusher_guidance`) until its normal is across the pinch axis, on the
   palm side and below the pinch (a lever arm); then it approaches and touches;
2. *push*: ``s`` = 40 deg/s (signed by ``pusher_side``, into the finger) until the rotation
   about the pinch axis reaches ``PUSH_DEG`` (or the time limit: the finger ran out of reach);
3. *return*: ``s`` negated; finger 3 keeps contact while the cylinder swings back under
   gravity to near vertical;
4. *release* and *place* on the far side; *pull*: it turns the cylinder toward the palm
   and lets it return (the second cycle);
5. finger 3 switches sides again, pushes, and the three fingers form a **tripod** grasp.

Phases change on events (contact made or lost, angle reached, side switched), with time
limits so a hand that cannot reach still ends the run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hom.commands import TWIST_KEYS, Command, FingerCommand, Observation, Phase, Timeline
from hom.experiments.common import (
    ANGULAR_STEP,
    LINEAR_STEP,
    Result,
    execute,
    plot_tracking,
    step_magnitude,
    timed_out_phases,
)
from hom.experiments.pinch_twist import PAIR, PINCH_DEPTH, lowest_point_z, pick_phases
from hom.gcf import contact_velocity as _v
from hom.hands.config import HandConfig

NAME = "pin-pusher"
PUSHER = 3
PUSH_DEG = 30.0
RETURN_DEG = 4.0
PUSH_DEPTH = 0.008  # m, the pusher's reference penetration
PLACE_SPEED = 0.025  # m/s, v_slide while finger 3 moves around the cylinder
PLACE_DISTANCE = 0.008  # m, the distance kept while moving around
BELOW = 0.015  # m, the lever arm wanted below the pinch axis
FACING = 0.7  # n3 . (push direction) wanted before approaching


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


def _cmd(pusher: FingerCommand | None = None, s: float = 0.0,
         tripod: bool = False) -> Command:
    pinch = FingerCommand("tripod" if tripod else "pinch", force=PINCH_DEPTH,
                          zero_weights=("spin", "roll"))
    fingers = {k: pinch for k in PAIR}
    if pusher is not None:
        fingers[PUSHER] = pusher
    return Command(fingers=fingers, s=s)


def _g(o: Observation, key: str, default: float = 0.0) -> float:
    return float(o.extra.get(f"{key}_{PUSHER}", default))


def place_steer(sign: float) -> Callable:
    """Finger 3 free: slide around the cylinder (at ``PLACE_DISTANCE``) until its normal faces
    ``sign`` times the push direction, ``BELOW`` below the pinch axis."""

    def steer(o: Observation, ph: Phase) -> Command:
        if f"facing_{PUSHER}" not in o.extra:
            return _cmd(FingerCommand("free"))
        facing = sign * _g(o, "facing")
        ty, tz = sign * _g(o, "to_push_y"), sign * _g(o, "to_push_z")
        dy, dz = 0.0, 0.0
        if _g(o, "below") < BELOW:
            dy, dz = _g(o, "down_y"), _g(o, "down_z")
        if facing < -0.5:  # (nearly) opposite: go around the side first
            ty += _g(o, "around_y")
            tz += _g(o, "around_z")
        if facing >= FACING:
            ty, tz = 0.0, 0.0
        vy, vz = ty + dy, tz + dz
        m = np.hypot(vy, vz)
        scale = PLACE_SPEED / m if m > 1e-6 else 0.0
        sep = float(np.clip(5.0 * (o.distances[PUSHER] - PLACE_DISTANCE), -LINEAR_STEP,
                            LINEAR_STEP))
        return _cmd(FingerCommand("free", v_ref=_v(sep, vy * scale, vz * scale)))

    return steer


def placed(sign: float) -> Callable:
    return lambda o: (f"facing_{PUSHER}" in o.extra and sign * _g(o, "facing") >= FACING
                      and _g(o, "below") >= BELOW)


def push_steer(sign: float) -> Callable:
    """Finger 3 a pusher: ``s`` pushes into the cylinder (by ``pusher_side`` at the phase's
    start), times ``sign`` (+1 push, -1 let it return)."""

    def steer(o: Observation, ph: Steered) -> Command:
        side = ph.memo.setdefault("side", o.extra.get("pusher_side", 1.0))
        return _cmd(PUSH, s=sign * side * ANGULAR_STEP)

    return steer


PUSH = FingerCommand("pusher", force=PUSH_DEPTH, zero_weights=("roll",))


def cycle(tag: str, face: float = 1.0, with_return: bool = True) -> list[Phase]:
    """Place, approach, touch, push to ``PUSH_DEG``, return to near vertical (one cycle).

    ``face`` +1: finger 3 on the palm side pushes the cylinder away from the palm; -1: on
    the far side, it pulls it toward the palm.
    """
    near = lambda o: o.distances[PUSHER] < 0.0035  # noqa: E731
    touching = lambda o: o.in_contact[PUSHER]  # noqa: E731
    reached = lambda o: abs(o.extra.get("pinch_angle", 0.0)) >= np.deg2rad(PUSH_DEG)  # noqa: E731
    back = lambda o: (o.t_phase > 0.1  # noqa: E731
                      and abs(o.extra.get("pinch_angle", 0.0)) <= np.deg2rad(RETURN_DEG))
    free_in = FingerCommand("free", v_ref=_v(sep=LINEAR_STEP))
    phases = [
        Steered(f"place_{tag}", _cmd(FingerCommand("free")), 4.0, until=placed(face),
                until_name="finger 3 facing the push direction below the pinch",
                steer=place_steer(face)),
        Phase(f"approach_{tag}", _cmd(free_in), 1.5, until=near, until_name="finger 3 near"),
        Phase(f"touch_{tag}", _cmd(PUSH), 1.0, until=touching, until_name="finger 3 touches"),
        Steered(f"push_{tag}", _cmd(PUSH), 2.5, until=reached,
                until_name=f"{PUSH_DEG} deg about the pinch axis", steer=push_steer(1.0)),
    ]
    if with_return:
        phases.append(Steered(f"return_{tag}", _cmd(PUSH), 2.5, until=back,
                              until_name="back to near vertical", steer=push_steer(-1.0)))
    return phases


def release(tag: str) -> Phase:
    """Finger 3 breaks contact (free, ``v_sep`` negative) before switching sides."""
    lost = lambda o: o.distances[PUSHER] > 0.006  # noqa: E731
    return Phase(f"release_{tag}", _cmd(FingerCommand("free", v_ref=_v(sep=-LINEAR_STEP))),
                 1.0, until=lost, until_name="finger 3 clear of the cylinder")


def timeline(config: HandConfig) -> Timeline:
    pick = pick_phases(config)
    for ph in pick:  # the pinch as a revolute joint: the object may spin between the fingers
        ph.command = Command(fingers={k: FingerCommand(fc.mode, fc.v_ref, fc.force, ("spin",))
                                      for k, fc in ph.command.fingers.items()},
                             palm_twist=ph.command.palm_twist)
    touching3 = lambda o: o.t_phase > 0.2 and all(o.in_contact[k] for k in (1, 2, 3))  # noqa: E731
    tripod = FingerCommand("tripod", force=PUSH_DEPTH, zero_weights=("spin", "roll"))
    final = [
        Phase("tripod_close", _cmd(tripod, tripod=True), 1.0, until=touching3,
              until_name="three fingers in contact"),
        Phase("tripod_hold", _cmd(tripod, tripod=True), 1.0),
    ]
    return Timeline([*pick, *cycle("1", 1.0), release("a"), *cycle("2", -1.0), release("b"),
                     *cycle("3", 1.0, with_return=False), *final])


SNAPSHOT_PHASES = ("hold", "push_1", "return_1", "place_2", "push_2", "return_2", "push_3",
                   "tripod_hold")


def run(config: HandConfig, out: Path, hand_path=None, progress: bool = True) -> Result:
    tl = timeline(config)
    ex = execute(NAME, config, tl, out, hand_path=hand_path, progress=progress,
                 snapshot_phases=SNAPSHOT_PHASES, align_object_to_pinch=PAIR)
    r, log, wall, build_s = ex.run, ex.log, ex.wall_s, ex.build_s
    metrics, ok, notes = pin_pusher_metrics(log, r.sim.cylinder, r.controller.timeline)
    sim_time = float(r.simulator.get_context().get_time())
    metrics["transitions"] = [(round(t, 3), n) for t, n in r.controller.timeline.transitions]
    metrics["build_s"] = round(build_s, 2)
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

    ``rmse_ratio`` is over the rotating phases (push, return), per component of the object
    pinch velocity ``V^b_PM`` divided by the step size (40 deg/s, 20 mm/s);
    ``max_slide_speed_mps`` is finger 3's ``|v_slide|`` in contact while rotating.
    """
    phase = np.array([x.phase for x in log])
    _, ref, meas = pinch_velocity(log)
    angles = np.abs(np.array(_angles(log)))
    m: dict = {}
    for key, name in (("rotation_push_deg", "push_1"), ("rotation_pull_deg", "push_2")):
        sel = phase == name
        m[key] = float(np.degrees(angles[sel].max())) if sel.any() else 0.0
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
                      if f"return_{tag}" in names and _reached(angles, phase, f"push_{tag}"))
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


def _reached(angles: np.ndarray, phase: np.ndarray, phase_name: str) -> bool:
    sel = phase == phase_name
    return bool(sel.any()) and float(angles[sel].max()) >= np.deg2rad(PUSH_DEG) * 0.8
