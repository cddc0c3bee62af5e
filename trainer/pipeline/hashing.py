"""Content hashes: what a stage read (capture parts, upstream outputs, settings) and wrote."""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from nerfoot.errors import InputError

CAPTURE_FIELDS = ("camera", "fps", "scale", "facing_camera_frame")
"""capture.json fields a stage may declare as inputs (hashed as canonical JSON)."""
CAPTURE_FILES = ("video", "boxes")
"""capture files a stage may declare as inputs (hashed by content)."""
CAPTURE_INPUTS = CAPTURE_FIELDS + CAPTURE_FILES

_CHUNK = 1 << 20


def hash_json(obj: Any) -> str:
    """sha256 of `obj` as canonical JSON (sorted keys)."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _update_file(h: Any, path: Path) -> None:
    with path.open("rb") as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)


def hash_paths(root: Path, relatives: Iterable[str]) -> str | None:
    """sha256 over files and folders (recursively, by relative name and content).

    None when any of them is missing, so a deleted output never matches a recorded hash.
    """
    h = hashlib.sha256()
    for rel in relatives:
        path = root / rel
        if path.is_file():
            h.update(f"f:{rel}\n".encode())
            _update_file(h, path)
        elif path.is_dir():
            for sub in sorted(p for p in path.rglob("*") if p.is_file()):
                h.update(f"f:{sub.relative_to(root).as_posix()}\n".encode())
                _update_file(h, sub)
        else:
            return None
    return h.hexdigest()


def _capture_files(root: Path, raw: Mapping[str, Any], part: str) -> list[Path]:
    """The files behind a capture part: the video (or frames pattern) or the boxes file."""
    if part == "boxes":
        return [root / str(raw.get("boxes", "boxes.csv"))]
    if "frames" in raw:
        pattern = re.sub(r"%0?\d*d", "*", str(raw["frames"]))
        return sorted(root.glob(pattern))
    return [root / str(raw.get("video", "video.mp4"))]


def hash_capture_inputs(root: Path, parts: Iterable[str]) -> dict[str, str]:
    """sha256 per declared capture part of the capture folder `root`."""
    manifest = root / "capture.json"
    try:
        raw = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read: {exc}", path=manifest) from exc
    out: dict[str, str] = {}
    for part in parts:
        if part in CAPTURE_FIELDS:
            out[part] = hash_json(raw.get(part))
        elif part in CAPTURE_FILES:
            h = hashlib.sha256()
            for path in _capture_files(root, raw, part):
                h.update(path.name.encode())
                _update_file(h, path)
            out[part] = h.hexdigest()
        else:
            raise ValueError(f"unknown capture input {part!r}; known: {CAPTURE_INPUTS}")
    return out
