"""Experiment 4's measures on synthetic trajectories with known answers."""

from __future__ import annotations

import numpy as np

from hom.commands import Observation
from hom.experiments.screwdriver import tilt, turned_about_axis


def _Rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _Rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def test_turned_about_axis_accumulates_past_pi():
    # A tool tilted 7 deg, turning about its own z by 1.5 turns in 300 samples.
    ang = np.linspace(0.0, 3 * np.pi, 301)
    poses = np.tile(np.eye(4), (len(ang), 1, 1))
    for i, a in enumerate(ang):
        poses[i, :3, :3] = _Rx(np.deg2rad(7.0)) @ _Rz(a)
    out = turned_about_axis(poses)
    assert np.allclose(out, ang, atol=1e-9)


def test_turned_ignores_swinging_about_other_axes():
    ang = np.deg2rad(np.linspace(0.0, 40.0, 50))
    poses = np.tile(np.eye(4), (len(ang), 1, 1))
    for i, a in enumerate(ang):
        poses[i, :3, :3] = _Rx(a)
    assert np.allclose(turned_about_axis(poses), 0.0, atol=1e-12)


def test_tilt_from_vertical():
    X = np.eye(4)
    X[:3, :3] = _Rx(np.deg2rad(25.0))
    o = Observation(0.0, 0.0, {}, {}, 0.0, object_pose=X)
    assert abs(np.degrees(tilt(o)) - 25.0) < 1e-9
