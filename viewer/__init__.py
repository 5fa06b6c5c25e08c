"""The live view and the replay of a swarm in Foxglove.

- :mod:`viewer.scene`: wire messages -> Foxglove messages (pure, no sockets, no clocks);
- :mod:`viewer.outlet`: the topics and schemas, on a Foxglove context;
- :mod:`viewer.node`: ``anicov view``, the Zenoh shell serving the outlet over WebSocket;
- :mod:`viewer.replay`: ``run.mcap`` -> ``foxglove.mcap`` through the same scene and outlet;
- :mod:`viewer.layout`: the shipped Foxglove layout, ``deploy/foxglove/anicov-layout.json``;
- :mod:`viewer.config`: the optional view config (region, density, sensors).
"""
