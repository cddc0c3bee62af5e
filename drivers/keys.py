"""Per-robot secret keys: 32 bytes, stored hex or raw in a file only its owner can read."""

from __future__ import annotations

import logging
import os
import secrets
import stat
from pathlib import Path

from drivers.errors import KeyFileError

log = logging.getLogger(__name__)

KEY_SIZE = 32


def load_key(path: str | os.PathLike[str]) -> bytes:
    """Read a 32-byte key from `path` (64 hex digits, optionally with whitespace, or raw bytes).

    Refuses a file that the group or others may read or write: a key that leaked is no key.
    The key itself is never logged or put in an error message.
    """
    path = Path(path)
    try:
        info = path.stat()
        data = path.read_bytes()
    except OSError as exc:
        raise KeyFileError(f"{path}: cannot read key file: {exc.strerror}") from None
    if not stat.S_ISREG(info.st_mode):
        raise KeyFileError(f"{path}: key file is not a regular file")
    if info.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise KeyFileError(
            f"{path}: key file is accessible by group or others "
            f"(mode {stat.S_IMODE(info.st_mode):o}); run: chmod 600 {path}"
        )
    key = _parse(data)
    if key is None:
        raise KeyFileError(
            f"{path}: key file must hold {KEY_SIZE} raw bytes or {2 * KEY_SIZE} hex digits "
            f"(it holds {len(data)} bytes)"
        )
    log.debug("loaded key from %s", path)
    return key


def _parse(data: bytes) -> bytes | None:
    # exactly 32 bytes is raw, whatever they look like: a hex key needs 64 digits
    if len(data) == KEY_SIZE:
        return data
    try:
        key = bytes.fromhex(data.decode("ascii").strip())
    except (UnicodeDecodeError, ValueError):
        return None
    return key if len(key) == KEY_SIZE else None


def generate_key() -> bytes:
    """A fresh random 32-byte key from the operating system's CSPRNG."""
    return secrets.token_bytes(KEY_SIZE)


def write_key(path: str | os.PathLike[str], key: bytes, overwrite: bool = False) -> None:
    """Write `key` as hex to `path`, created with mode 600 (never world-readable, not even briefly).

    The file is written beside its final name and renamed, so a reader sees all of it or nothing.
    """
    if len(key) != KEY_SIZE:
        raise KeyFileError(f"{path}: a key is {KEY_SIZE} bytes, not {len(key)}")
    path = Path(path)
    if path.exists() and not overwrite:
        raise KeyFileError(f"{path}: key file exists; refusing to overwrite it")
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w", encoding="ascii") as f:
            f.write(key.hex() + "\n")
            f.flush()
            os.fsync(f.fileno())
        tmp.replace(path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise KeyFileError(f"{path}: cannot write key file: {exc.strerror}") from None
