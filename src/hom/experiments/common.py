"""What every experiment writes: ``result.json``, ``trajectory.npz`` and plots."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hom.allocator import loaded as loaded_allocator
from hom.commands import TWIST_KEYS

ANGULAR_STEP = np.deg2rad(40.0)  # rad/s (Results A)
LINEAR_STEP = 0.020  # m/s


def step_magnitude(axis: int) -> float:
    """The paper's step size for a twist component (angular first)."""
    return ANGULAR_STEP if axis < 3 else LINEAR_STEP


@dataclass
class Result:
    """An experiment's outcome, written as ``result.json``."""

    experiment: str
    hand: str
    success: bool
    sim_time_s: float
    wall_time_s: float
    metrics: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else float("inf")

    def to_dict(self) -> dict:
        return {"experiment": self.experiment, "hand": self.hand, "success": bool(self.success),
                "sim_time_s": round(self.sim_time_s, 6), "wall_time_s": round(self.wall_time_s, 3),
                "real_time_factor": round(self.real_time_factor, 4), "metrics": self.metrics,
                "allocator": loaded_allocator(), "notes": self.notes}

    def write(self, out: Path) -> Path:
        out.mkdir(parents=True, exist_ok=True)
        path = out / "result.json"
        path.write_text(json.dumps(self.to_dict(), indent=2, default=_jsonable) + "\n")
        return path


def _jsonable(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serializable: {type(o)}")


def plot_tracking(path: Path, t: np.ndarray, ref: np.ndarray, meas: np.ndarray, title: str,
                  ylabel_units=("deg/s", "mm/s")) -> Path:
    """Reference against measured, one row per twist component (like the paper's Fig. 3)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(6, 1, figsize=(9, 10), sharex=True)
    for k, ax in enumerate(axes):
        scale = np.rad2deg(1.0) if k < 3 else 1e3
        ax.plot(t, ref[:, k] * scale, "k--", lw=1.2, label="reference")
        ax.plot(t, meas[:, k] * scale, "C0", lw=1.0, label="measured")
        ax.set_ylabel(f"{TWIST_KEYS[k]} [{ylabel_units[0] if k < 3 else ylabel_units[1]}]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title(title)
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def doublet_phases(make_command, prefix: str = "", half: float = 0.5, rest: float = 0.2,
                   first_negative: tuple[str, ...] = ()):
    """A + then − step (− then + for keys in ``first_negative``) on each twist component.

    ``make_command(v6)`` builds the phase's command from the stepped 6-vector. Phases are
    named ``{prefix}{key}{sign}{j}`` and ``{prefix}rest_{key}``.
    """
    from hom.commands import Phase

    phases = []
    for k, key in enumerate(TWIST_KEYS):
        sign = -1.0 if key in first_negative else 1.0
        for j, s in enumerate((sign, -sign)):
            v = np.zeros(6)
            v[k] = s * step_magnitude(k)
            phases.append(Phase(f"{prefix}{key}{'+' if s > 0 else '-'}{j}", make_command(v),
                                half))
        phases.append(Phase(f"{prefix}rest_{key}", make_command(np.zeros(6)), rest))
    return phases


def step_tracking(phase: np.ndarray, ref: np.ndarray, meas: np.ndarray, prefix: str = ""):
    """Per axis: RMSE over its window / step magnitude, and per step the sign check.

    Returns ``(rmse_ratio, sign_ok_per_axis, notes)``.
    """
    rmse, ok, notes = {}, {}, []
    for k, key in enumerate(TWIST_KEYS):
        mask = np.array([p.startswith(prefix + key) for p in phase])
        ok[key] = bool(mask.any())
        if not mask.any():
            notes.append(f"axis {key}: no samples")
            continue
        err = meas[mask, k] - ref[mask, k]
        rmse[key] = float(np.sqrt(np.mean(err**2)) / step_magnitude(k))
        for p in sorted(set(phase[mask])):
            m = phase == p
            want = float(np.sign(ref[m, k]).mean())
            got = float(meas[m, k].mean())
            if want == 0 or np.sign(got) != np.sign(want):
                ok[key] = False
                notes.append(f"step {p}: mean measured {got:+.4f} against reference sign "
                             f"{want:+.0f}")
    return rmse, ok, notes


def profile_summary(log, wall_s: float) -> dict:
    """Where the wall time of a run went: simulation, geometry and estimation, planner."""
    upd = float(sum(x.update_s for x in log))
    gcf = float(sum(x.gcf_s for x in log))
    solve = float(sum(x.solve_s for x in log))
    patch = float(sum(x.patch_s for x in log))
    witness = float(sum(x.witness_s for x in log))
    witness_gcf = float(sum(x.witness_gcf_s for x in log))
    return {
        "wall_s": round(wall_s, 3),
        "simulation_s": round(max(wall_s - upd, 0.0), 3),
        "controller_s": round(upd, 3),
        "geometry_and_estimation_s": round(gcf, 3),
        # the parts of the controller's time (they add up to controller_s)
        "contact_patches_s": round(patch, 3),
        "witness_queries_s": round(witness, 3),
        "estimation_and_frames_s": round(max(gcf - patch - witness_gcf, 0.0), 3),
        "planner_s": round(solve, 3),
        "controller_other_s": round(max(upd - gcf - solve - (witness - witness_gcf), 0.0), 3),
        "updates": len(log),
        # witness pairs the compiled kernel left to Drake's query (hom.geometry.convex_distance)
        "witness_fallbacks": int(log[-1].witness_fallbacks) if log else 0,
    }


def format_profile(p: dict) -> str:
    """A few lines for ``hom run --profile``."""
    wall = p["wall_s"] or 1e-9
    rows = [("simulation (plant + contact)", p["simulation_s"]),
            ("contact patches (centres of pressure)", p["contact_patches_s"]),
            ("signed-distance queries (witness pairs)", p["witness_queries_s"]),
            ("contact estimation + GCF frames", p["estimation_and_frames_s"]),
            ("planner (eq. 2)", p["planner_s"]),
            ("controller, rest (Jacobians, dynamics)", p["controller_other_s"])]
    lines = [f"  {name:<40} {sec:8.2f} s  {100 * sec / wall:5.1f} %" for name, sec in rows]
    head = (f"profile ({p['updates']} controller updates, {wall:.2f} s wall, "
            f"allocator {loaded_allocator()}):")
    tail = f"  witness pairs left to Drake's query: {p.get('witness_fallbacks', 0)}"
    return "\n".join([head, *lines, tail])


def timed_out_phases(tl) -> list[str]:
    """Event phases of a finished timeline that ended on their time limit, not their event."""
    by_name = {p.name: p for p in tl.phases}
    out = []
    tr = tl.transitions
    for (t0, n), (t1, _) in zip(tr, tr[1:], strict=False):
        p = by_name.get(n)
        if p is not None and p.until is not None and t1 - t0 >= p.duration - 0.003:
            out.append(n)
    return out


@dataclass
class Executed:
    """A finished simulation of a timeline: the run, its log and its timings."""

    run: object
    log: list
    wall_s: float
    build_s: float
    sim_time_s: float
    t_end: float


def execute(name: str, config, tl, out: Path, *, hand_path=None, progress: bool = True,
            snapshot_phases: tuple[str, ...] = (), **build_kw) -> Executed:
    """Build the run, simulate the timeline to its end, render its snapshots and animation."""
    import time

    from hom.sim.animation import try_write_animation
    from hom.sim.runner import advance, build_run
    from hom.sim.snapshots import phase_frames, render_strip

    t0 = time.perf_counter()
    r = build_run(config, tl, hand_path=hand_path, **build_kw)
    build_s = time.perf_counter() - t0
    t_end = tl.total_duration
    try:
        wall = advance(r, t_end, progress=progress, label=f"{name} {config.name}")
        log = r.controller.log
        out.mkdir(parents=True, exist_ok=True)
        if snapshot_phases:
            render_strip(r, phase_frames(log, list(snapshot_phases)),
                         out / f"{name}-snapshots.png")
        try_write_animation(r, out / "animation.html", hand_path=hand_path)
    finally:
        r.close()  # the estimator's libigl trees go now, also when the run raised
    return Executed(r, log, wall, build_s, float(r.simulator.get_context().get_time()), t_end)
