"""The zenoh command-line options every command that opens a zenoh session takes."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from nerfoot.errors import InputError


def add_zenoh_group(parser: argparse.ArgumentParser) -> None:
    """How to reach zenoh peers: mode, endpoints, a JSON5 config, scouting (every command
    that opens a zenoh session takes the same options)."""
    zenoh = parser.add_argument_group("zenoh")
    zenoh.add_argument("--mode", choices=("peer", "client"), default="peer")
    zenoh.add_argument("--connect", action="append", default=[], help="endpoint, repeatable")
    zenoh.add_argument(
        "--listen", action="append", default=None, help="endpoint, repeatable (default loopback)"
    )
    zenoh.add_argument("--zenoh-config", type=Path, help="zenoh JSON5 config (TLS, ACL)")
    zenoh.add_argument("--multicast-scouting", action="store_true", help="discover by multicast")


def zenoh_options(args: argparse.Namespace) -> dict[str, Any]:
    """The zenoh session options (drivers.zenoh.transport.ZenohOptions) of the zenoh group."""
    opts: dict[str, Any] = {
        "mode": args.mode,
        "connect": list(args.connect),
        "multicast_scouting": args.multicast_scouting,
    }
    if args.listen is not None:
        opts["listen"] = args.listen
    if args.zenoh_config is not None:
        opts["config"] = args.zenoh_config
    return opts


def zenoh_session_config(args: argparse.Namespace) -> Any:
    """The zenoh session config the zenoh group asks for (a bad --zenoh-config is bad
    input)."""
    from drivers.errors import ConfigError  # noqa: PLC0415
    from drivers.zenoh.transport import ZenohOptions, session_config  # noqa: PLC0415

    try:
        return session_config(ZenohOptions(**zenoh_options(args)))
    except ConfigError as exc:
        raise InputError(str(exc), field="--zenoh-config") from None
