"""The density process: a scenario's moving density on the wire, clocked by the world.

The schedule is pure (:mod:`density.schedule`); :mod:`density.node` is its Zenoh shell.
"""
