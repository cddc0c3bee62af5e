"""`nerfoot bench edge`: N simulated streams through the full daemon path to receivers."""

from __future__ import annotations

import argparse
import logging
import resource
import time

from edge_runtime.synthetic.recording import CODECS
from nerfoot.cli.tree import CommandTree, emit_json, resolution
from nerfoot.errors import InputError

log = logging.getLogger(__name__)


def _bench(args: argparse.Namespace) -> int:
    from edge_runtime.synthetic.closedloop import STAGES, ClosedLoop  # noqa: PLC0415

    size = args.resolution
    if (size is not None or args.codec != "mjpeg") and not args.recorded:
        raise InputError("--resolution and --codec need --recorded", field="--resolution")
    if size is not None and min(size) <= 0:
        raise InputError(f"{size[0]}x{size[1]}: must be positive", field="--resolution")
    loop = ClosedLoop(
        cameras=args.cameras,
        fps=args.fps,
        footprint=args.footprint,
        recorded=args.recorded,
        resolution=size,
        codec=args.codec,
    )
    with loop.running():
        time.sleep(args.warmup)
        assert loop.daemon is not None
        skip = {s: len(loop.daemon.samples[s]) for s in STAGES}
        start = {n: p.reader.counters.frames for n, p in loop.daemon.pipelines.items()}
        drops0 = {n: p.reader.counters.drops for n, p in loop.daemon.pipelines.items()}
        cpu0 = _cpu()
        t0 = time.monotonic()
        time.sleep(args.seconds)
        wall = time.monotonic() - t0
        cpu = _cpu() - cpu0
        report = loop.report(wall, skip)
        frames = {n: p.reader.counters.frames - start[n] for n, p in loop.daemon.pipelines.items()}
        drops = {n: p.reader.counters.drops - drops0[n] for n, p in loop.daemon.pipelines.items()}
    total, dropped = sum(frames.values()), sum(drops.values())
    report.update(
        {
            "cameras": args.cameras,
            "streams": "recorded" if args.recorded else "simulated",
            "resolution": list(size or _camera_size()),
            "codec": args.codec if args.recorded else None,
            "fps_target": args.fps,
            "seconds": wall,
            "fps_per_camera": {n: f / wall for n, f in frames.items()},
            "frames": total,
            "drops": dropped,
            "drop_pct": 100.0 * dropped / total if total else None,
            "cpu_pct_of_one_core": 100.0 * cpu / wall,
        }
    )
    f2c = report["stages"]["frame_to_command"]
    log.info(
        "%d cameras at %.0f fps: frame-to-command p50 %.1f ms p99 %.1f ms, drops %.2f %%",
        args.cameras,
        args.fps,
        f2c["p50_ms"] or -1,
        f2c["p99_ms"] or -1,
        report["drop_pct"] or 0,
    )
    if args.json:
        emit_json(report)
    else:
        for stage, v in report["stages"].items():
            print(f"{stage:18s} n={v['n']:6d} p50={v['p50_ms']} ms p99={v['p99_ms']} ms")
        print(
            f"drops {report['drop_pct']} %  cpu {report['cpu_pct_of_one_core']:.0f} %  "
            f"rss {report['rss_mb']:.0f} MB"
        )
    return 0


def _camera_size() -> tuple[int, int]:
    """The synthetic streams' own size (what the bench runs at without --resolution)."""
    from edge_runtime.synthetic.scene import default_camera  # noqa: PLC0415

    camera, _ = default_camera()
    return camera.width, camera.height


def _cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def register(tree: CommandTree) -> None:
    """Add `nerfoot bench edge`."""
    p = tree.command(
        "edge",
        _bench,
        help="edge daemon benchmark: per-stage and frame-to-command latency, fps, drops, CPU, RSS",
        group="bench",
    )
    p.add_argument("--cameras", type=int, default=4, help="simulated camera streams")
    p.add_argument("--fps", type=float, default=15.0, help="frame rate of each stream")
    p.add_argument("--seconds", type=float, default=10.0, help="measured time (after warm-up)")
    p.add_argument("--warmup", type=float, default=2.0, help="seconds run before measuring")
    p.add_argument("--footprint", choices=["footprint", "box"], default="footprint")
    p.add_argument(
        "--recorded",
        action="store_true",
        help="replay a recorded video file per camera through OpenCV (decoding included; open "
        "loop) instead of live simulated streams",
    )
    p.add_argument(
        "--resolution",
        type=resolution,
        default=None,
        help="WIDTHxHEIGHT of the recorded streams, e.g. 1920x1080 (default 640x480)",
    )
    p.add_argument(
        "--codec",
        choices=CODECS,
        default="mjpeg",
        help="codec of the recorded streams (h264 needs PyAV: the bench extra)",
    )
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
