"""The soak's child processes: the zenoh router, the world and the gateway.

Each logs to a file of its own (for the traceback count of the report). The gateway runs
under a supervisor that starts it again `restart_s` after it dies, as systemd's
`Restart=` does with the unit's `RestartSec` (deploy/nerfoot-edge.service), and optionally
under libfaketime, so that its wall clock alone can be stepped.
"""

from __future__ import annotations

import json
import logging
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

log = logging.getLogger(__name__)

UNIT_FILE = Path(__file__).resolve().parents[3] / "deploy" / "nerfoot-edge.service"
FAKETIME_LIBS = (
    Path("/usr/lib/x86_64-linux-gnu/faketime/libfaketime.so.1"),
    Path("/usr/lib/aarch64-linux-gnu/faketime/libfaketime.so.1"),
    Path("/usr/lib/faketime/libfaketime.so.1"),
)
"""Where Debian's `faketime` package puts the preload library."""


def restart_sec(unit: Path = UNIT_FILE) -> float:
    """The unit's `RestartSec=` (seconds; systemd's default 0.1 where absent)."""
    match = re.search(r"^RestartSec=(\d+(?:\.\d+)?)\s*$", unit.read_text(), re.MULTILINE)
    return float(match.group(1)) if match else 0.1


def faketime_library() -> Path | None:
    """libfaketime's path, or None where the package is not installed."""
    return next((p for p in FAKETIME_LIBS if p.exists()), None)


def rss_kib(pid: int) -> int | None:
    """A process's resident set size (`VmRSS` of /proc/PID/status), KiB; None if gone."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    match = re.search(r"^VmRSS:\s+(\d+) kB", text, re.MULTILINE)
    return int(match.group(1)) if match else None


def tracebacks(path: Path) -> int:
    """How many Python tracebacks a log file holds."""
    try:
        return path.read_text(errors="replace").count("Traceback (most recent call last)")
    except OSError:
        return 0


def copy_logs(folder: Path, into: Path | None) -> None:
    """Copy the processes' logs (`*.log` of `folder`) into `into` (nothing where None)."""
    if into is None:
        return
    into.mkdir(parents=True, exist_ok=True)
    for path in folder.glob("*.log"):
        shutil.copyfile(path, into / path.name)


def _python(module: str, *args: str) -> list[str]:
    return [sys.executable, "-m", module, *args]


_WORLD_ENV = {"MALLOC_ARENA_MAX": "2"}
"""The world renders a picture per frame in whichever stream thread asks, and every gateway
restart opens a new stream connection, so a new thread: glibc gives threads malloc arenas
of their own (up to 8 per core), and each new one holds freed pictures. Two arenas bound
that (the world's RSS grew 17.8 % in a 30 min soak with glibc's default)."""


def _env(extra: dict[str, str] | None = None) -> dict[str, str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.update(extra or {})
    return env


class Router:
    """The zenoh router process on `endpoint`; `kill` and `start` again cut the links."""

    def __init__(self, endpoint: str, log_path: Path) -> None:
        self.endpoint = endpoint
        self.log_path = log_path
        self.proc: subprocess.Popen[str] | None = None

    def start(self) -> None:
        """Start it and wait until it listens."""
        with self.log_path.open("a") as err:
            self.proc = subprocess.Popen(
                _python("nerfoot.site.soak.router", self.endpoint),
                stdout=subprocess.PIPE,
                stderr=err,
                text=True,
                env=_env(),
            )
        assert self.proc.stdout is not None
        if self.proc.stdout.readline().strip() != "ready":
            raise RuntimeError(f"the zenoh router did not start (see {self.log_path})")

    def kill(self) -> None:
        """SIGKILL it (every link cut at once)."""
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait(10)
            self.proc = None

    def stop(self) -> None:
        """End it with SIGTERM."""
        if self.proc is not None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
            self.proc = None


class World:
    """The world process: JSON-line commands in, setpoints and replies out."""

    def __init__(
        self, spec_path: Path, log_path: Path, on_setpoint: Callable[[list[Any]], None]
    ) -> None:
        self.log_path = log_path
        self._on_setpoint = on_setpoint
        self._replies: queue.Queue[dict[str, Any]] = queue.Queue()
        with log_path.open("a") as err:
            self.proc = subprocess.Popen(
                _python("nerfoot.site.soak.world", str(spec_path)),
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=err,
                text=True,
                env=_env(_WORLD_ENV),
            )
        self._reader = threading.Thread(target=self._read, name="soak-world-out", daemon=True)
        self._reader.start()
        self.ready = self._replies.get(timeout=120)
        if "ready" not in self.ready:
            tail = log_path.read_text(errors="replace").strip().splitlines()[-1:]
            raise RuntimeError(f"the world process did not start: {' '.join(tail)}")

    def _read(self) -> None:
        out: IO[str] | None = self.proc.stdout
        assert out is not None
        for line in out:
            message = json.loads(line)
            if "sp" in message:
                self._on_setpoint(message["sp"])
            else:
                self._replies.put(message.get("reply", message))
        self._replies.put({"error": "the world process ended"})

    def ask(self, **command: Any) -> dict[str, Any]:
        """Send one command and wait for its reply (RuntimeError for an error reply)."""
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps(command) + "\n")
        self.proc.stdin.flush()
        reply = self._replies.get(timeout=30)
        if "error" in reply:
            raise RuntimeError(f"world: {reply['error']}")
        return reply

    def stop(self) -> None:
        """Close its stdin (it stops everything and exits)."""
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        try:
            self.proc.wait(20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(10)


class Gateway:
    """`nerfoot edge run --config CONFIG`, restarted `restart_s` after it dies (systemd's
    Restart=always); its wall clock under libfaketime when `clock_file` is given."""

    def __init__(
        self, config: Path, log_path: Path, restart_s: float, clock_file: Path | None
    ) -> None:
        self.config = config
        self.log_path = log_path
        self.restart_s = restart_s
        self.clock_file = clock_file
        self.starts: list[float] = []
        """monotonic time of each start (one per incarnation)"""
        self.proc: subprocess.Popen[bytes] | None = None
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._supervise, name="soak-gateway", daemon=True)

    def _env(self) -> dict[str, str]:
        library = faketime_library()
        if self.clock_file is None or library is None:
            return _env()
        return _env(
            {
                "LD_PRELOAD": str(library),
                "FAKETIME_TIMESTAMP_FILE": str(self.clock_file),
                "FAKETIME_NO_CACHE": "1",
                "FAKETIME_DONT_FAKE_MONOTONIC": "1",
            }
        )

    def _spawn(self) -> None:
        with self._lock, self.log_path.open("a") as out:
            self.proc = subprocess.Popen(
                _python("nerfoot.cli", "edge", "run", "--config", str(self.config)),
                stdout=out,
                stderr=subprocess.STDOUT,
                env=self._env(),
            )
            self.starts.append(time.monotonic())

    def start(self) -> None:
        """Start it and its supervisor."""
        self._spawn()
        self._thread.start()

    def _supervise(self) -> None:
        while not self._stopping.is_set():
            proc = self.proc
            if proc is not None and proc.poll() is not None and not self._stopping.is_set():
                log.info("gateway exited (%s); restart in %.1f s", proc.returncode, self.restart_s)
                if self._stopping.wait(self.restart_s):
                    return
                self._spawn()
            self._stopping.wait(0.05)

    @property
    def pid(self) -> int | None:
        """The running incarnation's pid."""
        proc = self.proc
        return proc.pid if proc is not None and proc.poll() is None else None

    def kill(self) -> None:
        """SIGKILL the running incarnation (the supervisor starts the next)."""
        with self._lock:
            if self.proc is not None and self.proc.poll() is None:
                self.proc.send_signal(signal.SIGKILL)

    def stop(self) -> None:
        """SIGTERM (the daemon stops every robot first) and no more restarts."""
        self._stopping.set()
        if self._thread.is_alive():
            self._thread.join(5)
        proc = self.proc
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(10)
