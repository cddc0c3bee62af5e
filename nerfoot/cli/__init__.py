"""The `nerfoot` console script.

Each subcommand lives in a module `nerfoot/cli/cmd_<name>.py` with a function
`register(commands: CommandTree) -> None`; modules are found by name, so adding a command
touches nothing else. Registration must stay import-light (no torch, no pybullet): heavy
libraries are imported inside the handlers, so the gateway's `nerfoot` runs without them.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys
from collections.abc import Sequence

from nerfoot import __version__
from nerfoot.cli.tree import CommandTree
from nerfoot.errors import InputError
from nerfoot.logs import LOG_FORMATS, LogFormat, formatter

log = logging.getLogger(__name__)

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser, with every discovered subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="nerfoot",
        description="NeRFoot: learn a robot's footprint from CCTV and drive it safely by wire.",
        allow_abbrev=False,  # `robot send --v` must reach the subcommand, not match --version
    )
    parser.add_argument("--version", action="version", version=f"nerfoot {__version__}")
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="-vv for debug logs on stderr"
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="only warnings and errors")
    parser.add_argument(
        "--log-format",
        choices=LOG_FORMATS,
        default="auto",
        help="stderr logs: text, journal (one line an event with its syslog priority), json "
        "(with robot, camera and reason fields); auto: journal under systemd, else text",
    )
    tree = CommandTree(parser)
    package = importlib.import_module(__name__)
    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda m: m.name):
        if info.name.startswith("cmd_"):
            importlib.import_module(f"{__name__}.{info.name}").register(tree)
    return parser


def configure_logging(verbose: int, quiet: bool, log_format: LogFormat = "auto") -> None:
    """Configure the root logger once, on stderr; stdout is kept for command output."""
    level = logging.WARNING if quiet else (logging.DEBUG if verbose >= 2 else logging.INFO)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(formatter(log_format))
    logging.basicConfig(level=level, handlers=[handler])


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the command line, run the chosen handler and map its outcome to an exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(args.verbose, args.quiet, args.log_format)
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT
    try:
        status = handler(args)
    except InputError as exc:
        print(f"nerfoot: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("nerfoot: interrupted", file=sys.stderr)
        return EXIT_FAILURE
    return EXIT_OK if status is None else int(status)


if __name__ == "__main__":
    sys.exit(main())
