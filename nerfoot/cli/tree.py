"""The tree of subcommands that `cmd_*` modules register into."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from typing import Any

Handler = Callable[[argparse.Namespace], int | None]


class CommandTree:
    """Subcommands and groups of subcommands (`sim capture`, `bench transport`...).

    A group is made on first use, so several modules can add commands to the same group.
    """

    def __init__(self, parser: argparse.ArgumentParser) -> None:
        self._root = parser.add_subparsers(title="commands", metavar="COMMAND")
        self._groups: dict[str, Any] = {}

    def command(
        self,
        name: str,
        handler: Handler,
        help: str,
        description: str | None = None,
        group: str | None = None,
    ) -> argparse.ArgumentParser:
        """Add `nerfoot [group] name`; returns its parser for the command's options."""
        parent = self._root if group is None else self._group(group)
        parser: argparse.ArgumentParser = parent.add_parser(
            name,
            help=help,
            description=description or help,
            formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        )
        parser.set_defaults(handler=handler)
        return parser

    def _group(self, name: str) -> Any:
        if name not in self._groups:
            parser = self._root.add_parser(
                name, help=GROUP_HELP.get(name, name), description=GROUP_HELP.get(name, name)
            )
            self._groups[name] = parser.add_subparsers(title=f"{name} commands", metavar="COMMAND")
        return self._groups[name]


GROUP_HELP = {
    "sim": "simulated world: calibration captures and evaluation sets",
    "eval": "evaluate masks, poses, footprints and segmenters against ground truth",
    "robot": "robot side of drive-by-wire: receiver and bring-up sender",
    "edge": "the gateway daemon",
    "fleet": "every gateway, camera and robot on the zenoh network",
    "bundle": "model bundles: signing keys, signatures",
    "experiment": "the paper's experiments (Table I, Table II, Fig. 1 reach)",
    "bench": "performance benchmarks (--json for machine-readable numbers)",
    "lens": "camera intrinsics (K, distortion) for capture.json: chessboard calibration",
    "site": "the site: every camera's floor frame in one site frame",
}


def resolution(text: str) -> tuple[int, int]:
    """An argparse type: `WIDTHxHEIGHT` as (width, height); each command bounds them."""
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError("expected WIDTHxHEIGHT, e.g. 640x480") from None
    return w, h


def seed_number(text: str) -> int:
    """An argparse type: a random seed, a whole number >= 0."""
    try:
        seed = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError("expected a whole number") from None
    if seed < 0:
        raise argparse.ArgumentTypeError("must be >= 0 (numpy's generators take no negatives)")
    return seed


def board_corners(text: str) -> tuple[int, int]:
    """An argparse type: a chessboard's `COLSxROWS` inner corners, each at least 2."""
    try:
        cols, rows = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            "expected COLSxROWS inner corners, e.g. 9x6 (a board of 10 x 7 squares)"
        ) from None
    if cols < 2 or rows < 2:
        raise argparse.ArgumentTypeError("a board needs at least 2x2 inner corners")
    return cols, rows


def emit_json(obj: Any) -> None:
    """Print one JSON object on stdout: the `--json` output contract of SPEC."""
    sys.stdout.write(json.dumps(obj, default=_jsonable) + "\n")
    sys.stdout.flush()


def emit_figures(figures: dict[str, Any], as_json: bool) -> None:
    """Print an evaluation's figures: one JSON object with `--json`, else one per line."""
    if as_json:
        emit_json(figures)
        return
    width = max((len(k) for k in figures), default=0) + 2
    for key, value in figures.items():
        shown = f"{value:.4f}" if isinstance(value, float) else str(value)
        sys.stdout.write(f"{key:{width}s}{shown}\n")


def _jsonable(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    if hasattr(value, "__fspath__"):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
