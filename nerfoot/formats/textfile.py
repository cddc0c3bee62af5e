"""A text file read with a one-line error (the TOML files, the track log)."""

from __future__ import annotations

from pathlib import Path

from nerfoot.errors import InputError


def read_text(path: Path) -> str:
    """The file's UTF-8 text; InputError naming the file when it is missing or unreadable."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("file is missing", path=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read ({exc})", path=path) from None
