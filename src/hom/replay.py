"""``hom replay FILE``: run a recorded timeline headless, deterministically.

Drake's discrete simulation is deterministic given the same inputs, and nothing that
depends on the wall clock enters the controller's state; the only wall-clock values in its
log (``update_s``, ``solve_s``) are left out of the trajectory and of its hash, so two
replays of one file write identical metrics and ``trajectory.npz``.
"""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import numpy as np

from hom.experiments.common import Result, plot_tracking
from hom.recording import Recording, load_recording, object_spec
from hom.sim.runner import advance, build_run
from hom.spatial import rpy_from_rotation

NAME = "replay"
HASHED = ("t", "phase", "q", "v", "theta_ref", "u_ref", "object_pose", "object_twist",
          "v_ref", "v_meas", "contact", "force")


def trajectory_arrays(log) -> dict[str, np.ndarray]:
    """The controller's log as arrays (per-finger arrays over every finger that was active)."""
    fingers = sorted({k for r in log for k in r.v_meas})
    return {
        "t": np.array([x.t for x in log]),
        "phase": np.array([x.phase for x in log]),
        "q": np.array([x.q for x in log]),
        "v": np.array([x.v for x in log]),
        "theta_ref": np.array([x.theta_ref for x in log]),
        "u_ref": np.array([x.u_ref for x in log]),
        "object_pose": np.array([x.object_pose for x in log]),
        "object_twist": np.array([x.object_twist for x in log]),
        "fingers": np.array(fingers, dtype=int),
        "v_ref": np.array([[x.v_ref.get(k, np.zeros(6)) for k in fingers] for x in log]),
        "v_meas": np.array([[x.v_meas.get(k, np.zeros(6)) for k in fingers] for x in log]),
        "contact": np.array([[x.contact.get(k, False) for k in fingers] for x in log]),
        "force": np.array([[x.force.get(k, 0.0) for k in fingers] for x in log]),
    }


def trajectory_hash(arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 over the exact bytes of the simulated trajectory (no wall-clock values)."""
    h = hashlib.sha256()
    for key in HASHED:
        a = np.ascontiguousarray(arrays[key])
        h.update(key.encode())
        h.update(str(a.shape).encode())
        h.update(a.astype(str).tobytes() if a.dtype.kind == "U" else a.tobytes())
    return h.hexdigest()


def replay_metrics(arrays: dict[str, np.ndarray]) -> dict:
    """Final object pose, per-finger mean relative twist, and the trajectory hash."""
    out: dict = {"samples": int(arrays["t"].size), "trajectory_sha256": trajectory_hash(arrays)}
    if arrays["t"].size:
        X = arrays["object_pose"][-1]
        out["final_object_xyz_m"] = [float(x) for x in X[:3, 3]]
        out["final_object_rpy_rad"] = [float(x) for x in rpy_from_rotation(X[:3, :3])]
    for j, k in enumerate(arrays["fingers"]):
        vm = arrays["v_meas"][:, j]
        active = np.any(vm != 0.0, axis=1)
        out[f"finger{int(k)}"] = {
            "mean_relative_twist": [float(x) for x in (vm[active].mean(axis=0) if active.any()
                                                       else np.zeros(6))],
            "contact_fraction": float(arrays["contact"][:, j].mean()),
        }
    return out


def run_recording(rec: Recording, out: Path, hand_path=None, progress: bool = True,
                  source: str = "") -> Result:
    """Replay ``rec`` to its end; write result.json, trajectory.npz and replay.png."""
    from hom.hands.search import load_hand

    config = load_hand(rec.hand)
    tl = rec.timeline()
    t_end = tl.total_duration
    r = build_run(config, tl, obj=object_spec(rec.object), hand_path=hand_path,
                  watch_fingers=rec.watch_fingers,
                  align_object_to_pinch=rec.align_object_to_pinch)
    notes: list[str] = []
    error = None
    t0 = time.perf_counter()
    try:
        wall = advance(r, t_end, progress=progress, label=f"{NAME} {config.name}")
    except Exception as e:  # noqa: BLE001 - a failed replay is a result, not a crash
        wall = time.perf_counter() - t0
        error = f"{type(e).__name__}: {e}"
        notes.append(f"simulation failed: {error}")
    log = r.controller.log
    sim_time = float(r.simulator.get_context().get_time())
    r.close()
    arrays = trajectory_arrays(log)
    metrics = replay_metrics(arrays)
    metrics["recorded_duration_s"] = t_end
    metrics["phases"] = len(rec.phases)
    if source:
        metrics["source"] = source
    completed = error is None and sim_time >= t_end - 1e-6
    res = Result(NAME, config.name, bool(completed), sim_time, wall, metrics, notes)
    out.mkdir(parents=True, exist_ok=True)
    res.write(out)
    np.savez_compressed(out / "trajectory.npz", **arrays)
    _plot(out / f"{NAME}.png", arrays, config.name)
    return res


def replay_file(path: Path, out: Path, hand_path=None, progress: bool = True) -> Result:
    return run_recording(load_recording(path), out, hand_path, progress, source=str(path))


def _plot(path: Path, arrays: dict, hand: str) -> None:
    """The most active finger's ``V^b_L0L1`` reference against measurement (object twist if
    no finger was active)."""
    t = arrays["t"]
    if arrays["fingers"].size:
        j = int(np.argmax(np.abs(arrays["v_ref"]).sum(axis=(0, 2))))
        k = int(arrays["fingers"][j])
        ref, meas = arrays["v_ref"][:, j], arrays["v_meas"][:, j]
        title = f"{hand}: replay, finger {k} relative contact velocity (V_L0L1)"
    else:
        ref = np.zeros((t.size, 6))
        meas = arrays["object_twist"] if t.size else np.zeros((0, 6))
        title = f"{hand}: replay, object body twist (no finger commanded)"
    plot_tracking(path, t, ref, meas, title)
