"""Experiment 2 (Results B): pick up the cylinder in a pinch and move it by its body twist.

Fingers 1 and 2 form a pinch and close with a positive ``v_sep,ref`` until the anti-windup
clamp stops them just before contact; a constant pinching force (a reference penetration
distance) is commanded and the palm moves up, lifting the cylinder off the table. Then
``w_roll`` is set to zero (the fingers may roll) and each of the six scalars of the
reference object body twist is stepped in turn (40 deg/s, 20 mm/s; + then −), relative
contact velocity references zero.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hom.commands import Command, FingerCommand, Phase, Timeline
from hom.experiments.common import (
    LINEAR_STEP,
    Result,
    doublet_phases,
    execute,
    plot_tracking,
    profile_summary,
    step_tracking,
)
from hom.gcf import SEP
from hom.hands.config import HandConfig
from hom.sim.runner import Run, advance, build_run, palm_start_pose

NAME = "pinch-twist"
PAIR = (1, 2)
CLOSE_SPEED = 0.02  # m/s, v_sep,ref while closing
PINCH_DEPTH = 0.012  # m, reference penetration (force = k_imp * depth at first touch)
LIFT_SPEED = LINEAR_STEP
LIFT_S = 2.0
HALF_S = 0.5
REST_S = 0.2
SNAPSHOT_PHASES = ("settle", "grip", "hold", "twist_wx-1", "twist_wz+0", "twist_vz+0")


def pinch_command(v_sep: float = 0.0, force: float = 0.0, object_twist=None,
                  palm_twist=None, zero: tuple[str, ...] = ()) -> Command:
    """Fingers 1 and 2 in a pinch sharing ``v_sep`` and the object twist reference."""
    v = np.zeros(6)
    v[SEP] = v_sep
    fc = FingerCommand("pinch", v_ref=v, force=force, zero_weights=zero)
    return Command(fingers={k: fc for k in PAIR},
                   object_twist=np.zeros(6) if object_twist is None else object_twist,
                   palm_twist=np.zeros(6) if palm_twist is None else palm_twist)


def pick_phases(config: HandConfig, depth: float = PINCH_DEPTH) -> list[Phase]:
    """Close, squeeze, lift: the pick-up shared by experiments 2 and 3."""
    from hom.objects.cylinder import CylinderSpec

    R_WP = palm_start_pose(config, CylinderSpec()).rotation().matrix()
    up_P = R_WP.T @ np.array([0.0, 0.0, LIFT_SPEED])
    lift = np.concatenate([np.zeros(3), up_P])
    near = lambda o: all(o.distances[k] < 0.0035 for k in PAIR)  # noqa: E731
    touching = lambda o: o.t_phase > 0.3 and all(o.in_contact[k] for k in PAIR)  # noqa: E731
    return [
        Phase("settle", Command(), 0.2),
        Phase("close", pinch_command(v_sep=CLOSE_SPEED), 2.0, until=near,
              until_name="both fingers within the anti-windup distance"),
        Phase("squeeze", pinch_command(force=depth), 1.5, until=touching,
              until_name="both fingers in contact"),
        Phase("grip", pinch_command(force=depth), 0.2),
        Phase("lift", pinch_command(force=depth, palm_twist=lift), LIFT_S),
        Phase("hold", pinch_command(force=depth), 0.3),
    ]


def pick_up(config: HandConfig) -> tuple[Run, Timeline]:
    """The pick alone (:func:`pick_phases`: settle, close, squeeze, grip, lift, hold),
    simulated to its end headless; the closed run (its log: ``run.controller.log``) and its
    timeline."""
    tl = Timeline(pick_phases(config))
    r = build_run(config, tl, align_object_to_pinch=PAIR)
    try:
        advance(r, tl.total_duration, progress=False)
    finally:
        r.close()
    return r, tl


def timeline(config: HandConfig, half: float | None = None, rest: float | None = None) -> Timeline:
    half = HALF_S if half is None else half
    rest = REST_S if rest is None else rest

    def twist(v: np.ndarray) -> Command:
        return pinch_command(force=PINCH_DEPTH, object_twist=v, zero=("roll",))

    return Timeline([*pick_phases(config), *doublet_phases(twist, "twist_", half, rest)])


def lowest_point_z(X_WO: np.ndarray, radius: float, height: float) -> float:
    """The lowest point of a cylinder (frame at its centre, z along its axis)."""
    from hom.objects.cylinder import CylinderSpec

    return CylinderSpec(radius=radius, height=height).lowest_point_z(X_WO)


def pinch_metrics(log, radius: float, height: float, twist_prefix: str = "twist_",
                  fingers=PAIR) -> dict:
    """lifted, dropped, and per pinching finger slide and roll speeds in the twist phase."""
    phase = np.array([r.phase for r in log])
    in_twist = np.array([p.startswith(twist_prefix) for p in phase])
    low = np.array([lowest_point_z(r.object_pose, radius, height) for r in log])
    out: dict = {}
    out["lifted"] = bool(in_twist.any() and low[in_twist].min() > 0.002)
    # Dropped: the object left the hand (not held by both pinching fingers at the end, or
    # fallen back to the table after the lift).
    tail = log[-25:]
    held_end = all(all(r.contact.get(k, False) for k in fingers) for r in tail[-5:])
    lifted_any = bool((low > 0.005).any())
    out["dropped"] = bool(lifted_any and (not held_end or low[-1] < 0.001))
    out["min_lowest_point_m"] = float(low[in_twist].min()) if in_twist.any() else None
    for k in fingers:
        vm = np.array([r.v_meas.get(k, np.zeros(6)) for r in log])[in_twist]
        if vm.size == 0:
            continue
        out[f"finger{k}"] = {
            "max_slide_speed_mps": float(np.linalg.norm(vm[:, 4:6], axis=1).max()),
            "mean_slide_speed_mps": float(np.linalg.norm(vm[:, 4:6], axis=1).mean()),
            "mean_roll_speed_rps": float(np.linalg.norm(vm[:, 1:3], axis=1).mean()),
            "mean_spin_speed_rps": float(np.abs(vm[:, 0]).mean()),
        }
    grip = [r for r in log if r.phase == "grip" and all(k in r.normal for k in fingers[:2])]
    if grip:
        a, b = fingers[0], fingers[1]
        cosines = [float(-r.normal[a] @ r.normal[b]) for r in grip]
        out["pinch_normal_angle_deg"] = float(np.degrees(np.arccos(np.clip(np.mean(cosines),
                                                                           -1.0, 1.0))))
    forces = [r.force for r in log if r.phase.startswith(twist_prefix)]
    for k in fingers:
        vals = [f.get(k, 0.0) for f in forces]
        if vals:
            out.setdefault(f"finger{k}", {})["mean_force_N"] = float(np.mean(vals))
    return out


def run(config: HandConfig, out: Path, hand_path=None, progress: bool = True) -> Result:
    tl = timeline(config)
    ex = execute(NAME, config, tl, out, hand_path=hand_path, progress=progress,
                 snapshot_phases=SNAPSHOT_PHASES, align_object_to_pinch=PAIR)
    r, log, wall, build_s, t_end = ex.run, ex.log, ex.wall_s, ex.build_s, ex.t_end
    cyl = r.sim.cylinder
    phase = np.array([x.phase for x in log])
    ref = np.array([_object_ref(tl, p) for p in phase])
    meas = np.array([x.object_twist for x in log])
    rmse, ok, notes = step_tracking(phase, ref, meas, prefix="twist_")
    metrics = {"rmse_ratio": rmse, **pinch_metrics(log, cyl.radius, cyl.height)}
    metrics["sign_ok"] = ok
    metrics["transitions"] = [(round(t, 3), n) for t, n in r.controller.timeline.transitions]
    sim_time = float(r.simulator.get_context().get_time())
    completed = sim_time >= t_end - 1e-6 or r.controller.timeline.finished
    upd = np.array([x.update_s for x in log])
    metrics["controller_update_median_ms"] = float(np.median(upd) * 1e3)
    metrics["build_s"] = round(build_s, 2)
    metrics["profile"] = profile_summary(log, wall)
    success = bool(completed and metrics["lifted"] and not metrics["dropped"])
    res = Result(NAME, config.name, success, sim_time, wall, metrics, notes)
    res.write(out)
    save_log(out / "trajectory.npz", log, ref)
    tt = np.array([x.t for x in log])
    plot_tracking(out / f"{NAME}.png", tt, ref, meas,
                  f"{config.name}: object body twist V_PB0 in a pinch (fingers 1, 2)")
    return res


def _object_ref(tl: Timeline, phase_name: str) -> np.ndarray:
    for p in tl.phases:
        if p.name == phase_name:
            return p.command.object_twist
    return np.zeros(6)


def save_log(path: Path, log, object_ref: np.ndarray) -> None:
    """Time, phase, object twist reference and measurement, per-finger relative twists."""
    fingers = sorted({k for r in log for k in r.v_meas})
    np.savez_compressed(
        path,
        t=np.array([x.t for x in log]),
        phase=np.array([x.phase for x in log]),
        object_twist_ref=object_ref,
        object_twist=np.array([x.object_twist for x in log]),
        object_pose=np.array([x.object_pose for x in log]),
        fingers=np.array(fingers),
        v_ref=np.array([[x.v_ref.get(k, np.zeros(6)) for k in fingers] for x in log]),
        v_meas=np.array([[x.v_meas.get(k, np.zeros(6)) for k in fingers] for x in log]),
        contact=np.array([[x.contact.get(k, False) for k in fingers] for x in log]),
        force=np.array([[x.force.get(k, 0.0) for k in fingers] for x in log]),
        q=np.array([x.q for x in log]),
        v=np.array([x.v for x in log]),
        theta_ref=np.array([x.theta_ref for x in log]),
        u_ref=np.array([x.u_ref for x in log]),
    )
