"""Simulated world: robot dynamics (pure, :mod:`sim_world.dynamics`) and its Zenoh node."""
