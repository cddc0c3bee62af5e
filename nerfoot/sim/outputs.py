"""Guard for output folders: replace an earlier output of ours, never someone's other files."""

from __future__ import annotations

from pathlib import Path

from nerfoot.errors import InputError


def check_replaceable(out: Path, marker: str) -> None:
    """`out` may be written if absent, empty, or an earlier output (it holds `marker`)."""
    if not out.exists():
        return
    if not out.is_dir() or (any(out.iterdir()) and not (out / marker).exists()):
        raise InputError(
            f"exists and is not an earlier output (no {marker}); choose another folder",
            path=out,
            field="--out",
        )
