"""`nerfoot edge run --config FILE` and `nerfoot edge check-config FILE`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from nerfoot.cli.tree import CommandTree


def _check(args: argparse.Namespace) -> int:
    from edge_runtime.config import config_errors  # noqa: PLC0415  (import-light registration)

    path = Path(args.file)
    _, errors = config_errors(path)
    for err in errors:
        print(f"{path}: {err}", file=sys.stderr)
    if errors:
        return 2
    print(f"{path}: ok", file=sys.stderr)
    return 0


def _run(args: argparse.Namespace) -> int:
    from edge_runtime.main import run_daemon  # noqa: PLC0415  (onnxruntime, zenoh on demand)

    return run_daemon(Path(args.config))


def register(tree: CommandTree) -> None:
    """Add the `edge` commands."""
    run = tree.command(
        "run",
        _run,
        help="run the gateway daemon (validates the whole config first; SIGTERM stops robots)",
        group="edge",
    )
    run.add_argument("--config", required=True, help="gateway config file (TOML)")
    check = tree.command(
        "check-config",
        _check,
        help="validate a gateway config; print every error with its key path (exit 2)",
        group="edge",
    )
    check.add_argument("file", help="gateway config file (TOML)")
