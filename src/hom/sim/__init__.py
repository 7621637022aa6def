"""Simulation in Drake: the scene, the HOM controller system, the runner."""
