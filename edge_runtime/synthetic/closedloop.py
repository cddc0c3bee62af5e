"""A closed loop on simulated streams, for `nerfoot soak` and `nerfoot bench edge`.

N synthetic cameras each watch one robot; the full daemon path runs (reader threads,
the bundle in onnxruntime, pose fit, tracker, planner, safety) and sends over real zenoh
on 127.0.0.1 to one drivers `Receiver` per robot, whose setpoints move the robots. Robots
drive laps of a loop of waypoints (a new lap when one ends), so commands never stop.
"""

from __future__ import annotations

import math
import resource
import tempfile
import threading
from collections import Counter
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from shapely.geometry import Polygon

from drivers import Receiver, Setpoint, generate_key, write_key
from edge_runtime.config import EdgeConfig
from edge_runtime.daemon import EdgeDaemon
from edge_runtime.daemon_thread import DaemonThread
from edge_runtime.synthetic.model import make_synthetic_bundle
from edge_runtime.synthetic.recording import Codec, recording_path, write_recording
from edge_runtime.synthetic.scene import SyntheticScene, default_camera
from edge_runtime.synthetic.world import SyntheticWorld
from nerfoot.geometry import Footprint, Pose2D
from nerfoot.net import free_port

FOOTPRINT = Footprint.rectangle(-0.3, 0.4, -0.25, 0.25)
FLOOR = [(-0.5, -1.5), (3.0, -1.5), (3.0, 1.5), (-0.5, 1.5)]
PATROL = ((2.2, 0.0), (2.0, 0.7), (1.2, 0.8), (0.9, 0.0), (1.2, -0.8), (2.0, -0.7))
"""A loop of waypoints, none more than a right angle off the way there, driven round and
round (a goal straight behind a stopped robot is a standstill for a dynamic window)."""
STAGES = ("decode", "queue", "inference", "fit", "plan", "send", "frame_to_command")


@dataclass
class RobotLog:
    """What one robot's receiver applied, and the truth about where it went."""

    setpoints: Counter[str] = field(default_factory=Counter)
    max_off_floor_m2: float = 0.0
    min_gap_m: float = math.inf


def _config(
    tmp: Path,
    *,
    cameras: int,
    fps: float,
    ports: list[int],
    footprint: str,
    video: Path | None,
    http_port: int,
) -> EdgeConfig:
    cams, robots = {}, {}
    for i in range(cameras):
        cam, rid = f"cam{i}", f"r{i}"
        cams[cam] = {
            "source": cam if video is None else str(video),
            "kind": "synthetic" if video is None else "opencv",
            "loop": video is not None,
            "calibration": "cam0",
            "floor": {"polygons": [FLOOR]},
            "robots": [rid],
            "fps": fps,
        }
        key = tmp / f"{rid}.key"
        write_key(key, generate_key())
        robots[rid] = {
            "transport": "zenoh",
            "key_file": str(key),
            "options": {"connect": [f"tcp/127.0.0.1:{ports[i]}"], "listen": []},
            "limits": {"v_max": 0.5, "w_max": 1.2},
            "goals": [{"camera": cam, "waypoints": [list(p) for p in PATROL], "tolerance_m": 0.2}],
        }
    return EdgeConfig.model_validate(
        {
            "bundle": {"path": str(tmp / "bundle"), "precision": "int8", "threads": 1},
            "cameras": cams,
            "robots": robots,
            "planner": {"footprint": footprint},
            "zenoh": {"enabled": False},
            "http": {"port": http_port},
        }
    )


class ClosedLoop:
    """The world, the receivers and the daemon (on its own event loop thread)."""

    def __init__(
        self,
        cameras: int,
        fps: float,
        footprint: str = "footprint",
        *,
        recorded: bool = False,
        http_port: int | None = None,
        resolution: tuple[int, int] | None = None,
        codec: Codec = "mjpeg",
    ) -> None:
        """`recorded`: the cameras replay a recorded video file through OpenCV (decoding
        included, open loop: the robots' motion does not change what the cameras see), at
        `resolution` (width, height; default the calibration camera's) in `codec`.
        `http_port`: serve /status, /metrics and the live view there while running."""
        self.cameras, self.fps = cameras, fps
        self.footprint = footprint
        self.recorded = recorded
        self.resolution = resolution
        self.codec: Codec = codec
        self.http_port = http_port
        self.logs = {f"r{i}": RobotLog() for i in range(cameras)}
        self.daemon: EdgeDaemon | None = None
        self._thread: DaemonThread | None = None
        self.world: SyntheticWorld | None = None
        self._done = threading.Event()

    @contextmanager
    def running(self) -> Iterator[ClosedLoop]:
        """Build and start everything; stop it all on exit (robots stopped first)."""
        with tempfile.TemporaryDirectory(prefix="nerfoot-loop-") as tmp_name, ExitStack() as stack:
            tmp = Path(tmp_name)
            camera, T = default_camera()
            make_synthetic_bundle(tmp / "bundle", {"cam0": (camera, T)}, FOOTPRINT)
            scene = SyntheticScene(camera, T, [np.asarray(FLOOR)], FOOTPRINT)
            ids = [f"r{i}" for i in range(self.cameras)]
            self.world = world = SyntheticWorld(
                {f"cam{i}": scene for i in range(self.cameras)},
                {rid: Pose2D(1.0, 0.0, 0.0) for rid in ids},
                visible={f"cam{i}": {rid} for i, rid in enumerate(ids)},
            )
            ports = [free_port() for _ in ids]
            video = None
            if self.recorded:
                video = recording_path(tmp, self.codec)
                lap = [Pose2D(1.0 + 0.02 * k, 0.1 * math.sin(k / 8.0), 0.0) for k in range(60)]
                size = self.resolution or (camera.width, camera.height)
                frames = (scene.render([pose]) for pose in lap)
                write_recording(video, frames, self.fps, size, self.codec)
            config = _config(
                tmp,
                cameras=self.cameras,
                fps=self.fps,
                ports=ports,
                footprint=self.footprint,
                video=video,
                http_port=self.http_port or 0,
            )
            for rid, port in zip(ids, ports, strict=True):
                stack.enter_context(self._receiver(rid, config, port))
            self.daemon = EdgeDaemon(config, context={"world": world})
            self._thread = thread = DaemonThread(self.daemon, http=self.http_port is not None)
            stack.callback(thread.stop)
            thread.start()
            truth = threading.Thread(target=self._watch_truth, daemon=True)
            truth.start()
            stack.callback(self._done.set)
            yield self

    def _receiver(self, rid: str, config: EdgeConfig, port: int) -> Receiver:
        from drivers import load_key  # noqa: PLC0415

        log = self.logs[rid]
        world = self.world
        assert world is not None

        def apply(sp: Setpoint) -> None:
            log.setpoints[sp.reason] += 1
            world.apply(rid, sp.v, sp.w)

        return Receiver(
            "zenoh",
            rid,
            load_key(config.robots[rid].key_file),
            options={"listen": [f"tcp/127.0.0.1:{port}"]},
            timeout_s=config.robots[rid].watchdog_ms / 1e3,
            output=apply,
        )

    def _watch_truth(self) -> None:
        floor = Polygon(FLOOR)
        while not self._done.wait(0.01):
            assert self.world is not None and self.daemon is not None
            for rid, pose in self.world.poses().items():
                outline = Polygon(FOOTPRINT.at(pose))
                log = self.logs[rid]
                log.max_off_floor_m2 = max(log.max_off_floor_m2, outline.difference(floor).area)
                log.min_gap_m = min(log.min_gap_m, floor.exterior.distance(outline))
                self._patrol(rid, pose)

    def _patrol(self, rid: str, pose: Pose2D) -> None:
        daemon = self.daemon
        if daemon is None or daemon.planning is None:
            return
        ch = daemon.channels[rid]
        if ch.stop_reason is not None and ch.stop_reason.value == "goal_reached":
            cam = f"cam{rid[1:]}"
            goal = {"camera": cam, "waypoints": [list(p) for p in PATROL], "tolerance_m": 0.2}
            ch.stop_reason = None  # one new lap per arrival
            if self._thread is not None:
                self._thread.call(daemon.planning.goal_from_message, rid, goal, {cam})

    def report(self, seconds: float, skip: dict[str, int] | None = None) -> dict[str, Any]:
        """Stage latencies (ms, p50/p99), fps, drops, stops, CPU and RSS since `skip`."""
        daemon = self.daemon
        assert daemon is not None
        stages = {}
        for stage in STAGES:
            values = list(daemon.samples[stage])[(skip or {}).get(stage, 0) :]
            ms = np.asarray(values) * 1e3
            stages[stage] = {
                "n": len(values),
                "p50_ms": float(np.percentile(ms, 50)) if len(ms) else None,
                "p99_ms": float(np.percentile(ms, 99)) if len(ms) else None,
            }
        cams = daemon.status()["cameras"]
        frames = sum(c["frames"] for c in cams.values())
        drops = sum(c["drops"] for c in cams.values())
        usage = resource.getrusage(resource.RUSAGE_SELF)
        return {
            "stages": stages,
            "fps_per_camera": {n: c["frames"] / seconds for n, c in cams.items()},
            "frames": frames,
            "drops": drops,
            "drop_pct": 100.0 * drops / frames if frames else None,
            "stops": stops_by_reason(daemon),
            "robot_setpoints": {rid: dict(log.setpoints) for rid, log in self.logs.items()},
            "max_off_floor_m2": max(log.max_off_floor_m2 for log in self.logs.values()),
            "min_gap_to_edge_m": min(log.min_gap_m for log in self.logs.values()),
            "cpu_s": usage.ru_utime + usage.ru_stime,
            "rss_mb": usage.ru_maxrss / 1024.0,
        }


def stops_by_reason(daemon: EdgeDaemon) -> dict[str, dict[str, float]]:
    """robot -> reason -> stops started (from the stops counter)."""
    out: dict[str, dict[str, float]] = {}
    for metric in daemon.metrics.stops.collect():
        for sample in metric.samples:
            if sample.name.endswith("_total"):
                out.setdefault(sample.labels["robot"], {})[sample.labels["reason"]] = sample.value
    return out
