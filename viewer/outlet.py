"""The view's Foxglove channels: one set of topics and schemas for the live view and replay.

The same for the live server and the replay file (:mod:`viewer.node` serves them,
:mod:`viewer.replay` writes them to MCAP).

==================  ==========================  =============================================
topic               schema                      what
==================  ==========================  =============================================
``/scene``          ``foxglove.SceneUpdate``    robots, sensors, cells, centroids, trails,
                                                region (:mod:`viewer.scene`): what changed,
                                                and a keyframe every second
``/tf``             ``foxglove.FrameTransforms`` ``world`` -> ``robot/<id>`` ->
                                                ``robot/<id>/sensor``
``/detections``     ``foxglove.PosesInFrame``   the newest camera frame's robots
``/swarm``          ``anicov.SwarmMetrics``     H, alive, max ``|p - C|``, ... per frame
                    (JSON)
``/robot/<id>``     ``anicov.RobotMetrics``     ``|p - C|``, rate, drops, neighbours per
                    (JSON)                      status of agent ``<id>``
``/events``         ``foxglove.Log``            launcher events, lost robots, failure
                                                detection, convergence
==================  ==========================  =============================================

Every message is logged with its ``log_time`` in Unix nanoseconds (the receive time of
the wire messages it was made from); simulated time is inside the messages (``t_s``).
"""

from __future__ import annotations

from foxglove import Channel, Context
from foxglove.channels import (
    FrameTransformsChannel,
    LogChannel,
    PosesInFrameChannel,
    SceneUpdateChannel,
)
from foxglove.messages import Log

from viewer.scene import ROBOT_SCHEMA, SWARM_SCHEMA, Frame

SCENE_TOPIC = "/scene"
TF_TOPIC = "/tf"
DETECTIONS_TOPIC = "/detections"
SWARM_TOPIC = "/swarm"
EVENTS_TOPIC = "/events"


def robot_topic(robot: int) -> str:
    """``/robot/<id>``: agent ``robot``'s metrics."""
    return f"/robot/{robot}"


class Outlet:
    """The channels of the view on one Foxglove ``context`` (a server's or an MCAP's).

    The per-robot channels are made the first time a robot's metrics are logged (a
    connected client is told of them then).
    """

    def __init__(self, context: Context) -> None:
        self._context = context
        self.scene = SceneUpdateChannel(SCENE_TOPIC, context=context)
        self.transforms = FrameTransformsChannel(TF_TOPIC, context=context)
        self.detections = PosesInFrameChannel(DETECTIONS_TOPIC, context=context)
        self.swarm = Channel(SWARM_TOPIC, schema=SWARM_SCHEMA, context=context)
        self.events = LogChannel(EVENTS_TOPIC, context=context)
        self._robots: dict[int, Channel] = {}

    @property
    def wanted(self) -> bool:
        """Whether anything listens to a frame's channels (a subscribed client, a file)."""
        return any(
            channel.has_sinks()
            for channel in (self.scene, self.transforms, self.detections, self.swarm)
        )

    def frame(self, frame: Frame, time_ns: int) -> None:
        """Log one scene frame at ``time_ns`` (Unix ns)."""
        self.scene.log(frame.scene, log_time=time_ns)
        self.transforms.log(frame.transforms, log_time=time_ns)
        if frame.detections is not None:
            self.detections.log(frame.detections, log_time=time_ns)
        self.swarm.log(frame.swarm, log_time=time_ns)

    def robot(self, metrics: dict, time_ns: int) -> None:
        """Log one robot's metrics (:data:`~viewer.scene.ROBOT_SCHEMA`) at ``time_ns``.

        The channel is made (advertised) the first time, the message encoded only if wanted.
        """
        robot = metrics["robot"]
        channel = self._robots.get(robot)
        if channel is None:
            channel = self._robots[robot] = Channel(
                robot_topic(robot), schema=ROBOT_SCHEMA, context=self._context
            )
        if channel.has_sinks():
            channel.log(metrics, log_time=time_ns)

    def log(self, log: Log, time_ns: int) -> None:
        """Log one event at ``time_ns``."""
        self.events.log(log, log_time=time_ns)

    def close(self) -> None:
        """Close every channel (a client sees them unadvertised)."""
        for channel in (
            self.scene,
            self.transforms,
            self.detections,
            self.swarm,
            self.events,
            *self._robots.values(),
        ):
            channel.close()
