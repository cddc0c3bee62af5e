"""A stand-in for zenoh-bridge-ros2dds or rmw_zenoh's router: a zenoh session on 127.0.0.1
that keeps every sample put on one key, payload and attachment as they arrived."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import zenoh

from drivers.ros2.twist import TWIST, typestore
from drivers.zenoh.transport import ZenohOptions, session_config
from tests.drivers.conftest import free_port, wait_for


@dataclass
class Received:
    """One sample: its key, payload and attachment (None without one)."""

    key: str
    payload: bytes
    attachment: bytes | None

    def twist(self) -> tuple[float, float, float, float, float, float]:
        """The payload decoded by rosbags: linear x, y, z then angular x, y, z."""
        msg: Any = typestore().deserialize_cdr(self.payload, TWIST)
        linear, angular = msg.linear, msg.angular
        return (linear.x, linear.y, linear.z, angular.x, angular.y, angular.z)


@dataclass
class Bridge:
    """The endpoint outputs connect to, and what arrived on the key."""

    endpoint: str
    samples: list[Received] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def received(self) -> list[Received]:
        """The samples so far."""
        with self.lock:
            return list(self.samples)

    def wait(self, n: int, what: str, timeout: float = 10.0) -> list[Received]:
        """Wait for at least `n` samples."""
        wait_for(lambda: len(self.received()) >= n, timeout, what)
        return self.received()


@contextmanager
def bridge_on(key: str) -> Iterator[Bridge]:
    """A bridge stand-in listening on a free 127.0.0.1 port, subscribed to `key`."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    bridge = Bridge(endpoint)

    def keep(sample: zenoh.Sample) -> None:
        attachment = sample.attachment
        with bridge.lock:
            bridge.samples.append(
                Received(
                    str(sample.key_expr),
                    sample.payload.to_bytes(),
                    None if attachment is None else attachment.to_bytes(),
                )
            )

    session = zenoh.open(session_config(ZenohOptions.model_validate({"listen": [endpoint]})))
    subscriber = session.declare_subscriber(key, keep)
    try:
        yield bridge
    finally:
        subscriber.undeclare()  # type: ignore[no-untyped-call]
        session.close()  # type: ignore[no-untyped-call]
