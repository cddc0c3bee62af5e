"""`Ros2Output`: each setpoint the receiver applies, published as a Twist for a ROS 2 base.

Its own zenoh session, apart from the receiver's transport: the receiver owns its transport
(opened in `start`, closed in `close`, zenoh, serial or CAN alike) and must still publish
its final stop through this output after the worker stops, so the output opens before the
receiver starts and closes after it. The cost is one more zenoh session on the robot.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any, Literal

import pydantic
import zenoh

from drivers.errors import TransportError
from drivers.outputs import ManagedOutput
from drivers.receiver import Setpoint
from drivers.ros2.keys import KEY_FORMATS, ros2_name
from drivers.ros2.twist import TWIST, encode_twist
from drivers.transport import parse_options
from drivers.zenoh.transport import ZenohOptions, session_config

log = logging.getLogger(__name__)


class Ros2Options(pydantic.BaseModel):
    """Where the Twists go: the ROS 2 topic, the key format and the zenoh session."""

    model_config = pydantic.ConfigDict(extra="forbid")

    topic: str = pydantic.Field("cmd_vel", description="the ROS 2 topic the base driver reads")
    namespace: str = pydantic.Field(
        "", description="a namespace in front of the topic (the bridge's `namespace` setting)"
    )
    keys: Literal["bridge", "rmw_zenoh"] = pydantic.Field(
        "bridge", description="zenoh key format: zenoh-bridge-ros2dds, or rmw_zenoh (Jazzy+)"
    )
    domain: int = pydantic.Field(
        0, ge=0, le=232, description="ROS_DOMAIN_ID, in rmw_zenoh keys (the bridge has its own)"
    )
    zenoh: ZenohOptions = pydantic.Field(
        default_factory=lambda: ZenohOptions.model_validate({}),
        description="the output's zenoh session (drivers.zenoh.transport.ZenohOptions)",
    )


class Ros2Output(ManagedOutput):
    """Publishes every setpoint as `geometry_msgs/msg/Twist` (linear.x = v, angular.z = w,
    the rest 0, CDR) on the zenoh key of the ROS 2 topic; stops of every kind are a zero
    Twist like any other setpoint. `open` before the receiver starts, `close` after it."""

    def __init__(self, options: Mapping[str, Any]) -> None:
        self.options = parse_options(Ros2Options, "ros2", options)
        self.name = ros2_name(self.options.namespace, self.options.topic)
        self._keys = KEY_FORMATS[self.options.keys](domain=self.options.domain)
        self.key = self._keys.key(self.name, TWIST)
        self._session: zenoh.Session | None = None
        self._publisher: zenoh.Publisher | None = None
        self._matching: Any = None  # the publisher's matching listener

    def open(self) -> None:
        """Open the session and declare the publisher (a failed open holds nothing)."""
        try:
            self._session = session = zenoh.open(session_config(self.options.zenoh))
            self._publisher = session.declare_publisher(
                self.key,
                encoding=zenoh.Encoding.APPLICATION_CDR,
                express=True,
                priority=zenoh.Priority.REAL_TIME,
                # never block the receiver's worker: a Twist late is worse than one lost
                congestion_control=zenoh.CongestionControl.DROP,
                reliability=zenoh.Reliability.RELIABLE,
            )
            self._matching = self._publisher.declare_matching_listener(self._on_matching)
        except zenoh.ZError as exc:
            self.close()
            raise TransportError(f"ros2 output: cannot open zenoh session: {exc}") from None
        log.info("ros2 output: %s on zenoh key %s (%s)", self.name, self.key, self.options.keys)

    def _on_matching(self, status: zenoh.MatchingStatus) -> None:
        # the operator's view of the link to the base: the bridge subscribes once a ROS 2
        # node subscribes to the topic, and unsubscribes when the node or the bridge goes
        if status.matching:
            log.info("ros2 output: %s has a subscriber", self.key)
        else:
            log.warning("ros2 output: %s has no subscriber: Twists reach no base", self.key)

    @property
    def connected(self) -> bool:
        """Whether a subscriber matches the key (the bridge, for a ROS 2 node on the topic,
        or a node through rmw_zenoh): until one does, Twists reach nobody."""
        publisher = self._publisher
        if publisher is None:
            return False
        status: Any = publisher.matching_status  # a MatchingStatus; the stub says bool
        return bool(status.matching)

    def apply(self, setpoint: Setpoint) -> None:
        """Publish `setpoint` as a Twist; TransportError when it cannot go out (the receiver
        then retries its stop on every tick)."""
        publisher = self._publisher
        if publisher is None:
            raise TransportError("ros2 output: not open")
        try:
            publisher.put(encode_twist(setpoint.v, setpoint.w), attachment=self._keys.attachment())
        except zenoh.ZError as exc:
            raise TransportError(f"ros2 output: put failed: {exc}") from None

    def close(self) -> None:
        """Undeclare the publisher and close the session; idempotent."""
        session, publisher, matching = self._session, self._publisher, self._matching
        self._session = self._publisher = self._matching = None
        if matching is not None:
            matching.undeclare()
        if publisher is not None:
            publisher.undeclare()  # type: ignore[no-untyped-call]
        if session is not None:
            session.close()  # type: ignore[no-untyped-call]
