"""`nerfoot keygen`, `robot send` and `robot listen` as scripts call them."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from drivers import load_key
from drivers.serial.nullmodem import NullModem
from tests.drivers.conftest import ROBOT, Listener, free_port

pytestmark = pytest.mark.gateway


def nerfoot(*args: str, timeout: float = 30) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "nerfoot.cli", "-q", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def test_keygen_writes_a_private_key(tmp_path: Path) -> None:
    out = tmp_path / "r.key"
    done = nerfoot("keygen", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert len(load_key(out)) == 32
    assert out.read_text().strip() not in done.stdout + done.stderr
    again = nerfoot("keygen", "--out", str(out))
    assert again.returncode == 2 and "exists" in again.stderr


def test_bad_key_and_options_are_bad_input(tmp_path: Path, key_file: Path) -> None:
    key_file.chmod(0o644)
    done = nerfoot(
        "robot", "listen", "--transport", "can", "--robot", ROBOT, "--key", str(key_file)
    )
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "chmod 600" in done.stderr
    key_file.chmod(0o600)
    done = nerfoot(
        "robot", "send", "--transport", "serial", "--robot", ROBOT, "--key", str(key_file)
    )
    assert done.returncode == 2 and "--port" in done.stderr
    done = nerfoot(
        "robot", "send", "--transport", "zenoh", "--robot", "a/b", "--key", str(key_file)
    )
    assert done.returncode == 2 and "robot_id" in done.stderr


def test_send_refuses_bad_commands_before_opening_a_link(
    key_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from nerfoot.cli import main

    # serial on a port that does not exist: a link that opened would be exit 1, not 2
    base = ["robot", "send", "--transport", "serial", "--port", "/nonexistent/tty"]
    base += ["--robot", ROBOT, "--key", str(key_file)]
    assert main([*base, "--validity-ms", "5000"]) == 2
    assert "--validity-ms: must be in 1..1000" in capsys.readouterr().err
    assert main([*base, "--v", "nan"]) == 2
    assert "--v/--w: velocity must be finite" in capsys.readouterr().err
    assert main([*base]) == 1
    assert "serial: cannot open /nonexistent/tty" in capsys.readouterr().err


@pytest.mark.slow
def test_send_reaches_listen_over_zenoh(tmp_path: Path, key_file: Path) -> None:
    """Two CLI processes, two zenoh sessions over 127.0.0.1, the documented flags."""
    port = free_port()
    common = ["--transport", "zenoh", "--robot", ROBOT, "--key", str(key_file)]
    rx = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "nerfoot.cli",
            "-q",
            "robot",
            "listen",
            *common,
            "--listen",
            f"tcp/127.0.0.1:{port}",
            "--json",
            "--duration",
            "20",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        done = nerfoot(
            "robot",
            "send",
            *common,
            "--connect",
            f"tcp/127.0.0.1:{port}",
            "--listen",
            "tcp/127.0.0.1:0",
            "--v",
            "0.2",
            "--w",
            "0.1",
            "--rate",
            "20",
            "--duration",
            "0.5",
            "--wait",
            "15",
            "--json",
        )
        assert done.returncode == 0, done.stderr
        assert '"sent": ' in done.stdout
    finally:
        rx.terminate()
        out, err = rx.communicate(timeout=10)
    lines = [json.loads(x) for x in out.splitlines()]
    commands = [x for x in lines if x.get("reason") == "command"]
    assert len(commands) >= 5, err
    assert commands[0]["v"] == pytest.approx(0.2) and commands[0]["w"] == pytest.approx(0.1)
    assert lines[-1]["reason"] == "stop"


def test_bench_transport_reports_latency_and_rate() -> None:
    done = nerfoot(
        "bench",
        "transport",
        "--json",
        "--transports",
        "can",
        "--count",
        "20",
        "--burst-s",
        "0.2",
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    can = json.loads(done.stdout)["transports"]["can"]
    assert can["latency_ms"]["n"] == 20 and can["latency_ms"]["p50"] > 0
    assert can["msgs_per_s"] > 0 and can["rejected"] == 0


def test_keygen_operator_says_where_the_key_belongs(tmp_path: Path) -> None:
    out = tmp_path / "operator.key"
    done = nerfoot("keygen", "--operator", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert len(load_key(out)) == 32
    assert "operator machines and the gateway, never to a robot" in done.stdout


def test_send_estop_and_reset_reach_listen(
    listener: Callable[[list[str]], Listener], key_file: Path, tmp_path: Path
) -> None:
    """One signed e-stop latches the listening robot; one signed reset releases it."""
    with NullModem(tmp_path / "tty") as modem:
        common = ["--transport", "serial", "--robot", ROBOT, "--key", str(key_file)]
        proc = listener([*common, "--port", str(modem.a)])
        for flag, state in (("--estop", "estopped"), ("--reset", "stopped")):
            done = nerfoot("robot", "send", *common, "--port", str(modem.b), flag, "--json")
            assert done.returncode == 0, done.stderr
            summary = json.loads(done.stdout)
            assert summary["acknowledged"] and summary["status"]["state"] == state
        assert [s["reason"] for s in proc.setpoints()] == ["estop", "reset"]
