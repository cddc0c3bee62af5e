"""TOML files: read with a one-line error, written atomically from plain dicts (the
gateway config the soak writes, the site file `nerfoot site register` writes)."""

from __future__ import annotations

import json
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from nerfoot.atomic import write_text
from nerfoot.errors import InputError
from nerfoot.formats.textfile import read_text

M = TypeVar("M", bound=BaseModel)


def _value(value: Any) -> str:
    """A TOML value: strings, numbers and booleans as JSON writes them (the same syntax in
    TOML for these), lists of them, and tables inline."""
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{json.dumps(k)} = {_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    return json.dumps(value)


def toml_text(config: Mapping[str, Any]) -> str:
    """`config` as TOML: every top-level table a `[section]`, nested tables inline."""
    lines = [
        f"{json.dumps(k)} = {_value(v)}" for k, v in config.items() if not isinstance(v, Mapping)
    ]
    for key, table in config.items():
        if isinstance(table, Mapping):
            lines.append(f"\n[{json.dumps(key)}]")
            lines += [f"{json.dumps(k)} = {_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def write_toml(path: Path, config: Mapping[str, Any]) -> None:
    """Write `config` to `path` as TOML, atomically."""
    write_text(path, toml_text(config))


def read_toml(path: Path) -> dict[str, Any]:
    """A TOML file's top-level table; InputError naming the file when it is missing,
    unreadable or not TOML."""
    text = read_text(path)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML ({exc})", path=path) from None


def load_toml_model(path: str | Path, fmt: str, model: type[M]) -> M:
    """A TOML file whose `format` is `fmt`, validated as `model`; InputError naming the file
    and the first field at fault."""
    path = Path(path)
    raw = read_toml(path)
    if raw.get("format") != fmt:
        raise InputError(
            f"unknown format {raw.get('format')!r}, expected {fmt!r}", path=path, field="format"
        )
    try:
        return model.model_validate(raw)
    except ValidationError as exc:
        raise InputError.from_validation(exc, path=path) from None
