"""Snapshot strips of a run (like the paper's Figs. 1 and 4), rendered offscreen after it.

The logged plant positions are set into a kinematic copy of the scene with a camera, so
rendering costs nothing during the simulation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from hom.sim.lifetime import fresh_context
from hom.sim.render import add_camera, grab, look_at
from hom.sim.scene import build_scene


def render_strip(run, frames: list[tuple[str, np.ndarray]], out: Path, width: int = 320,
                 height: int = 300) -> Path:
    """A row of labelled pictures, one per ``(label, q)``; written as PNG to ``out``."""
    from PIL import Image, ImageDraw

    sim = run.sim
    builder = DiagramBuilder()
    info = build_scene(builder, sim.config, sim.T_W_palm0, sim.obj_spec)
    # Frame the object where it is over the run (the hand holds it): the mean of its
    # positions in the frames, seen from the front right and a little above.
    probe = fresh_context(info.plant)
    centres = []
    for _, q in frames:
        info.plant.SetPositions(probe, q)
        centres.append(info.plant.EvalBodyPoseInWorld(probe, info.object_body).translation())
    target = np.mean(centres, axis=0) + np.array([0.0, 0.0, 0.03]) if centres else \
        np.array([0.0, 0.0, 0.07])
    eye = target + np.array([0.26, -0.22, 0.10])
    cam = add_camera(builder, info.scene_graph, look_at(eye, target), width, height,
                     fov_y=np.pi / 4.0)
    diagram = builder.Build()
    ctx = fresh_context(diagram)
    pctx = info.plant.GetMyMutableContextFromRoot(ctx)
    tiles = []
    for label, q in frames:
        info.plant.SetPositions(pctx, q)
        img = Image.fromarray(grab(cam, ctx))
        ImageDraw.Draw(img).text((6, 6), label, fill=(0, 0, 0))
        tiles.append(img)
    strip = Image.new("RGB", (width * len(tiles), height), (255, 255, 255))
    for i, tile in enumerate(tiles):
        strip.paste(tile, (i * width, 0))
    strip.save(out)
    return out


def phase_frames(log, phases: list[str]) -> list[tuple[str, np.ndarray]]:
    """The last logged state of each named phase (in order; missing phases are skipped)."""
    last: dict[str, np.ndarray] = {}
    for rec in log:
        last[rec.phase] = rec.q
    return [(p, last[p]) for p in phases if p in last]
