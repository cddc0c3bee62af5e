"""Closed-loop harness: a daemon, real zenoh links on 127.0.0.1, robot-side Receivers."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drivers import Receiver, Setpoint, load_key
from edge_runtime.config import CameraConfig, EdgeConfig, FloorConfig
from edge_runtime.synthetic.world import SyntheticWorld


@dataclass
class Robot:
    """What one robot's receiver applied: (monotonic t, setpoint)."""

    setpoints: list[Setpoint] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def since(self, t: float) -> list[Setpoint]:
        with self.lock:
            return [s for s in self.setpoints if s.t >= t]

    def first(self, reasons: set[str], after: float) -> Setpoint | None:
        return next((s for s in self.since(after) if s.reason in reasons), None)

    def driving(self, after: float) -> bool:
        return any(s.reason == "command" and abs(s.v) > 0.01 for s in self.since(after))


@contextmanager
def receiver(
    rid: str, key_file: Path, port: int, world: SyntheticWorld | None = None, timeout_s: float = 0.4
) -> Iterator[Robot]:
    """The robot side of robot `rid` on zenoh, listening on 127.0.0.1:`port`."""
    robot = Robot()

    def apply(sp: Setpoint) -> None:
        with robot.lock:
            robot.setpoints.append(sp)
        if world is not None:
            world.apply(rid, sp.v, sp.w)

    rx = Receiver(
        "zenoh",
        rid,
        load_key(key_file),
        options={"listen": [f"tcp/127.0.0.1:{port}"]},
        timeout_s=timeout_s,
        output=apply,
    )
    with rx:
        yield robot


def link_options(port: int) -> dict[str, Any]:
    """The gateway's zenoh options to reach a receiver on `port`."""
    return {"connect": [f"tcp/127.0.0.1:{port}"], "listen": []}


def wait(pred: Any, timeout: float = 10.0, what: str = "condition") -> Any:
    """Poll `pred` until truthy (real time: these are end-to-end tests)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = pred()
        if value:
            return value
        time.sleep(0.005)
    raise AssertionError(f"timed out waiting for {what}")


def config(raw: dict[str, Any]) -> EdgeConfig:
    """Validate a config dict (paths already absolute)."""
    return EdgeConfig.model_validate(raw)


def _toml(value: Any) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f'"{k}" = {_toml(v)}' for k, v in value.items()) + "}"
    return repr(value)


def write_toml(path: Path, cfg: dict[str, Any]) -> Path:
    """A TOML file of `cfg` (one table per top-level section)."""
    lines = [f"{k} = {_toml(v)}" for k, v in cfg.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


@dataclass
class EdgeProcess:
    """`nerfoot edge run` as a child process; `stderr` holds its log once it has ended."""

    proc: subprocess.Popen[str]
    stderr: str = ""


@contextmanager
def edge_process(config: Path, env: Mapping[str, str] | None = None) -> Iterator[EdgeProcess]:
    """Run `nerfoot edge run --config config` for the duration (killed if still running)."""
    cmd = [sys.executable, "-m", "nerfoot.cli", "edge", "run", "--config", str(config)]
    proc = subprocess.Popen(
        cmd, stderr=subprocess.PIPE, text=True, env=None if env is None else {**os.environ, **env}
    )
    running = EdgeProcess(proc)
    try:
        yield running
    finally:
        if proc.poll() is None:
            proc.kill()
        _, running.stderr = proc.communicate()


def http_text(port: int, path: str) -> str:
    """GET a page of a daemon's HTTP server on 127.0.0.1."""
    with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=5) as r:
        text: str = r.read().decode()
        return text


def http_json(port: int, path: str = "/status") -> Any:
    """GET a JSON page of a daemon's HTTP server on 127.0.0.1."""
    return json.loads(http_text(port, path))


def camera_config(source: str, **kw: Any) -> CameraConfig:
    """A camera on `source` watching robot r1 on a token floor (the reader tests need no
    floor), with `kw` overriding any field."""
    return CameraConfig(
        source=source,
        calibration="cam0",
        floor=FloorConfig(polygons=[[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]]),
        robots=["r1"],
        **kw,
    )
