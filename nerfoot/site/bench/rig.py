"""One `nerfoot bench site` run: a zenoh router, G `nerfoot edge run` processes, R `nerfoot
robot listen` processes and a traffic counter, all clients of the router on 127.0.0.1; the
cameras are recorded videos of the layout (`nerfoot.site.bench.layout`), replayed in a loop
by each gateway's OpenCV reader.

Open loop, on purpose: what a camera shows does not follow the commands. A closed loop
across processes needs a world process that renders and serves every camera (the soak's),
which on a small box takes the CPU the gateways are measured on; the figures here (the
frame-to-command path, the lease's succession, the traffic, the CPU) do not depend on the
robot obeying. The recordings are made from the layout and the seed alone.

The run: everything started, then the run waits until every robot has applied a command
(each gateway loaded its bundle and opened its cameras, the views settled who holds each
lease), runs `warmup_s` more, and measures `seconds`: each gateway's /metrics histogram and
/status counters and every process's CPU time at both ends, the traffic and the receivers'
setpoints in between.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from drivers import generate_key, write_key
from edge_runtime.config import RobotConfig
from edge_runtime.synthetic.closedloop import FLOOR, FOOTPRINT
from edge_runtime.synthetic.model import make_synthetic_bundle
from edge_runtime.synthetic.recording import write_recording
from edge_runtime.synthetic.scene import SyntheticScene, default_camera
from nerfoot.formats.tomlfile import write_toml
from nerfoot.net import free_port
from nerfoot.site.bench.cpu import cpu_seconds, machine_busy_seconds
from nerfoot.site.bench.layout import LAP_S, SiteLayout
from nerfoot.site.bench.receivers import RobotListener
from nerfoot.site.bench.traffic import TrafficCounter
from nerfoot.site.soak import scrape
from nerfoot.site.soak.processes import Router

log = logging.getLogger(__name__)

V_MAX, W_MAX = 0.5, 1.2
"""The robots' limits (those of `nerfoot bench edge`)."""
OPEN_LOOP_MOTION_WINDOW_MS = 1.0
"""`safety.motion_window_ms` of the bench's gateways: the motion check compares a robot's
motion in the pictures with the commands sent, which an open loop contradicts by design
(the recording moves whatever is commanded); a window shorter than a frame period keeps
fewer observations than the check needs, so it never fires. Its cost is not measured."""


class SiteBenchOptions(BaseModel):
    """What one run runs."""

    model_config = ConfigDict(extra="forbid")

    gateways: int = Field(ge=1, description="gateway processes")
    cameras: int = Field(ge=1, description="synthetic cameras, split over the gateways")
    robots: int = Field(ge=1, description="robot receiver processes")
    seconds: float = Field(gt=0, description="measured time, after the start and warm-up")
    fps: float = Field(default=15.0, gt=0, le=60, description="each camera's frame rate")
    warmup_s: float = Field(default=2.0, ge=0, description="run this long before measuring")
    start_timeout_s: float = Field(
        default=120.0,
        gt=0,
        description="longest wait for every robot's first command: each gateway verifies "
        "its bundle, warms the model up and opens its cameras (about 8 s alone on 2 cores; "
        "several at once share them)",
    )
    seed: int = Field(default=0, ge=0, description="where each camera's recording starts")
    logs: Path | None = Field(
        default=None, description="folder the processes' logs are copied into at the end"
    )


@dataclass
class _Gateway:
    """One `nerfoot edge run` process and where it serves /metrics and /status."""

    name: str
    proc: subprocess.Popen[bytes]
    http_port: int
    log_path: Path


def _lap_frames(fps: float) -> int:
    """Frames of one lap of the recordings."""
    return max(2, round(LAP_S * fps))


class SiteBench:
    """The processes of one run (`running`) and its measurement (`measure`)."""

    def __init__(self, options: SiteBenchOptions) -> None:
        self.options = options
        self.layout = SiteLayout(options.gateways, options.cameras, options.robots, options.seed)
        self.gateways: dict[str, _Gateway] = {}
        self.listeners: dict[str, RobotListener] = {}
        self._folder: Path | None = None

    # -- the pieces

    def _recordings(self, folder: Path) -> dict[str, Path]:
        """Each camera's looped video: its robots driving their lanes."""
        camera, T = default_camera()
        scene = SyntheticScene(camera, T, [np.asarray(FLOOR)], FOOTPRINT)
        frames = _lap_frames(self.options.fps)
        paths = {}
        for cam in self.layout.camera_names:
            sightings = self.layout.sightings(cam)
            laps = (scene.render([s.pose(i / frames) for s in sightings]) for i in range(frames))
            paths[cam] = folder / f"{cam}.avi"
            write_recording(
                paths[cam], laps, self.options.fps, (camera.width, camera.height), "mjpeg"
            )
        return paths

    def _config(
        self, gateway: str, folder: Path, router: str, videos: dict[str, Path], http_port: int
    ) -> dict[str, Any]:
        """`gateway`'s config: its cameras, the robots they see, each a client of the router."""
        client = {"mode": "client", "connect": [router]}
        cameras = {
            cam: {
                "source": str(videos[cam]),
                "kind": "opencv",
                "loop": True,
                "calibration": "cam0",
                "floor": {"polygons": [[list(p) for p in FLOOR]]},
                "robots": [s.robot for s in self.layout.sightings(cam)],
                "fps": self.options.fps,
            }
            for cam in self.layout.cameras_of(gateway)
        }
        robots = {}
        for rid in self.layout.robots_of(gateway):
            goals = [
                {"camera": cam, "waypoints": [s.goal()], "tolerance_m": 0.2}
                for cam in self.layout.cameras_of(gateway)
                for s in self.layout.sightings(cam)
                if s.robot == rid
            ]
            robots[rid] = {
                "transport": "zenoh",
                "key_file": str(folder / f"{rid}.key"),
                "options": client,
                "limits": {"v_max": V_MAX, "w_max": W_MAX},
                "goals": goals,
            }
        return {
            "bundle": {"path": str(folder / "bundle"), "precision": "int8", "threads": 1},
            "cameras": cameras,
            "robots": robots,
            "safety": {"motion_window_ms": OPEN_LOOP_MOTION_WINDOW_MS},
            "zenoh": client | {"gateway_id": gateway},
            "http": {"port": http_port},
            "state_dir": str(folder / gateway),
        }

    def _start_gateway(self, name: str, config: Path, folder: Path, http_port: int) -> _Gateway:
        """`nerfoot edge run --config config`, its output in `<name>.log`."""
        log_path = folder / f"{name}.log"
        with log_path.open("a") as out:
            proc = subprocess.Popen(
                [sys.executable, "-m", "nerfoot.cli", "edge", "run", "--config", str(config)],
                stdout=out,
                stderr=subprocess.STDOUT,
            )
        return _Gateway(name, proc, http_port, log_path)

    @staticmethod
    def _stop_gateway(gateway: _Gateway) -> None:
        """SIGTERM (the daemon stops its robots first), SIGKILL if it hangs."""
        if gateway.proc.poll() is None:
            gateway.proc.terminate()
            try:
                gateway.proc.wait(15)
            except subprocess.TimeoutExpired:
                gateway.proc.kill()
                gateway.proc.wait(10)

    # -- running

    @contextmanager
    def running(self) -> Iterator[SiteBench]:
        """Every process up and every robot commanded; all of it stopped on exit."""
        with tempfile.TemporaryDirectory(prefix="nerfoot-bench-site-") as tmp, ExitStack() as stack:
            folder = self._folder = Path(tmp)
            stack.callback(self._keep_logs, folder)  # last on exit: every process ended
            camera, T = default_camera()
            make_synthetic_bundle(folder / "bundle", {"cam0": (camera, T)}, FOOTPRINT)
            for rid in self.layout.robot_names:
                write_key(folder / f"{rid}.key", generate_key())
            videos = self._recordings(folder)
            router = Router(f"tcp/127.0.0.1:{free_port()}", folder / "router.log")
            router.start()
            self.router = router
            stack.callback(router.stop)
            for rid in self.layout.robot_names:
                listener = RobotListener(
                    rid,
                    folder / f"{rid}.key",
                    router.endpoint,
                    # the gateways' robots keep the default watchdog_ms: the receivers match it
                    timeout_s=RobotConfig.model_fields["watchdog_ms"].default / 1e3,
                    state_file=folder / f"receiver-{rid}.json",
                    log_path=folder / f"{rid}.log",
                )
                self.listeners[rid] = listener
                stack.callback(listener.stop)
            self.traffic = TrafficCounter(router.endpoint, self.layout.robot_names)
            stack.callback(self.traffic.close)
            for name in self.layout.gateway_names:
                port = free_port()
                config = folder / f"{name}.toml"
                write_toml(config, self._config(name, folder, router.endpoint, videos, port))
                gateway = self._start_gateway(name, config, folder, port)
                self.gateways[name] = gateway
                stack.callback(self._stop_gateway, gateway)  # first stopped: before receivers
            self._wait_commanded()
            time.sleep(self.options.warmup_s)
            yield self

    def _keep_logs(self, folder: Path) -> None:
        """Copy the processes' logs into `options.logs` (where given)."""
        if self.options.logs is None:
            return
        self.options.logs.mkdir(parents=True, exist_ok=True)
        for path in folder.glob("*.log"):
            shutil.copyfile(path, self.options.logs / path.name)

    def _wait_commanded(self) -> None:
        """Until every robot applied a command; RuntimeError naming what did not start."""
        end = time.monotonic() + self.options.start_timeout_s
        while time.monotonic() < end:
            for gateway in self.gateways.values():
                if gateway.proc.poll() is not None:
                    raise RuntimeError(
                        f"gateway {gateway.name} exited ({gateway.proc.returncode}): "
                        f"{_tail(gateway.log_path)}"
                    )
            waiting = [r for r, lsn in self.listeners.items() if lsn.commands() == 0]
            if not waiting:
                return
            time.sleep(0.1)
        raise RuntimeError(
            f"no command reached {', '.join(waiting)} within {self.options.start_timeout_s} s"
        )

    # -- measuring

    def _pids(self) -> dict[str, int]:
        pids = {f"gateway:{n}": g.proc.pid for n, g in self.gateways.items()}
        pids |= {f"receiver:{r}": lsn.proc.pid for r, lsn in self.listeners.items()}
        assert self.router.proc is not None
        pids["router"] = self.router.proc.pid
        pids["bench"] = os.getpid()
        return pids

    def _scrape(self) -> dict[str, _Scrape]:
        """Each gateway's frame_to_command buckets, stops and /status now."""
        out = {}
        for name, gateway in self.gateways.items():
            metrics = scrape.get(gateway.http_port, "/metrics") or ""
            status = scrape.get(gateway.http_port, "/status")
            out[name] = _Scrape(
                time.monotonic(),
                scrape.stage_buckets(metrics, scrape.FRAME_TO_COMMAND),
                _stops(metrics),
                {} if status is None else _json(status),
            )
        return out

    def measure(self) -> dict[str, Any]:
        """Measure `options.seconds`; the report (docs/site.md, "Scale")."""
        pids = self._pids()
        before = self._scrape()
        cpu0 = {name: cpu_seconds(pid) for name, pid in pids.items()}
        busy0, load0 = machine_busy_seconds(), os.getloadavg()
        self.traffic.reset()
        for listener in self.listeners.values():
            listener.reset()
        t0 = time.monotonic()
        time.sleep(self.options.seconds)
        wall = time.monotonic() - t0
        cpu1 = {name: cpu_seconds(pid) for name, pid in pids.items()}
        busy = machine_busy_seconds() - busy0
        after = self._scrape()
        robots = {
            rid: {
                "seen_by": [self.layout.owner(c) for c in self.layout.seen_by(rid)],
                **listener.snapshot(),
                "traffic": self.traffic.per_robot(rid, wall),
            }
            for rid, listener in self.listeners.items()
        }
        cpu = {name: _pct(cpu0[name], cpu1[name], wall) for name in pids}
        gateways = {
            name: _gateway_report(before[name], after[name], cpu[f"gateway:{name}"])
            for name in self.gateways
        }
        gateways_ = {n: {"cameras": self.layout.cameras_of(n)} | g for n, g in gateways.items()}
        ours = round(sum(v for v in cpu.values() if v is not None), 1)
        msgs = [r["traffic"]["msgs_per_s"] for r in robots.values()]
        size = [r["traffic"]["bytes_per_s"] for r in robots.values()]
        return {
            "gateways": self.options.gateways,
            "cameras": self.options.cameras,
            "robots": self.options.robots,
            "fps_target": self.options.fps,
            "seed": self.options.seed,
            "seconds": round(wall, 2),
            "zenoh": "every process a client of one router on 127.0.0.1",
            "per_gateway": gateways_,
            "per_robot": robots,
            "lease_handovers": sum(int(r["handovers"]) for r in robots.values()),
            "traffic": {
                "msgs_per_s": round(sum(msgs), 1),
                "bytes_per_s": round(sum(size), 1),
                "per_robot_msgs_per_s_mean": round(sum(msgs) / len(msgs), 1),
                "per_robot_bytes_per_s_mean": round(sum(size) / len(size), 1),
            },
            "cpu_pct_of_one_core": cpu | {"total": ours},
            "machine": {
                "cpu_count": os.cpu_count(),
                "busy_pct_of_one_core": round(100.0 * busy / wall, 1),
                "others_pct_of_one_core": round(100.0 * busy / wall - ours, 1),
                "load_average": {"start": [round(x, 2) for x in load0], "end": _load()},
            },
        }


@dataclass(frozen=True)
class _Scrape:
    """What one gateway's /metrics and /status said at one moment."""

    t: float
    """when /status was read (monotonic s): its counters are per second of this clock"""
    buckets: dict[float, float]
    """frame_to_command's cumulative buckets"""
    stops: Counter[str]
    """stops started, by reason, over all its robots"""
    status: dict[str, Any]


def _stops(metrics: str) -> Counter[str]:
    """`nerfoot_edge_stops_total` summed over robots, by reason (prometheus_client's own
    parser reads the exposition format)."""
    from prometheus_client.parser import text_string_to_metric_families  # noqa: PLC0415

    stops: Counter[str] = Counter()
    for family in text_string_to_metric_families(metrics):
        if family.name == "nerfoot_edge_stops":
            for sample in family.samples:
                if sample.name.endswith("_total"):
                    stops[sample.labels["reason"]] += int(sample.value)
    return stops


def _gateway_report(before: _Scrape, after: _Scrape, cpu_pct: float | None) -> dict[str, Any]:
    """One gateway's figures over the window: frame-to-command p50/p99 from its histogram's
    growth (interpolated within buckets, as Prometheus does; above the top bucket, 100 ms,
    the quantile is that bound, and `over_top_bucket_pct` says how many lay above it),
    stops started by reason, fps and drops per camera from its /status counters, its lease
    roles at the end."""
    buckets = {le: n - before.buckets.get(le, 0.0) for le, n in after.buckets.items()}
    p50, p99 = scrape.quantile(buckets, 0.5), scrape.quantile(buckets, 0.99)
    over = scrape.over_top_pct(buckets)
    cams0, cams1 = before.status.get("cameras", {}), after.status.get("cameras", {})
    seconds = after.t - before.t
    fps, drops = {}, 0
    for cam, c in cams1.items():
        frames = c.get("frames", 0) - cams0.get(cam, {}).get("frames", 0)
        fps[cam] = round(frames / seconds, 2)
        drops += c.get("drops", 0) - cams0.get(cam, {}).get("drops", 0)
    leases = {
        rid: (r.get("lease") or {}).get("state")
        for rid, r in after.status.get("robots", {}).items()
    }
    return {
        "frame_to_command_ms": {
            "p50": None if p50 is None else round(p50 * 1e3, 1),
            "p99": None if p99 is None else round(p99 * 1e3, 1),
            "n": int(buckets.get(float("inf"), 0.0)),
            "over_top_bucket_pct": None if over is None else round(over, 2),
        },
        "stops": dict(sorted((after.stops - before.stops).items())),
        "fps_per_camera": fps,
        "drops": drops,
        "lease_states": leases,
        "cpu_pct_of_one_core": cpu_pct,
    }


def _pct(start: float | None, end: float | None, seconds: float) -> float | None:
    """CPU seconds used between two readings as % of one core (None: the process went)."""
    return None if start is None or end is None else round(100.0 * (end - start) / seconds, 1)


def _json(text: str) -> dict[str, Any]:
    value = json.loads(text)
    return value if isinstance(value, dict) else {}


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def _tail(path: Path, lines: int = 3) -> str:
    """The last lines of a log file, on one line."""
    try:
        return " | ".join(path.read_text(errors="replace").strip().splitlines()[-lines:])
    except OSError:
        return "(no log)"
