"""Experiment 3 (Results C): rotate the cylinder about the pinch axis, then a tripod grasp.

Fingers 1 and 2 pick the cylinder up in a pinch (as in experiment 2, with ``w_spin`` zero
so the object can turn between them: the pinch acts as a revolute joint). Finger 3 becomes
a pusher, the pinch's actuator: its object twist reference is eq. 3 with the single scalar
``s``.

1. *push*: finger 3 touches and pushes the cylinder away (``s`` = +40 deg/s) until the
   rotation about the pinch axis reaches ``PUSH_DEG`` (or the finger runs out of reach);
2. *return*: ``s`` negated; finger 3 keeps contact while the cylinder swings back under
   gravity to near vertical;
3. *switch*: finger 3 breaks contact, moves around the cylinder (a single ``v_slide,z``
   reference traces its surface at constant distance) to its other side, and makes contact;
4. *pull*: it turns the cylinder the other way (toward the palm) and lets it return;
5. finger 3 switches sides again, pushes, and the three fingers form a **tripod** grasp.

Phases change on events (contact made or lost, angle reached, side switched), with time
limits so a hand that cannot reach still ends the run.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from hom.commands import Command, FingerCommand, Phase, Timeline
from hom.experiments.common import ANGULAR_STEP, LINEAR_STEP, Result, plot_tracking
from hom.experiments.pinch_twist import PAIR, PINCH_DEPTH, lowest_point_z, pick_phases
from hom.gcf import SEP, SLIDE
from hom.hands.config import HandConfig
from hom.sim.runner import advance, build_run

NAME = "pin-pusher"
PUSHER = 3
PUSH_DEG = 30.0
RETURN_DEG = 4.0
PUSH_DEPTH = 0.008  # m, the pusher's reference penetration


def _cmd(pusher: FingerCommand | None = None, s: float = 0.0,
         tripod: bool = False) -> Command:
    pinch = FingerCommand("tripod" if tripod else "pinch", force=PINCH_DEPTH,
                          zero_weights=("spin", "roll"))
    fingers = {k: pinch for k in PAIR}
    if pusher is not None:
        fingers[PUSHER] = pusher
    return Command(fingers=fingers, s=s)


def _v(sep: float = 0.0, slide_z: float = 0.0) -> np.ndarray:
    v = np.zeros(6)
    v[SEP] = sep
    v[SLIDE[1]] = slide_z
    return v


def cycle(tag: str, push_sign: float = 1.0) -> list[Phase]:
    """Approach, touch, push to ``PUSH_DEG``, return to near vertical (one rotation cycle)."""
    near = lambda o: o.distances[PUSHER] < 0.0035  # noqa: E731
    touching = lambda o: o.in_contact[PUSHER]  # noqa: E731
    reached = lambda o: abs(o.extra.get("pinch_angle", 0.0)) >= np.deg2rad(PUSH_DEG)  # noqa: E731
    back = lambda o: abs(o.extra.get("pinch_angle", 0.0)) <= np.deg2rad(RETURN_DEG)  # noqa: E731
    free_in = FingerCommand("free", v_ref=_v(sep=LINEAR_STEP))
    push = FingerCommand("pusher", force=PUSH_DEPTH, zero_weights=("roll",))
    s = ANGULAR_STEP * push_sign
    return [
        Phase(f"approach_{tag}", _cmd(free_in), 2.0, until=near, until_name="finger 3 near"),
        Phase(f"touch_{tag}", _cmd(push), 1.0, until=touching, until_name="finger 3 touches"),
        Phase(f"push_{tag}", _cmd(push, s=s), 2.5, until=reached,
              until_name=f"{PUSH_DEG} deg about the pinch axis"),
        Phase(f"return_{tag}", _cmd(push, s=-s), 2.5, until=back,
              until_name="back to near vertical"),
    ]


def switch_sides(tag: str) -> list[Phase]:
    """Break contact, trace around the cylinder at constant distance to its other side."""
    lost = lambda o: o.distances[PUSHER] > 0.006  # noqa: E731
    side = {}

    def start(o):
        side.setdefault(tag, o.extra.get("pusher_side", 1.0))
        return False

    flipped = lambda o: o.extra.get("pusher_side", side.get(tag, 1.0)) != side.get(tag, 1.0)  # noqa: E731
    release = FingerCommand("free", v_ref=_v(sep=-LINEAR_STEP))
    around = FingerCommand("free", v_ref=_v(slide_z=LINEAR_STEP))
    return [
        Phase(f"release_{tag}", _cmd(release), 1.0, until=lambda o: start(o) or lost(o),
              until_name="finger 3 clear of the cylinder"),
        Phase(f"switch_{tag}", _cmd(around), 3.0, until=flipped,
              until_name="finger 3 on the other side"),
    ]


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
    return Timeline([*pick, *cycle("1"), *switch_sides("a"), *cycle("2"), *switch_sides("b"),
                     *cycle("3")[:3], *final])


def run(config: HandConfig, out: Path, hand_path=None, progress: bool = True) -> Result:
    tl = timeline(config)
    t0 = time.perf_counter()
    r = build_run(config, tl, hand_path=hand_path, align_object_to_pinch=PAIR)
    build_s = time.perf_counter() - t0
    t_end = tl.total_duration
    wall = advance(r, t_end, progress=progress, label=f"{NAME} {config.name}")
    log = r.controller.log
    r.close()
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
    phase = np.array([x.phase for x in log])
    t, ref, meas = pinch_velocity(log)
    rot = [x for x in log if x.phase.startswith(("push_", "return_"))]
    notes: list[str] = []
    angles = _angles(log)
    m: dict = {}
    push = [a for a, p in zip(angles, phase, strict=True) if p.startswith("push_1")]
    pull = [a for a, p in zip(angles, phase, strict=True) if p.startswith("push_2")]
    m["rotation_push_deg"] = float(np.degrees(max(np.abs(push)))) if push else 0.0
    m["rotation_pull_deg"] = float(np.degrees(max(np.abs(pull)))) if pull else 0.0
    mask = np.array([p.startswith(("push_", "return_")) for p in phase])
    keys = ("wx", "wy", "wz", "vx", "vy", "vz")
    m["rmse_ratio"] = {}
    if mask.any():
        for k, key in enumerate(keys):
            mag = ANGULAR_STEP if k < 3 else 0.02
            m["rmse_ratio"][key] = float(np.sqrt(np.mean((meas[mask, k] - ref[mask, k]) ** 2))
                                         / mag)
    slide = [np.linalg.norm(x.v_meas.get(PUSHER, np.zeros(6))[4:6]) for x in rot
             if x.contact.get(PUSHER)]
    m["max_slide_speed_mps"] = float(max(slide)) if slide else None
    m["mean_slide_speed_mps"] = float(np.mean(slide)) if slide else None
    names = [n for _, n in tl.transitions]
    cycles = 0
    for tag in ("1", "2"):
        if f"return_{tag}" in names and _reached(log, f"push_{tag}"):
            cycles += 1
    m["cycles"] = cycles
    tail = log[-10:]
    low = lowest_point_z(log[-1].object_pose, cyl.radius, cyl.height)
    held3 = all(all(x.contact.get(k, False) for k in (1, 2, 3)) for x in tail)
    m["tripod"] = bool(held3 and low > 0.002 and "tripod_hold" in names)
    held2 = all(all(x.contact.get(k, False) for k in PAIR) for x in tail)
    m["dropped"] = bool(not held2 or low < 0.001)
    completed = tl.finished or names[-1] == "tripod_hold"
    for p in ("approach", "touch", "push", "return", "release", "switch"):
        timed_out = [n for n in names if n.startswith(p)]
        del timed_out
    if cycles < 2:
        notes.append(f"{cycles} rotation cycle(s) completed; phases: {' > '.join(names)}")
    del rot, t
    ok = bool(completed and m["tripod"] and not m["dropped"] and cycles >= 2)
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


def _reached(log, phase_name: str) -> bool:
    angles = _angles(log)
    vals = [abs(a) for a, x in zip(angles, log, strict=True) if x.phase == phase_name]
    return bool(vals) and max(vals) >= np.deg2rad(PUSH_DEG) * 0.8
