"""Shared helpers of the drivers tests: keys, free ports, a `nerfoot robot listen` process."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from drivers import generate_key, write_key
from nerfoot.net import free_port

ROBOT = "husky1"
__all__ = ["ROBOT", "Listener", "free_port", "wait_for"]


@pytest.fixture
def key() -> bytes:
    """A fresh random key."""
    return generate_key()


@pytest.fixture
def key_file(tmp_path: Path, key: bytes) -> Path:
    """`key` in a mode-600 file."""
    path = tmp_path / "robot.key"
    write_key(path, key)
    return path


def wait_for(predicate: Callable[[], Any], timeout: float = 10.0, what: str = "condition") -> Any:
    """Poll `predicate` until it is truthy; fail the test after `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.01)
    pytest.fail(f"timed out after {timeout} s waiting for {what}")


class Listener:
    """`nerfoot robot listen --json` in a child process; its JSON lines are collected."""

    def __init__(self, args: list[str]) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "nerfoot.cli", "-q", "robot", "listen", "--json", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=env,
            text=True,
        )
        self.lines: list[dict[str, Any]] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(json.loads(line))

    def setpoints(self) -> list[dict[str, Any]]:
        """The setpoint lines so far."""
        return [x for x in self.lines if "reason" in x]

    def rejections(self) -> list[str]:
        """The rejection reasons so far."""
        return [x["rejected"] for x in self.lines if "rejected" in x]

    def stop(self) -> str:
        """Terminate the process; returns its stderr."""
        self.proc.terminate()
        try:
            _, err = self.proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, err = self.proc.communicate()
        self._reader.join(timeout=2)
        return err


@pytest.fixture
def listener() -> Iterator[Callable[[list[str]], Listener]]:
    """Start `nerfoot robot listen` processes; they are stopped after the test."""
    started: list[Listener] = []

    def start(args: list[str]) -> Listener:
        started.append(Listener(args))
        return started[-1]

    yield start
    for proc in started:
        if proc.proc.poll() is None:
            proc.stop()
