"""Experiment 1 (Results A): finger 2 moves around the cylinder without contact.

Each hand starts at its pregrasp near pinching the cylinder with fingers 1 and 2. Finger 2
is a free finger; each of the six scalars of ``V^b_L0L1,ref`` is stepped in turn (40 deg/s,
20 mm/s), all others zero. Each step is a doublet, + then − (− then + for ``v_sep``, so the
finger backs off before it approaches), so the finger ends each step where it began and
never runs into its joint limits or the cylinder; every half counts as one step.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hom.commands import Command, FingerCommand, Phase, Timeline
from hom.experiments.common import (
    Result,
    doublet_phases,
    execute,
    plot_tracking,
    profile_summary,
    step_tracking,
)
from hom.hands.config import HandConfig

NAME = "free-motion"
SETTLE_S = 0.3
HALF_S = 0.5
REST_S = 0.2
FINGER = 2


def timeline(half: float | None = None, rest: float | None = None) -> Timeline:
    """Settle, then a doublet on each component of finger 2's ``V^b_L0L1,ref``."""
    half = HALF_S if half is None else half
    rest = REST_S if rest is None else rest

    def command(v: np.ndarray) -> Command:
        return Command(fingers={FINGER: FingerCommand(mode="free", v_ref=v)})

    return Timeline([Phase("settle", Command(), SETTLE_S),
                     *doublet_phases(command, half=half, rest=rest, first_negative=("vx",))])


def metrics_from_log(log) -> tuple[dict, bool, list[str]]:
    """``rmse_ratio`` per axis, the sign check per step and the minimum clearance."""
    phase = np.array([r.phase for r in log])
    ref = np.array([r.v_ref.get(FINGER, np.zeros(6)) for r in log])
    meas = np.array([r.v_meas.get(FINGER, np.zeros(6)) for r in log])
    rmse, ok, notes = step_tracking(phase, ref, meas)
    clear = [r.clearance.get(FINGER) for r in log if FINGER in r.clearance]
    min_clear = float(min(clear)) if clear else float("nan")
    return {"rmse_ratio": rmse, "min_clearance_m": min_clear}, all(ok.values()), notes


def run(config: HandConfig, out: Path, hand_path=None, progress: bool = True) -> Result:
    """Run experiment 1 on one hand; write result.json, trajectory.npz and the plot."""
    tl = timeline()
    ex = execute(NAME, config, tl, out, hand_path=hand_path, progress=progress,
                 watch_fingers=(FINGER,))
    log, wall, build_s, t_end, sim_time = ex.log, ex.wall_s, ex.build_s, ex.t_end, ex.sim_time_s
    metrics, signs_ok, notes = metrics_from_log(log)
    completed = sim_time >= t_end - 1e-6
    touched = not metrics["min_clearance_m"] > 0.0
    if touched:
        notes.append("finger 2 touched the cylinder")
    success = bool(completed and not touched and signs_ok)
    upd = np.array([x.update_s for x in log])
    sol = np.array([x.solve_s for x in log if x.solve_s > 0])
    metrics["controller_update_median_ms"] = float(np.median(upd) * 1e3)
    metrics["planner_solve_median_us"] = float(np.median(sol) * 1e6) if sol.size else None
    metrics["build_s"] = round(build_s, 2)
    metrics["profile"] = profile_summary(log, wall)
    res = Result(NAME, config.name, success, sim_time, wall, metrics, notes)
    out.mkdir(parents=True, exist_ok=True)
    res.write(out)
    save_trajectory(out / "trajectory.npz", log)
    tt = np.array([x.t for x in log])
    ref = np.array([x.v_ref.get(FINGER, np.zeros(6)) for x in log])
    meas = np.array([x.v_meas.get(FINGER, np.zeros(6)) for x in log])
    plot_tracking(out / f"{NAME}.png", tt, ref, meas,
                  f"{config.name}: finger 2 relative contact velocity (V_L0L1), no contact")
    return res


def save_trajectory(path: Path, log) -> None:
    """Time, references, measured relative contact velocities and joint states."""
    np.savez_compressed(
        path,
        t=np.array([x.t for x in log]),
        phase=np.array([x.phase for x in log]),
        v_ref=np.array([x.v_ref.get(FINGER, np.zeros(6)) for x in log]),
        v_meas=np.array([x.v_meas.get(FINGER, np.zeros(6)) for x in log]),
        q=np.array([x.q for x in log]),
        v=np.array([x.v for x in log]),
        theta_ref=np.array([x.theta_ref for x in log]),
        u_ref=np.array([x.u_ref for x in log]),
        clearance=np.array([x.clearance.get(FINGER, np.nan) for x in log]),
    )
