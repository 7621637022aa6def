"""What every experiment writes: ``result.json``, ``trajectory.npz`` and plots."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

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
                "notes": self.notes}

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
