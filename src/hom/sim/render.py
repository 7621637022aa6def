"""Offscreen pictures of the scene (VTK, headless): snapshot strips like the paper's Fig. 4."""

from __future__ import annotations

import numpy as np
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
    SceneGraph,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.sensors import CameraInfo, RgbdSensor

RENDERER = "hom_vtk"


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> RigidTransform:
    """A camera pose (Drake camera: +z forward, +y down) looking from ``eye`` at ``target``."""
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return RigidTransform(RotationMatrix(np.column_stack([x, y, z])), eye)


def add_camera(builder, scene_graph: SceneGraph, X_WC: RigidTransform, width: int = 480,
               height: int = 400, fov_y: float = np.pi / 5) -> RgbdSensor:
    """Add a VTK renderer (once) and a colour camera at ``X_WC``."""
    if not scene_graph.HasRenderer(RENDERER):
        scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams()))
    core = RenderCameraCore(RENDERER, CameraInfo(width, height, fov_y),
                            ClippingRange(0.01, 10.0), RigidTransform())
    cam = RgbdSensor(SceneGraph.world_frame_id(), X_WC, ColorRenderCamera(core, False),
                     DepthRenderCamera(core, DepthRange(0.01, 10.0)))
    builder.AddSystem(cam)
    builder.Connect(scene_graph.get_query_output_port(), cam.query_object_input_port())
    return cam


def grab(camera: RgbdSensor, root_context) -> np.ndarray:
    """The camera's current RGB image as a ``(h, w, 3)`` uint8 array."""
    img = camera.color_image_output_port().Eval(camera.GetMyContextFromRoot(root_context))
    return np.array(img.data)[:, :, :3].copy()
