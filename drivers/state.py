"""Small state files that must survive a crash or a reboot: replay counters, e-stop latches.

Written whole to a temporary file beside the target, fsynced, renamed over it and the folder
fsynced, so a reader (the next boot) sees the old state or the new one, never half of one.
The default folder follows systemd's `StateDirectory=` (`$STATE_DIRECTORY`), then
`$NERFOOT_STATE_DIR`, then the XDG state folder. Hand-written because the drivers depend on
nothing else in the project (nerfoot.atomic does the same for the offline tools).
"""

from __future__ import annotations

import json
import os
import secrets
from pathlib import Path
from typing import Any

from drivers.errors import ConfigError


def default_state_dir() -> Path:
    """Where state files go when no path is given."""
    for var in ("NERFOOT_STATE_DIR", "STATE_DIRECTORY"):
        value = os.environ.get(var)
        if value:
            return Path(value.split(":")[0])
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "nerfoot"


def read_state(path: Path) -> dict[str, Any]:
    """The JSON object stored at `path`, {} when there is none; ConfigError (naming the file)
    when it exists but cannot be read or is not a JSON object: state is never guessed."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return {}
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read state file: {exc.strerror}") from None
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise ConfigError(f"{path}: state file is not JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: state file must hold a JSON object")
    return data


def write_state(path: Path, state: dict[str, Any]) -> None:
    """Replace the state at `path` atomically and durably (file and folder fsynced)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(state, f, sort_keys=True)
            f.flush()
            os.fsync(f.fileno())
        tmp.replace(path)
        folder = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(folder)
        finally:
            os.close(folder)
    finally:
        tmp.unlink(missing_ok=True)
