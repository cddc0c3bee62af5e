"""`nerfoot experiment sparsity|pose-noise CAPTURE`: the paper's Table I and Table II;
`nerfoot experiment reach --bundle DIR --robot NAME|URDF`: its Fig. 1 as a measurement."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from nerfoot.cli.tree import CommandTree, emit_json
from nerfoot.errors import InputError


def register(tree: CommandTree) -> None:
    """Add `nerfoot experiment sparsity`, `pose-noise` and `reach`."""
    sp = tree.command(
        "sparsity",
        _sparsity,
        group="experiment",
        help="Table I: held-out quality and footprint error by spins x frames per spin",
        description=(
            "Train one field per cell on the first SPINS spins of a simulated capture "
            "(true masks and poses), FRAMES per spin; held out: 8 frames of the first spin. "
            "Make a capture with enough spins first, e.g. "
            "`nerfoot sim capture --robot husky --spins 6 --frames 300 --out CAP`."
        ),
    )
    sp.add_argument("--spins", default="6,3,1", help="comma-separated spin counts")
    sp.add_argument("--frames-per-spin", default="50,25,10", help="comma-separated")
    pn = tree.command(
        "pose-noise",
        _pose_noise,
        group="experiment",
        help="Table II: initial pose error, default (se3) vs plane optimiser",
        description=(
            "Train one field per (error, optimiser) on a simulated capture whose true poses get "
            "Gaussian spin-angle error of the given RMS (degrees); error 0 is the baseline."
        ),
    )
    pn.add_argument("--errors", default="0,1,2,5,10", help="comma-separated RMS errors, degrees")
    pn.add_argument("--optimisers", default="se3,plane", help="comma-separated: se3, plane")
    pn.add_argument("--seed", type=int, default=0, help="noise seed")
    for parser in (sp, pn):
        parser.add_argument("capture", type=Path, help="simulated capture folder (with truth/)")
        parser.add_argument("--out", type=Path, required=True, help="folder for table.md, plot")
        parser.add_argument(
            "--set",
            default="{}",
            metavar="JSON",
            help="nerf settings overrides for every cell, e.g. '{\"iterations\": 800}'",
        )
        parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    _register_reach(tree)


def _register_reach(tree: CommandTree) -> None:
    rp = tree.command(
        "reach",
        _reach,
        group="experiment",
        help="Fig. 1: the floor the footprint and the box controllers admit, judged by the "
        "true robot in the simulated room",
        description=(
            "Over a grid of floor poses in a camera's view (5 cm, 16 headings), the poses each "
            "controller's planner check admits on the bundle (footprint; box, the paper's "
            "baseline) and with the robot's true footprint (oracle); an admitted pose where the "
            "robot's URDF collision shapes touch a wall or furniture is unsafe. Then, closed "
            "loop, each controller drives the robot to --goals goals near walls and furniture "
            "(and one 5 cm from a wall) through the full daemon path. docs/reach.md."
        ),
    )
    rp.add_argument("--bundle", type=Path, required=True, help="nerfoot-bundle folder")
    rp.add_argument("--robot", required=True, help="husky or a URDF file: the true robot")
    rp.add_argument("--world", type=Path, default=None, help="world TOML; none: the shipped room")
    rp.add_argument("--seed", type=int, default=0, help="world seed (textures, later goals)")
    rp.add_argument(
        "--camera", default=None, help="world camera; none: the world's first the bundle has"
    )
    rp.add_argument(
        "--calibration",
        default=None,
        help="the bundle's camera for it; none: the same name, or the bundle's only camera",
    )
    rp.add_argument(
        "--goals", type=int, default=20, help="closed-loop goals near obstacles (0: static only)"
    )
    rp.add_argument(
        "--margin",
        default=None,
        help="planner margin, m, or 'urdf': the config's plus how far the URDF's collision "
        "shapes reach past the robot's visible outline; none: the config default",
    )
    rp.add_argument("--timeout", type=float, default=60.0, help="seconds each drive may take")
    rp.add_argument(
        "--crops",
        action="store_true",
        help="the daemon segments tracked robots with the bundle's crop model (crops.enabled)",
    )
    rp.add_argument("--out", type=Path, default=None, help="folder for table.md, reach.png")
    rp.add_argument(
        "--report",
        action="store_true",
        help="also put the table and maps into the bundle's training report (needs --out)",
    )
    rp.add_argument("--json", action="store_true", help="print the summary as JSON")


def _planner(margin: str | None, robot: str) -> Any:
    """The planner section `--margin` asks for (a number, 'urdf' or the default)."""
    from pydantic import ValidationError  # noqa: PLC0415

    from edge_runtime.config import PlannerConfig  # noqa: PLC0415

    if margin is None:
        return PlannerConfig()
    if margin == "urdf":
        from nerfoot.site.reach import urdf_planner  # noqa: PLC0415

        return urdf_planner(robot)
    value = _list(margin, float, "--margin")[0]
    try:
        return PlannerConfig(margin_m=value)
    except ValidationError as exc:
        raise InputError.from_validation(exc, path="--margin") from None


def _list(text: str, kind: type, name: str) -> list[Any]:
    try:
        return [kind(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise InputError(f"not a comma-separated list of {kind.__name__}", field=name) from None


def _base(text: str) -> dict[str, Any]:
    from pydantic import ValidationError  # noqa: PLC0415 (import-light CLI)

    from trainer.nerf.config import NerfSettings  # noqa: PLC0415

    try:
        obj = json.loads(text)
    except ValueError as exc:
        raise InputError(f"not JSON ({exc})", field="--set") from None
    if not isinstance(obj, dict):
        raise InputError("must be a JSON object", field="--set")
    try:
        NerfSettings.model_validate(obj)
    except ValidationError as exc:
        raise InputError.from_validation(exc, path="--set") from None
    return obj


def _sparsity(args: argparse.Namespace) -> int:
    from trainer.experiments.sparsity import run_sparsity  # noqa: PLC0415
    from trainer.nerf.store import set_threads  # noqa: PLC0415

    set_threads()
    rows = run_sparsity(
        args.capture,
        args.out,
        _list(args.spins, int, "--spins"),
        _list(args.frames_per_spin, int, "--frames-per-spin"),
        _base(args.set),
    )
    if args.json:
        emit_json({"rows": rows, "table": str(args.out / "table.md")})
    return 0


def _pose_noise(args: argparse.Namespace) -> int:
    from trainer.experiments.pose_noise import run_pose_noise  # noqa: PLC0415
    from trainer.nerf.store import set_threads  # noqa: PLC0415

    optimisers = _list(args.optimisers, str, "--optimisers")
    if not set(optimisers) <= {"se3", "plane"}:
        raise InputError("optimisers are se3 and plane", field="--optimisers")
    set_threads()
    rows = run_pose_noise(
        args.capture,
        args.out,
        _list(args.errors, float, "--errors"),
        optimisers,
        _base(args.set),
        seed=args.seed,
    )
    if args.json:
        emit_json({"rows": rows, "table": str(args.out / "table.md")})
    return 0


def _reach(args: argparse.Namespace) -> int:
    from nerfoot.site.reach import (  # noqa: PLC0415
        add_to_training_report,
        reach_table,
        run_reach,
        write_reach_report,
    )
    from nerfoot.site.reach_loop import LoopSettings  # noqa: PLC0415

    if args.report and args.out is None:
        raise InputError("--report needs --out (the folder the maps are written to)", field="--out")
    planner = _planner(args.margin, args.robot)
    result = run_reach(
        args.bundle,
        args.robot,
        world_path=args.world,
        seed=args.seed,
        camera=args.camera,
        calibration=args.calibration,
        planner=planner,
        loop=(
            LoopSettings(goals=args.goals, timeout_s=args.timeout, crops=args.crops)
            if args.goals > 0
            else None
        ),
    )
    if args.out is not None:
        paths = write_reach_report(result, args.out)
        if args.report:
            add_to_training_report(result, paths["picture"], args.bundle)
    if args.json:
        emit_json(result.summary)
    else:
        sys.stdout.write(reach_table(result.summary))
    return 0
