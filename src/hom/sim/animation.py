"""A run as a self-contained Meshcat animation (``animation.html``), recorded after the run.

Nothing is added to the simulation diagram (its real-time factor matters): after the run the
logged plant positions (the controller's 500 Hz log) are sampled at ``fps``, set into a
kinematic copy of the scene (as :mod:`hom.sim.snapshots` does) whose MeshcatVisualizer draws
the illustration geometry, and recorded as a Meshcat animation. ``Meshcat.StaticHtml()``
embeds meshcat's JavaScript, the meshes (once) and the recorded poses, so the file opens in a
browser from disk with no server.

One Meshcat instance (a websocket server bound to localhost, heavy to create) serves every
animation of the process; it is created on first use and cleared before each recording.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Meshcat,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Role,
)
from pydrake.systems.framework import DiagramBuilder

from hom.errors import HomError
from hom.sim.lifetime import fresh_context

FPS = 30.0
PREFIX = "hom"
CAMERA_OFFSET = np.array([0.28, -0.30, 0.18])  # eye relative to the target (as hom teleop)
CAMERA_FOV_DEG = 45.0  # vertical, as the snapshot strips

_meshcat: Meshcat | None = None


def shared_meshcat() -> Meshcat:
    """The process-wide Meshcat used for recording (localhost, first free port of 7000-7099)."""
    global _meshcat
    if _meshcat is None:
        import logging

        # Drake announces the server's URL; nobody is meant to connect to this one.
        drake_log = logging.getLogger("drake")
        level = drake_log.level
        drake_log.setLevel(logging.WARNING)
        try:
            _meshcat = Meshcat(MeshcatParams(host="localhost", port=None,
                                             web_url_pattern="http://{host}:{port}",
                                             show_stats_plot=False))
        finally:
            drake_log.setLevel(level)
    return _meshcat


def frame_states(t: np.ndarray, q: np.ndarray, fps: float = FPS) -> tuple[np.ndarray, np.ndarray]:
    """Frame times ``k / fps`` from 0 through the last log time, and the positions shown.

    Each frame shows the latest logged state at or before its time; the last frame (at or
    just after the log's end) shows the final state.
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    if t.size == 0:
        raise HomError("animation: the run logged no states (did the simulation start?)")
    if fps <= 0:
        raise HomError(f"animation: fps must be positive, got {fps}")
    n = int(np.ceil((t[-1] - t[0]) * fps - 1e-9)) + 1
    times = t[0] + np.arange(n) / fps
    idx = np.clip(np.searchsorted(t, np.minimum(times, t[-1]) + 1e-9, side="right") - 1,
                  0, t.size - 1)
    return times, q[idx]


def record_animation(run, meshcat: Meshcat, *, fps: float = FPS, hand_path=None) -> int:
    """Replay ``run``'s logged positions into ``meshcat`` as its (published) recording.

    Clears ``meshcat`` first. Returns the number of frames recorded.
    """
    log = run.controller.log
    times, qs = frame_states(np.array([x.t for x in log]),
                             np.array([x.q for x in log]) if log else np.zeros((0, 0)), fps)
    from hom.sim.scene import build_scene

    sim = run.sim
    builder = DiagramBuilder()
    info = build_scene(builder, sim.config, sim.T_W_palm0, sim.obj_spec, hand_path=hand_path)
    if info.plant.num_positions() != qs.shape[1]:
        raise HomError(f"animation: the log holds {qs.shape[1]} positions, the rebuilt scene "
                       f"{info.plant.num_positions()}")
    vis = MeshcatVisualizer.AddToBuilder(
        builder, info.scene_graph, meshcat,
        MeshcatVisualizerParams(publish_period=1.0 / fps, role=Role.kIllustration,
                                prefix=PREFIX, delete_on_initialization_event=False))
    diagram = builder.Build()
    ctx = fresh_context(diagram)
    pctx = info.plant.GetMyMutableContextFromRoot(ctx)

    meshcat.DeleteRecording()
    meshcat.Delete()
    _aim_camera(meshcat, info, pctx, qs)
    vis.StartRecording(set_transforms_while_recording=False)
    for tk, qk in zip(times, qs, strict=True):
        ctx.SetTime(float(tk))
        info.plant.SetPositions(pctx, qk)
        diagram.ForcedPublish(ctx)
    vis.StopRecording()
    # The scene as it stands (before the animation plays, or where it fails to): the start.
    ctx.SetTime(0.0)
    info.plant.SetPositions(pctx, qs[0])
    diagram.ForcedPublish(ctx)
    vis.PublishRecording()
    return len(times)


def _aim_camera(meshcat: Meshcat, info, pctx, qs: np.ndarray) -> None:
    """Look at the object's mean position over the run from the front right, above."""
    centres = []
    for q in qs[:: max(1, len(qs) // 20)]:
        info.plant.SetPositions(pctx, q)
        centres.append(info.plant.EvalBodyPoseInWorld(pctx, info.object_body).translation())
    target = np.mean(centres, axis=0) + np.array([0.0, 0.0, 0.03])
    meshcat.SetCameraPose(target + CAMERA_OFFSET, target)
    # The snapshot strips' field of view (meshcat's 75 degrees makes the hand small), and no
    # world triad through the object.
    meshcat.SetProperty("/Cameras/default/rotated/<object>", "fov", CAMERA_FOV_DEG)
    meshcat.SetProperty("/Axes", "visible", False)


def write_animation(run, path: Path, *, fps: float = FPS, hand_path=None) -> Path:
    """Record ``run`` (see :func:`record_animation`) and write it as standalone HTML."""
    meshcat = shared_meshcat()
    record_animation(run, meshcat, fps=fps, hand_path=hand_path)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(meshcat.StaticHtml(), encoding="utf-8")
    return path


def try_write_animation(run, path: Path, **kw) -> Path | None:
    """:func:`write_animation`, but a failure prints one warning line and returns None.

    The animation is a convenience: an experiment's results must not depend on it.
    """
    try:
        return write_animation(run, path, **kw)
    except Exception as e:  # noqa: BLE001 - any failure here only costs the animation
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        print(f"warning: no animation written to {path}: {msg}", file=sys.stderr, flush=True)
        return None
