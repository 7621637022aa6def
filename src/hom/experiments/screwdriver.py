"""Experiment 4 (Results D, the paper's Fig. 1): pick up, load and wield a precision screwdriver.

The screwdriver (:class:`hom.objects.screwdriver.ScrewdriverSpec`, non-convex: compliant
convex parts for contact and GCFs, its own mesh for the geodesic tracer) lies on the table.
The same weights and gains as the other experiments; every phase change is an event.

* **pick**: fingers 1 and 3 close as a pinch (``v_sep``) near the cap end of the handle and
  squeeze hard enough to immobilize the tool (``GRIP_DEPTH``); the palm lifts it clear of the
  table (high enough for the tool to hang vertically below the pinch);
* **load**: the pinch loosens (``LOOSE_DEPTH``, ``w_spin`` zero: a revolute joint) and the
  tool swings about the pinch axis toward vertical under gravity; finger 2 approaches, makes
  contact and, as a pusher (eq. 3), turns it with ``s`` until its long axis is vertical; the
  pinch grips again and the palm moves down until the tip touches the table;
* **wield**: finger 2 presses the tool against the table; fingers 1 and 3 turn it about its
  long axis (object body ``w_z`` reference) until the turn reaches ``TURN_DEG`` or the
  fingers run out of range; they retract (break contact, slide back around the handle by
  the angle turned), make contact again and turn again: ``CYCLES`` retract-turn cycles.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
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

NAME = "screwdriver"
PAIR = (1, 3)
PUSHER = 2
CLOSE_SPEED = 0.02  # m/s, v_sep,ref while closing
GRIP_DEPTH = 0.03  # m, reference penetration while immobilized (~7 N)
LOOSE_DEPTH = 0.008  # m, while the tool swings about the pinch axis
LOOSEN_S = 2.0  # s, the ramp from GRIP_DEPTH to LOOSE_DEPTH
PUSH_DEPTH = 0.006  # m, finger 2 as pusher / pressing
LIFT_SPEED = 0.03  # m/s
DESCEND_SPEED = 0.03  # m/s
LIFT_MARGIN = 0.025  # m, the hanging tool's tip above the table after the lift
STATION_FROM_BACK = 0.018  # m, pinch station from the cap top (at 40 mm the tool slipped out)
TURN_RATE = ANGULAR_STEP  # rad/s, the object body w_z reference while turning
TURN_DEG = 35.0  # per turn, at most
CYCLES = 4
ALIGNED_DEG = 3.0
TIP_CONTACT = 0.0008  # m, tip height that counts as touching the table
SNAPSHOT_PHASES = ("settle", "lift", "swing", "align", "descend", "turn_1", "retract_1",
                   "turn_2", "turn_4")


def spec() -> OnRest:
    """The screwdriver on a tool rest (:mod:`hom.objects.rest`: lying flat on the table, it
    cannot be pinched at its equator by fingertips wider than it is tall)."""
    return OnRest(ScrewdriverSpec())


def request(sd) -> ToolPinchRequest:
    return ToolPinchRequest(pair=PAIR, station=sd.length - STATION_FROM_BACK)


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


def _pinch(force: float, v_sep: float = 0.0, zero: tuple[str, ...] = ()) -> FingerCommand:
    return FingerCommand("pinch", v_ref=_v(sep=v_sep), force=force, zero_weights=zero)


# Finger 2 as a pusher with s = 0 presses along its normal; the tool may spin under it.
PRESS = FingerCommand("pusher", force=PUSH_DEPTH, zero_weights=("roll", "spin"))


def _palm_up(R_WP: np.ndarray, speed: float) -> np.ndarray:
    return np.concatenate([np.zeros(3), R_WP.T @ np.array([0.0, 0.0, speed])])


def loosen_steer(o: Observation, ph: Phase) -> Command:
    """The pinch loosens gradually (``LOOSEN_S`` from the grip to ``LOOSE_DEPTH``): the tool
    starts to swing when the pinch's friction torque falls below gravity's, and swings slowly
    rather than dropping out of an abrupt release."""
    a = min(1.0, o.t_phase / LOOSEN_S)
    return _cmd(_pinch(GRIP_DEPTH + a * (LOOSE_DEPTH - GRIP_DEPTH), zero=("spin",)))


def align_steer(o: Observation, ph: Phase) -> Command:
    """Finger 2 turns the tool about the pinch axis toward vertical: ``s`` proportional to the
    signed tilt about M's x, capped at the paper's 40 deg/s step. The palm levels the pinch
    axis meanwhile (turning about the horizontal normal to it): with the axis sloped, the
    tool hangs off vertical by the slope whatever ``s`` does (wuji: 16.6 deg)."""
    a = float(o.extra.get("tilt_about_pinch", 0.0))
    s = float(np.clip(-4.0 * a, -ANGULAR_STEP, ANGULAR_STEP))
    return _cmd(_pinch(LOOSE_DEPTH, zero=("spin",)), PRESS, s=s,
                palm_twist=level_pinch_twist(o))


def level_pinch_twist(o: Observation) -> np.ndarray:
    """The palm body twist that levels the pinch axis ``x_M``: rotation about the horizontal
    ``h = z x x_M`` (a positive turn lowers ``x_M``'s upward part) at twice its slope
    (``pinch_incline``, rad/s), capped at 40 deg/s."""
    x = np.array([o.extra.get(f"pinch_axis_{c}", np.nan) for c in "xyz"])
    if o.palm_pose is None or not np.all(np.isfinite(x)):
        return np.zeros(6)
    h = cross3((0.0, 0.0, 1.0), x)
    n = np.linalg.norm(h)
    if n < 1e-6:
        return np.zeros(6)
    rate = float(np.clip(2.0 * np.arcsin(np.clip(x[2], -1.0, 1.0)), -ANGULAR_STEP,
                         ANGULAR_STEP))
    return np.concatenate([o.palm_pose[:3, :3].T @ (rate * h / n), np.zeros(3)])


def retract_steer(sign: float) -> Callable:
    """Fingers 1 and 3, free, slide around the handle (``sign`` -1: clockwise about the tool's
    z, back against the turn) at the distance they keep."""

    def steer(o: Observation, ph: Phase) -> Command:
        fingers = {}
        for k in PAIR:
            cy = float(o.extra.get(f"circ_y_{k}", 0.0))
            cz = float(o.extra.get(f"circ_z_{k}", 0.0))
            sep = float(np.clip(5.0 * (o.distances[k] - 0.005), -LINEAR_STEP, LINEAR_STEP))
            v = _v(sep, sign * LINEAR_STEP * cy, sign * LINEAR_STEP * cz)
            fingers[k] = FingerCommand("free", v_ref=v)
        fingers[PUSHER] = PRESS
        return Command(fingers=fingers)

    return steer


def _wrapped(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


def timeline(config: HandConfig, sd: ScrewdriverSpec, R_WP: np.ndarray) -> Timeline:
    station = request(sd).station
    lift_h = station + LIFT_MARGIN
    both_near = lambda o: all(o.distances[k] < 0.0035 for k in PAIR)  # noqa: E731
    both_touch = lambda o: o.t_phase > 0.2 and all(o.in_contact[k] for k in PAIR)  # noqa: E731
    hang = lambda o: o.t_phase > 0.4 and tilt(o) < np.deg2rad(20.0)  # noqa: E731
    near2 = lambda o: o.distances[PUSHER] < 0.0035  # noqa: E731
    touch2 = lambda o: o.in_contact[PUSHER]  # noqa: E731
    upright = lambda o: (o.t_phase > 0.3  # noqa: E731
                         and abs(o.extra.get("tilt_about_pinch", 1.0)) < np.deg2rad(ALIGNED_DEG)
                         and abs(o.extra.get("pinch_incline", 1.0)) < np.deg2rad(ALIGNED_DEG))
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
        Steered("swing", _cmd(_pinch(GRIP_DEPTH, zero=("spin",))), 4.0, until=hang,
                until_name="hanging within 20 deg of vertical", steer=loosen_steer),
        Phase("approach_2", _cmd(_pinch(LOOSE_DEPTH, zero=("spin",)),
                                 FingerCommand("free", v_ref=_v(sep=LINEAR_STEP))), 3.0,
              until=near2, until_name="finger 2 near"),
        Phase("touch_2", _cmd(_pinch(LOOSE_DEPTH, zero=("spin",)), PRESS), 1.5, until=touch2,
              until_name="finger 2 touches"),
        Steered("align", _cmd(_pinch(LOOSE_DEPTH, zero=("spin",)), PRESS), 4.0,
                until=lambda o: touch2(o) and upright(o),
                until_name=f"finger 2 in contact, within {ALIGNED_DEG} deg of vertical about "
                "the pinch axis, which is level",
                steer=align_steer),
        Phase("regrip", _cmd(grip, PRESS), 0.3),
        Phase("descend", _cmd(grip, PRESS, palm_twist=_palm_up(R_WP, -DESCEND_SPEED)),
              (lift_h + 0.02) / DESCEND_SPEED, until=on_table, until_name="tip on the table"),
        Phase("press", _cmd(grip, PRESS, palm_twist=_palm_up(R_WP, -0.005)), 0.3),
    ]
    for i in range(1, CYCLES + 1):
        phases += wield_cycle(str(i), last=i == CYCLES)
    return Timeline(phases)


def wield_cycle(tag: str, last: bool) -> list[Phase]:
    """Turn (fingers 1 and 3 roll the tool about its z), then retract and re-grasp."""
    turn = np.zeros(6)
    turn[2] = TURN_RATE

    memo: dict = {}

    def turned(o: Observation) -> bool:
        az = float(np.arctan2(o.object_pose[1, 0], o.object_pose[0, 0]))
        if o.t_phase <= 1e-9 or "turn" not in memo:
            memo["turn"] = az
        return abs(_wrapped(az - memo["turn"])) >= np.deg2rad(TURN_DEG)

    both_touch = lambda o: o.t_phase > 0.1 and all(o.in_contact[k] for k in PAIR)  # noqa: E731
    both_clear = lambda o: all(o.distances[k] > 0.004 for k in PAIR)  # noqa: E731
    both_near = lambda o: all(o.distances[k] < 0.0035 for k in PAIR)  # noqa: E731
    grip = _pinch(GRIP_DEPTH, zero=("roll",))
    phases = [
        Phase(f"turn_{tag}", _cmd(grip, PRESS, object_twist=turn), 2.5, until=turned,
              until_name=f"{TURN_DEG} deg about the long axis"),
    ]
    if last:
        phases.append(Phase("hold", _cmd(_pinch(GRIP_DEPTH), PRESS), 0.5))
        return phases

    def back(o: Observation) -> bool:
        az = {k: o.extra.get(f"azimuth_{k}") for k in PAIR}
        if any(v is None for v in az.values()):
            return False
        if o.t_phase <= 1e-9 or "back" not in memo:
            memo["back"] = az
        return all(_wrapped(az[k] - memo["back"][k]) <= -np.deg2rad(TURN_DEG) for k in PAIR)

    phases += [
        Phase(f"release_{tag}", Command(fingers={
            **{k: FingerCommand("free", v_ref=_v(sep=-LINEAR_STEP)) for k in PAIR},
            PUSHER: PRESS}), 0.6, until=both_clear, until_name="fingers 1 and 3 clear"),
        Steered(f"retract_{tag}", _cmd(None, PRESS), 1.5, until=back,
                until_name=f"fingers 1 and 3 {TURN_DEG} deg back around the tool",
                steer=retract_steer(-1.0)),
        Phase(f"reach_{tag}", _cmd(_pinch(0.0, CLOSE_SPEED), PRESS), 0.8, until=both_near,
              until_name="fingers 1 and 3 near"),
        Phase(f"regrasp_{tag}", _cmd(_pinch(LOOSE_DEPTH), PRESS), 0.8, until=both_touch,
              until_name="fingers 1 and 3 in contact"),
        Phase(f"tighten_{tag}", _cmd(_pinch(GRIP_DEPTH), PRESS), 0.3),
    ]
    return phases


# ---------------------------------------------------------------------- run and metrics
def run(config: HandConfig, out: Path, hand_path=None, progress: bool = True) -> Result:
    from pydrake.math import RigidTransform, RollPitchYaw

    sd = spec()
    tp = tool_pregrasp(config, sd, request(sd), hand_path)
    X_OP = RigidTransform(RollPitchYaw(tp.pregrasp.palm_rpy), tp.pregrasp.palm_xyz)
    R_WP = sd.rest_pose(0.0).multiply(X_OP).rotation().matrix()
    cfg = replace(config, pregrasp=tp.pregrasp)
    tl = timeline(cfg, sd, R_WP)
    ex = execute(NAME, cfg, tl, out, hand_path=hand_path, progress=progress,
                 snapshot_phases=SNAPSHOT_PHASES, obj=sd, observe_tool_axis=True)
    log = ex.log
    metrics, ok, notes = screwdriver_metrics(log, sd, ex.run.controller.timeline)
    metrics["pregrasp"] = {"distances_mm": [round(d * 1e3, 2) for d in tp.distances],
                           "antipodal": round(tp.antipodal, 3),
                           "table_clearance_mm": round(tp.table_clearance * 1e3, 2)}
    metrics["transitions"] = [(round(t, 3), n) for t, n in ex.run.controller.timeline.transitions]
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
    wield = np.isin(kind, ("press", "turn", "release", "retract", "reach", "regrasp", "tighten",
                           "hold"))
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
    ok = bool(m["picked"] and m["loaded_tilt_deg"] is not None and m["loaded_tilt_deg"] <= 10
              and m["tip_on_table"] >= 0.9 and m["turn_cycles"] >= 3 and m["turned_deg"] >= 90
              and not m["dropped"] and (tl.finished or names[-1] == "hold"))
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
