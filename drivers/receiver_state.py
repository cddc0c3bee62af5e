"""What a robot's receiver keeps across a crash or reboot: its replay floor and e-stop latch.

One small JSON file per robot, written through `drivers.state.write_state` (atomic, fsynced):

    {"format": 1, "robot": "husky1", "last_seq": 1766548800123456 | null, "estopped": false}

`last_seq` is a counter the receiver accepted (the sender's wall-clock microseconds); null
when none is stored (a new robot, or after `nerfoot robot state --forget-counter`).
docs/protocol.md ("Receiver state") gives the persistence rule and the recovery steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drivers.errors import ConfigError
from drivers.state import default_state_dir, read_state, write_state

FORMAT = 1
_U64 = 1 << 64


@dataclass(frozen=True)
class ReceiverState:
    """The persisted part of a receiver: the last stored counter and whether it is e-stopped."""

    last_seq: int | None = None
    estopped: bool = False


def default_state_path(robot_id: str) -> Path:
    """Where `nerfoot robot listen` keeps the state of `robot_id` unless told otherwise."""
    return default_state_dir() / f"receiver-{robot_id}.json"


def load_receiver_state(path: Path, robot_id: str) -> ReceiverState:
    """The state stored at `path` (the empty state when there is no file); ConfigError naming
    the file and field when it is unreadable, corrupt or another robot's: never guessed."""
    data = read_state(path)
    if not data:
        return ReceiverState()
    expected = {"format", "robot", "last_seq", "estopped"}
    if set(data) != expected:
        missing, extra = sorted(expected - set(data)), sorted(set(data) - expected)
        raise ConfigError(f"{path}: state file fields: missing {missing}, unknown {extra}")
    if data["format"] != FORMAT:
        raise ConfigError(f"{path}: format: expected {FORMAT}, got {data['format']!r}")
    if data["robot"] != robot_id:
        raise ConfigError(f"{path}: robot: the file is {data['robot']!r}'s, not {robot_id!r}'s")
    last_seq = data["last_seq"]
    if last_seq is not None and not (_is_int(last_seq) and 0 <= last_seq < _U64):
        raise ConfigError(f"{path}: last_seq: must be null or an integer in 0..2^64-1")
    if not isinstance(data["estopped"], bool):
        raise ConfigError(f"{path}: estopped: must be true or false")
    return ReceiverState(last_seq, data["estopped"])


def save_receiver_state(path: Path, robot_id: str, state: ReceiverState) -> None:
    """Replace the state at `path` atomically and durably."""
    record: dict[str, Any] = {
        "format": FORMAT,
        "robot": robot_id,
        "last_seq": state.last_seq,
        "estopped": state.estopped,
    }
    write_state(path, record)


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)
