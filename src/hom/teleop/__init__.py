"""Teleoperation in the browser (paper Methods E): live timeline, sliders, Meshcat."""
