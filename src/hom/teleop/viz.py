"""Meshcat on localhost: the server and the visualizer added to a run's diagram."""

from __future__ import annotations

from pydrake.geometry import (
    Meshcat,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Role,
)

HOST = "localhost"


def start_meshcat(port: int | None = None) -> Meshcat:
    """A Meshcat server bound to localhost only (``port`` None: the first free of 7000-7099)."""
    params = MeshcatParams(host=HOST, port=port, web_url_pattern="http://{host}:{port}",
                           show_stats_plot=True)
    return Meshcat(params)


def visualizer_hook(meshcat: Meshcat, publish_period: float = 1.0 / 32.0):
    """``extra(builder, sim)`` for :func:`hom.sim.runner.build_run`: draw the scene in Meshcat.

    The visualizer only publishes (it has no state), so it does not change the simulation.
    """

    def extra(builder, sim) -> None:
        MeshcatVisualizer.AddToBuilder(
            builder, sim.scene_graph, meshcat,
            MeshcatVisualizerParams(publish_period=publish_period, role=Role.kIllustration,
                                    prefix="visualizer"))

    return extra
