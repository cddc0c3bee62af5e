"""The fleet view (issue 28, part 3): what `fleet_view` makes of tokens and status answers,
a bus answering a look over zenoh on 127.0.0.1, and `nerfoot fleet status` as a process
against two `nerfoot edge run` processes and their robots behind a zenoh router."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

import pytest
import zenoh

from drivers import Receiver, load_key
from edge_runtime.fleet import Gathered, fleet_view, gather
from edge_runtime.synthetic.scene import SyntheticScene
from nerfoot.cli.cmd_fleet import tables
from nerfoot.geometry import Pose2D
from nerfoot.net import free_port
from tests.edge.harness import Robot, edge_process, wait, write_toml
from tests.edge.test_bus import ROBOT, STATUS, Rig

pytestmark = pytest.mark.gateway


def _robot(**over: Any) -> dict[str, Any]:
    """A daemon's robot status with the keys the view reads (`over` replaces any)."""
    robot: dict[str, Any] = {
        "robot": "r1",
        "camera": "cam0",
        "pose": {"x": 1.25, "y": -0.5, "yaw": 0.1},
        "stopped": None,
        "estop": False,
        "robot_state": "moving",
        "unacked_ms": 12.0,
        "link_connected": True,
        "camera_fps": 15.0,
        "frame_to_command_ms": {"p50": 9.5, "p99": 20.0, "n": 256},
        "recent_stops": [{"reason": "no_goal", "age_s": 3.0}],
    }
    return robot | over


def _answer(gateway: str, robots: dict[str, Any], **over: Any) -> tuple[str, bytes]:
    status: dict[str, Any] = {
        "gateway": gateway,
        "ready": True,
        "uptime_s": 60.0,
        "bundle": {"ok": True, "error": None, "sha256": "ab" * 32},
        "cameras": {"cam0": {"connected": True, "fps": 15.0, "frames": 900, "drops": 2}},
        "robots": robots,
    }
    return f"nerfoot/gateway/{gateway}/status", json.dumps(status | over).encode()


def test_the_view_joins_tokens_and_answers_and_reads_leases() -> None:
    lease = {"holder": "0a0b0c0d", "state": "held", "held": True}
    standby = {"holder": "0a0b0c0d", "state": "standby", "held": False}
    gathered = Gathered(
        tokens=[
            "nerfoot/gateway/gw1",
            "nerfoot/gateway/gw2",
            "nerfoot/gateway/gw3",  # alive, but its loop did not answer
            "nerfoot/r1/gateway/zid1",
            "nerfoot/r1/gateway/zid2",
            "nerfoot/r9/gateway/zid9",  # a link whose gateway did not answer
            "nerfoot/other/thing/here/too",
        ],
        answers=[
            _answer("gw1", {"r1": _robot(lease=lease, gateway="gw1")}),
            _answer("gw2", {"r1": _robot(lease=standby, stopped="lost_track", camera="cam2")}),
        ],
    )
    view = fleet_view(gathered)
    assert [(g.gateway, g.state) for g in view.gateways] == [
        ("gw1", "ready"),
        ("gw2", "ready"),
        ("gw3", "no_answer"),
    ]
    assert [(c.gateway, c.camera, c.state) for c in view.cameras] == [
        ("gw1", "cam0", "streaming"),
        ("gw2", "cam0", "streaming"),
    ]
    r1, r9 = view.robots
    assert (r1.robot, r1.lease_holder, r1.lease_session, r1.links) == (
        "r1",
        "gw1",
        "0a0b0c0d",
        ["zid1", "zid2"],
    )
    assert [(v.gateway, v.state, v.stopped) for v in r1.views] == [
        ("gw1", "driving", None),
        ("gw2", "stopped", "lost_track"),
    ]
    held = r1.views[0]
    assert held.last_stop is not None and held.last_stop.reason == "no_goal"
    assert held.frame_to_command_ms is not None and held.frame_to_command_ms.p50 == 9.5
    assert held.pose is not None and (held.pose.x, held.pose.y) == (1.25, -0.5)
    assert (r9.views, r9.links, r9.lease_holder) == ([], ["zid9"], None)
    assert view.errors == []
    json.dumps(view.model_dump(mode="json"))  # what --json prints


def test_older_daemons_bad_answers_duplicates_and_two_holders_are_shown_not_raised() -> None:
    old = {"robot": "r1", "stopped": "no_goal", "estop": True}  # no lease, no latency
    held = _robot(lease={"holder": "01", "held": True, "state": "held"})
    gathered = Gathered(
        answers=[
            _answer("gw1", {"r1": old}, ready=False),
            _answer("gw1", {}),  # a second daemon with the same zenoh.gateway_id
            ("nerfoot/gateway/gw2/status", b"not json"),
            ("nerfoot/gateway/gw3/status", b'{"robots": 3}'),
            _answer("gw4", {"r2": held}, bundle={"ok": False, "error": "tampered"}),
            _answer("gw5", {"r2": held}, cameras={"c": {"connected": False}}),
        ]
    )
    view = fleet_view(gathered)
    assert [(g.gateway, g.state) for g in view.gateways] == [
        ("gw1", "loading"),
        ("gw4", "bundle_refused"),
        ("gw5", "degraded"),
    ]
    r1, r2 = view.robots
    (v,) = r1.views
    assert (v.state, v.lease, v.frame_to_command_ms, v.last_stop) == ("estop", None, None, None)
    assert r2.lease_holder == "gw4, gw5"
    assert len(view.errors) == 4, view.errors
    assert any("more than one daemon" in e for e in view.errors)
    assert any("2 gateways say they hold the lease" in e for e in view.errors)
    text = _rendered(view)
    assert "no_answer" not in text and "estop" in text and "gw4, gw5" in text
    assert "1.25, -0.50, 0.10" in text  # r2's pose, as gw4 and gw5 see it


def _rendered(view: Any) -> str:
    """The tables as a person sees them."""
    import io

    from rich.console import Console

    console = Console(width=200, record=True, file=io.StringIO())
    for table in tables(view):
        console.print(table)
    return console.export_text()


def test_a_bus_answers_a_look_over_zenoh(tmp_path: Path) -> None:
    rig = Rig(tmp_path)
    try:
        rig.open_bus()
        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("connect/endpoints", json.dumps([rig.endpoint]))
        with zenoh.open(conf) as session:
            gathered = wait_for_answers(session, 1)
        view = fleet_view(gathered)
        assert [(g.gateway, g.state) for g in view.gateways] == [("gateway", "loading")]
        assert [r.robot for r in view.robots] == [ROBOT] == list(STATUS["robots"])
        assert "nerfoot/gateway/gateway" in view.tokens
        assert gathered.waited_s < 1.0  # the look ends once the answers are in, not at 5 s
    finally:
        rig.close()


def wait_for_answers(session: Any, count: int, seconds: float = 5.0) -> Gathered:
    """Look until `count` gateways answered (a session just opened may not have met its
    peers yet); the last look."""
    gathered = Gathered()

    def answered() -> bool:
        nonlocal gathered
        gathered = gather(session, seconds)
        return len(gathered.answers) >= count

    wait(answered, timeout=20, what=f"{count} status answers")
    return gathered


@contextmanager
def _router(endpoint: str) -> Iterator[None]:
    """A zenoh router on `endpoint`, in this process: every other party is its client."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    with zenoh.open(conf):
        yield


@contextmanager
def _client_receiver(rid: str, key_file: Path, router: str) -> Iterator[Robot]:
    """Robot `rid`'s receiver, a client of the router."""
    robot = Robot()

    def apply(sp: Any) -> None:
        with robot.lock:
            robot.setpoints.append(sp)

    options = {"mode": "client", "connect": [router]}
    with Receiver("zenoh", rid, load_key(key_file), options=options, output=apply):
        yield robot


def _fleet(router: str, *args: str) -> subprocess.CompletedProcess[str]:
    """`nerfoot fleet status` as a process, a client of the router."""
    cmd = [sys.executable, "-m", "nerfoot.cli", "-q", "fleet", "status", "--mode", "client"]
    cmd += ["--connect", router, *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)


@pytest.mark.slow
@pytest.mark.process
def test_fleet_status_lists_two_gateway_processes_and_their_robots(
    tmp_path: Path,
    scene: SyntheticScene,
    key_file: Path,
    make_config: Callable[..., dict[str, Any]],
) -> None:
    import signal

    video = tmp_path / "hall.avi"
    scene.write_video(str(video), [Pose2D(0.8 + 0.01 * i, 0.0, 0.0) for i in range(30)], fps=15)
    router = f"tcp/127.0.0.1:{free_port()}"
    client = {"mode": "client", "connect": [router]}
    configs = {}
    for gw, rid in (("gw1", "r1"), ("gw2", "r2")):
        raw = make_config(str(video), http__port=free_port())
        raw["cameras"]["cam0"]["loop"] = True
        raw["cameras"]["cam0"]["robots"] = [rid]
        raw["robots"] = {rid: raw["robots"]["r1"] | {"options": client}}
        raw["robots"][rid]["goals"] = [{"camera": "cam0", "waypoints": [[2.5, 0.0]]}]
        raw["zenoh"] = client | {"gateway_id": gw}
        raw["state_dir"] = str(tmp_path / gw)
        configs[gw] = write_toml(tmp_path / f"{gw}.toml", raw)
    with ExitStack() as stack:
        stack.enter_context(_router(router))
        robots = {
            rid: stack.enter_context(_client_receiver(rid, key_file, router))
            for rid in ("r1", "r2")
        }
        edges = {gw: stack.enter_context(edge_process(cfg)) for gw, cfg in configs.items()}
        for rid, robot in robots.items():
            wait(lambda robot=robot: robot.driving(0.0), timeout=30, what=f"{rid} driving")

        done = _fleet(router, "--json", "--seconds", "5")
        assert done.returncode == 0, done.stderr
        view = json.loads(done.stdout)
        assert [(g["gateway"], g["state"]) for g in view["gateways"]] == [
            ("gw1", "ready"),
            ("gw2", "ready"),
        ]
        assert [(c["gateway"], c["state"]) for c in view["cameras"]] == [
            ("gw1", "streaming"),
            ("gw2", "streaming"),
        ]
        assert view["waited_s"] < 5.0  # every answer was in before the bound
        for row, (rid, gw) in zip(view["robots"], (("r1", "gw1"), ("r2", "gw2")), strict=True):
            (v,) = row["views"]
            assert (row["robot"], v["gateway"], v["camera"]) == (rid, gw, "cam0")
            assert v["state"] in {"driving", "stopped"} and v["link_connected"]
            assert len(row["links"]) == 1  # the gateway's link token, through the router
            assert v["fps"] > 0 and 0 < v["frame_to_command_ms"]["p50"] < 1000
            assert v["pose"] is not None and v["pose"]["x"] > 0  # tracked, in front of cam0
            assert v["last_stop"] is not None  # not_ready, tentative_track... at the start

        table = _fleet(router)
        assert table.returncode == 0, table.stderr
        assert all(word in table.stdout for word in ("gw1", "gw2", "r1", "r2", "streaming"))

        # a gateway whose process is frozen: its token lives on (until zenoh's lease), its
        # loop answers nothing, and the look ends at its bound
        edges["gw2"].proc.send_signal(signal.SIGSTOP)
        try:
            frozen = _fleet(router, "--json", "--seconds", "1")
        finally:
            edges["gw2"].proc.send_signal(signal.SIGCONT)
        view = json.loads(frozen.stdout)
        assert [(g["gateway"], g["state"]) for g in view["gateways"]] == [
            ("gw1", "ready"),
            ("gw2", "no_answer"),
        ]
        assert view["waited_s"] >= 1.0
