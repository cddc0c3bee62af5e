"""`nerfoot bench planner --json`: latency of the planner's swept-footprint check."""

from __future__ import annotations

import argparse

from nerfoot.cli.tree import CommandTree, emit_json


def register(tree: CommandTree) -> None:
    """Add `nerfoot bench planner`."""
    parser = tree.command(
        "planner",
        _bench,
        group="bench",
        help="latency of planning: n_v x n_w candidates + stop, each swept and checked",
        description=(
            "Median and p99 milliseconds of one Planner.plan call (candidates, the exact "
            "swept-footprint check of all of them, scoring) on fixed scenes: open floor, a wall "
            "ahead, a pillar, a narrow corridor. Wall and thread-CPU times are both reported."
        ),
    )
    parser.add_argument("--mode", choices=["footprint", "box"], default="footprint", help="check")
    parser.add_argument("--n-v", type=int, default=16, help="linear velocity samples")
    parser.add_argument("--n-w", type=int, default=16, help="angular velocity samples")
    parser.add_argument("--steps", type=int, default=20, help="sub-steps per candidate")
    parser.add_argument("--horizon", type=float, default=1.0, help="hold time, seconds")
    parser.add_argument("--resolution", type=float, default=0.01, help="floor grid, metres")
    parser.add_argument("--iterations", type=int, default=200, help="timed calls per scene")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _bench(args: argparse.Namespace) -> int:
    from edge_runtime.planner import PlannerParams  # noqa: PLC0415 (keeps the CLI import-light)
    from edge_runtime.planner.bench import run  # noqa: PLC0415
    from nerfoot.errors import InputError  # noqa: PLC0415

    try:
        params = PlannerParams(
            footprint=args.mode,
            n_v=args.n_v,
            n_w=args.n_w,
            steps=args.steps,
            horizon_s=args.horizon,
        )
    except ValueError as exc:
        raise InputError(str(exc), field="planner") from None
    if args.iterations < 1 or not args.resolution > 0:
        raise InputError("need --iterations >= 1 and --resolution > 0", field="--iterations")
    out = run(params, iterations=args.iterations, resolution=args.resolution)
    if args.json:
        emit_json(out)
    else:
        print(
            f"{out['mode']}: {out['candidates']} candidates x {out['steps']} steps: "
            f"p50 {out['p50_ms']:.2f} ms, p99 {out['p99_ms']:.2f} ms "
            f"(cpu p50 {out['p50_cpu_ms']:.2f} ms, load {out['load_avg_1m']})"
        )
        for name, s in out["scenes"].items():
            print(
                f"  {name:9s} p50 {s['p50_ms']:.2f} ms  p99 {s['p99_ms']:.2f} ms  safe {s['safe']}"
            )
    return 0
