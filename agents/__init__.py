"""The robot onboard process: a pure decision core behind a Zenoh shell.

- :mod:`agents.config`: the agent config file (JSON) and its validation.
- :mod:`agents.poses`: what the agent knows (latest frame per tile, liveliness).
- :mod:`agents.core`: the decision per control tick (pure, time is an argument).
- :mod:`agents.node`: the Zenoh shell, ``main(config, zenoh_config, stop)``.
"""
