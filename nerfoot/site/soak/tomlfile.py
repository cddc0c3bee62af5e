"""A config dict written as the TOML file `nerfoot edge run` reads (atomically)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from nerfoot.atomic import write_text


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
