"""zenoh 1.x transport: commands on `nerfoot/<robot>/cmd`, status on `nerfoot/<robot>/status`.

Safe defaults: peer mode, multicast scouting off, listening on loopback only. Anything else
(TLS, access control, other endpoints) comes from a zenoh config file (`config`) and the
options. Each gateway declares a liveliness token `nerfoot/<robot>/gateway/<zid>`; the
robot's `connected` is whether any gateway token is alive, the gateway's whether a robot
subscribes to its commands. Callbacks only hand bytes on; they never block.
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import pydantic
import zenoh

from drivers.codec import Codec
from drivers.errors import ConfigError, TransportError
from drivers.transport import Role, Transport, parse_options
from drivers.wire import WireCodec

log = logging.getLogger(__name__)

LOOPBACK = "tcp/127.0.0.1:0"


class ZenohOptions(pydantic.BaseModel):
    """Options of the zenoh transport."""

    model_config = pydantic.ConfigDict(extra="forbid")

    mode: Literal["peer", "client"] = pydantic.Field("peer", description="zenoh session mode")
    connect: list[str] = pydantic.Field(
        default_factory=list, description="endpoints to connect to, e.g. tcp/10.0.0.2:7447"
    )
    listen: list[str] | None = pydantic.Field(
        None, description="endpoints to listen on; default: loopback only (peer mode)"
    )
    config: Path | None = pydantic.Field(
        None, description="a zenoh JSON5 config file (TLS, access control, ...), applied first"
    )
    multicast_scouting: bool = pydantic.Field(
        False, description="discover peers by UDP multicast (off: only configured endpoints)"
    )


def session_config(opts: ZenohOptions) -> zenoh.Config:
    """The zenoh Config for `opts`: the file's settings, then ours on top."""
    try:
        config = zenoh.Config.from_file(str(opts.config)) if opts.config else zenoh.Config()
    except zenoh.ZError as exc:
        raise ConfigError(f"{opts.config}: not a valid zenoh config: {exc}") from None
    config.insert_json5("mode", json.dumps(opts.mode))
    config.insert_json5("scouting/multicast/enabled", json.dumps(opts.multicast_scouting))
    if opts.connect:
        config.insert_json5("connect/endpoints", json.dumps(opts.connect))
    listen = opts.listen
    if listen is None and opts.config is None and opts.mode == "peer":
        listen = [LOOPBACK]
    if listen is not None:
        config.insert_json5("listen/endpoints", json.dumps(listen))
    return config


class ZenohTransport(Transport[bytes]):
    """Wire frames over a zenoh session (one session per link end)."""

    def __init__(self, robot_id: str, role: Role, options: Mapping[str, Any]) -> None:
        super().__init__(robot_id, role, options)
        self._opts = parse_options(ZenohOptions, "zenoh", options)
        base = f"nerfoot/{robot_id}"
        outgoing, incoming = ("cmd", "status") if role is Role.GATEWAY else ("status", "cmd")
        self._out_key, self._in_key = f"{base}/{outgoing}", f"{base}/{incoming}"
        self._token_key = f"{base}/gateway"
        self._session: zenoh.Session | None = None
        self._publisher: zenoh.Publisher | None = None
        self._declared: list[Any] = []
        self._gateways: set[str] = set()
        self._lock = threading.Lock()

    def codec(self, key: bytes) -> Codec[bytes]:
        """Wire frames with 128-bit tags."""
        return WireCodec(key, self.robot_id, self.role.accepts)

    def open(self, on_unit: Callable[[bytes], None]) -> None:
        """Open the session, declare publisher, subscriber and liveliness."""
        try:
            self._session = session = zenoh.open(session_config(self._opts))
            self._publisher = session.declare_publisher(
                self._out_key,
                express=True,
                priority=zenoh.Priority.REAL_TIME
                if self.role is Role.GATEWAY
                else zenoh.Priority.INTERACTIVE_HIGH,
                congestion_control=zenoh.CongestionControl.DROP,
            )

            def deliver(sample: zenoh.Sample) -> None:
                on_unit(sample.payload.to_bytes())

            self._declared.append(session.declare_subscriber(self._in_key, deliver))
            if self.role is Role.GATEWAY:
                self._declared.append(
                    session.liveliness().declare_token(f"{self._token_key}/{session.zid()}")
                )
            else:
                self._declared.append(
                    session.liveliness().declare_subscriber(
                        f"{self._token_key}/*", self._on_token, history=True
                    )
                )
        except zenoh.ZError as exc:
            self.close()
            raise TransportError(f"zenoh: cannot open session: {exc}") from None
        log.info(
            "zenoh %s for %s: publishing %s, subscribed to %s",
            self.role.value,
            self.robot_id,
            self._out_key,
            self._in_key,
        )

    def _on_token(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr)
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._gateways.add(name)
            else:
                self._gateways.discard(name)

    def write(self, units: Sequence[bytes]) -> None:
        """Publish each frame."""
        publisher = self._publisher
        if publisher is None:
            raise TransportError("zenoh: transport is closed")
        try:
            for unit in units:
                publisher.put(unit)
        except zenoh.ZError as exc:
            raise TransportError(f"zenoh: put failed: {exc}") from None

    @property
    def connected(self) -> bool:
        """Gateway: a robot subscribes to the commands. Robot: a gateway token is alive."""
        publisher = self._publisher
        if publisher is None:
            return False
        if self.role is Role.GATEWAY:
            status: Any = publisher.matching_status  # a MatchingStatus; the stub says bool
            return bool(status.matching)
        with self._lock:
            return bool(self._gateways)

    def close(self) -> None:
        """Undeclare everything and close the session; idempotent."""
        session, self._session, self._publisher = self._session, None, None
        declared, self._declared = self._declared, []
        for entity in declared:
            entity.undeclare()
        if session is not None:
            session.close()  # type: ignore[no-untyped-call]
