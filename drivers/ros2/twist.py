"""`geometry_msgs/msg/Twist` in CDR, encoded by rosbags (not by hand).

The bytes are what ROS 2 puts on DDS and what zenoh-bridge-ros2dds and rmw_zenoh carry as a
zenoh payload: the 4-byte encapsulation header (CDR little-endian: 00 01 00 00) then the six
float64 of `linear` and `angular`.
"""

from __future__ import annotations

from functools import cache

from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

TWIST = "geometry_msgs/msg/Twist"
VECTOR3 = "geometry_msgs/msg/Vector3"
# Twist and Vector3 are the same in every ROS 2 distribution; Jazzy's store also gives the
# REP-2011 type hash (RIHS01) that rmw_zenoh puts in its keys from Jazzy on
STORE = Stores.ROS2_JAZZY


@cache
def typestore() -> Typestore:
    """The rosbags type store holding Twist (built once: it loads every message type)."""
    return get_typestore(STORE)


def encode_twist(v: float, w: float) -> bytes:
    """The Twist of a ground robot, forward speed `v` (m/s) on linear.x and yaw rate `w`
    (rad/s) on angular.z, the rest 0: little-endian CDR with its encapsulation header."""
    store = typestore()
    vector3, twist = store.types[VECTOR3], store.types[TWIST]
    message = twist(linear=vector3(v, 0.0, 0.0), angular=vector3(0.0, 0.0, w))
    return bytes(store.serialize_cdr(message, TWIST, little_endian=True))


def twist_type_hash() -> str:
    """The REP-2011 hash of Twist (`RIHS01_<sha256>`), as Iron and later name the type."""
    return typestore().hash_rihs01(TWIST)
