"""Simulation on the general core (any robot tree, in space or in the plane)."""
