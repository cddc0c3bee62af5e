"""ROS 2 names, and the zenoh keys (and attachments) each ROS 2 zenoh mapping gives them.

zenoh-bridge-ros2dds (zenoh-plugin-ros2dds, `ros2_utils.rs::ros2_name_to_key_expr`): the ROS
name without its leading '/', under the bridge's `namespace` when it has one. ROS `/cmd_vel`
on a bridge configured with `namespace: "/robot1"` is the zenoh key `robot1/cmd_vel`. The
payload is the CDR sample as DDS carries it, with no attachment.

rmw_zenoh (rmw_zenoh_cpp, `liveliness_utils.cpp::TopicInfo`, `attachment_helpers.cpp`), from
Jazzy on: `<domain>/<name without leading and trailing '/'>/<DDS type name>/<type hash>`,
e.g. `0/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_9c45…`. Every sample carries an
attachment in zenoh's serialization format: the int64 sequence number (from 1), the int64
source timestamp (ns since the epoch) and the 16-byte publisher gid as a sequence; a
subscription drops a sample without one.
"""

from __future__ import annotations

import re
import secrets
import time
from abc import ABC, abstractmethod
from itertools import count

from zenoh.ext import Int64, z_serialize

from drivers.errors import ConfigError
from drivers.ros2.twist import typestore

TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")  # one token of a ROS 2 name (REP-144 rules)
GID_SIZE = 16  # RMW_GID_STORAGE_SIZE from Iron on


def ros2_name(namespace: str, topic: str) -> str:
    """The absolute ROS 2 name of `topic` under `namespace`, both given with or without
    their slashes: ('/robot1', 'cmd_vel') is '/robot1/cmd_vel'. A name ROS 2 would refuse is
    a ConfigError naming the field."""
    tokens: list[str] = []
    for field, value in (("namespace", namespace), ("topic", topic)):
        inner = value.strip("/")
        parts = inner.split("/") if inner else []
        if field == "topic" and not parts:
            raise ConfigError("ros2 topic: must not be empty")
        bad = [p for p in parts if not TOKEN.fullmatch(p)]
        if bad:
            raise ConfigError(
                f"ros2 {field}: {value!r}: each part between '/' must be letters, digits and "
                f"'_', not starting with a digit (got {bad[0]!r})"
            )
        tokens += parts
    return "/" + "/".join(tokens)


def dds_type_name(ros_type: str) -> str:
    """The DDS name of a ROS 2 type: 'geometry_msgs/msg/Twist' is
    'geometry_msgs::msg::dds_::Twist_' (as rmw implementations name it on the wire)."""
    package, kind, name = ros_type.split("/")
    return f"{package}::{kind}::dds_::{name}_"


class KeyFormat(ABC):
    """How one ROS 2 zenoh mapping names a topic, and what each sample carries beside it."""

    def __init__(self, *, domain: int) -> None:
        self.domain = domain

    @abstractmethod
    def key(self, name: str, ros_type: str) -> str:
        """The zenoh key of the ROS 2 topic `name` (absolute) of type `ros_type`."""

    @abstractmethod
    def attachment(self) -> bytes | None:
        """The attachment of the next sample, if the mapping wants one."""


class BridgeKeys(KeyFormat):
    """zenoh-bridge-ros2dds: the name without its leading '/' (the bridge takes the ROS domain
    and its namespace from its own config; give its namespace as the name's namespace)."""

    def key(self, name: str, ros_type: str) -> str:
        """`name` without its leading '/'."""
        return name.lstrip("/")

    def attachment(self) -> bytes | None:
        """None: the bridge wants the CDR sample alone."""
        return None


class RmwZenohKeys(KeyFormat):
    """rmw_zenoh (Jazzy and later): domain, name, DDS type and RIHS01 type hash in the key,
    sequence number, timestamp and gid in an attachment."""

    def __init__(self, *, domain: int) -> None:
        super().__init__(domain=domain)
        # a publisher's identity for this process, as rmw_zenoh's is for its session
        self.gid = secrets.token_bytes(GID_SIZE)
        self._seq = count(1)

    def key(self, name: str, ros_type: str) -> str:
        """`<domain>/<name>/<DDS type>/<RIHS01 hash>`."""
        type_hash = typestore().hash_rihs01(ros_type)
        return f"{self.domain}/{name.strip('/')}/{dds_type_name(ros_type)}/{type_hash}"

    def attachment(self) -> bytes:
        """(sequence number, source timestamp in ns, gid) in zenoh's serialization format:
        zenoh's own serializer, so the layout is the one rmw_zenoh's C++ deserializer reads."""
        fields = (Int64(next(self._seq)), Int64(time.time_ns()), self.gid)
        return bytes(z_serialize(fields).to_bytes())


KEY_FORMATS: dict[str, type[KeyFormat]] = {"bridge": BridgeKeys, "rmw_zenoh": RmwZenohKeys}
