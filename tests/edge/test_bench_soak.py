"""`nerfoot bench edge` and `nerfoot soak` run the closed loop and report in JSON."""

from __future__ import annotations

import json

import pytest

from nerfoot.cli import main

pytestmark = [pytest.mark.gateway, pytest.mark.slow]


def test_bench_edge_json(capsys: pytest.CaptureFixture[str]) -> None:
    fast = ["--seconds", "1", "--warmup", "0.3", "--json"]
    assert main(["bench", "edge", "--cameras", "1", "--fps", "15", *fast]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["streams"] == "simulated"
    assert main(["bench", "edge", "--cameras", "1", "--recorded", *fast]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["frames"] >= 10
    f2c = report["stages"]["frame_to_command"]
    assert f2c["n"] >= 10 and 0 < f2c["p50_ms"] <= f2c["p99_ms"]
    assert {"cpu_pct_of_one_core", "rss_mb", "drop_pct", "fps_per_camera"} <= set(report)
    assert report["stages"]["decode"]["n"] >= 10 and report["codec"] == "mjpeg"


def test_bench_edge_decodes_h264_at_the_resolution_asked(
    capsys: pytest.CaptureFixture[str],
) -> None:
    fast = ["--seconds", "1", "--warmup", "0.3", "--json", "--cameras", "1", "--recorded"]
    assert main(["bench", "edge", *fast, "--resolution", "480x270", "--codec", "h264"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["resolution"] == [480, 270] and report["codec"] == "h264"
    assert report["stages"]["decode"]["n"] >= 10 and report["frames"] >= 10
    assert report["stages"]["frame_to_command"]["n"] >= 10  # the robot is found and driven
    assert main(["bench", "edge", "--resolution", "1280x720", "--json"]) == 2  # not recorded


def test_soak_with_faults(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["soak", "--cameras", "1", "--seconds", "3.5", "--faults", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] and report["faults_injected"] == 1
    assert report["watchdog_stops"] == 0
    assert report["stops"]["r0"]["lost_track"] >= 1  # the first fault hides the robot
