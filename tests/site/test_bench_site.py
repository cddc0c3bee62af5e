"""`nerfoot bench site` (issue 28, part 6): its layout and the receivers' reading of the
lease, alone; then the bench as a process, two gateway processes sharing one robot."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys

import pytest

from nerfoot.cli import main
from nerfoot.errors import InputError
from nerfoot.site.bench.layout import FAR_X, NEAR_X, SiteLayout
from nerfoot.site.bench.receivers import SetpointTally

pytestmark = pytest.mark.gateway


def test_each_robot_is_seen_by_two_gateways_each_in_a_lane_of_its_own() -> None:
    layout = SiteLayout(gateways=3, cameras=6, robots=6, seed=4)
    assert [layout.cameras_of(g) for g in layout.gateway_names] == [
        ["cam0", "cam3"],
        ["cam1", "cam4"],
        ["cam2", "cam5"],
    ]
    for rid in layout.robot_names:
        owners = {layout.owner(c) for c in layout.seen_by(rid)}
        assert len(owners) == 2, rid  # two gateways: the lease decides
    for cam in layout.camera_names:
        sightings = layout.sightings(cam)
        lanes = sorted(s.lane_y for s in sightings)
        assert all(b - a >= 0.6 for a, b in itertools.pairwise(lanes)), cam
    # out of step in its two cameras: near one while far from the other
    first, second = (
        next(s for s in layout.sightings(c) if s.robot == "r0") for c in layout.seen_by("r0")
    )
    assert first.pose(0.0).x == pytest.approx(first.pose(1.0).x)  # no jump at the loop's end
    for f in (0.0, 0.3, 0.8):  # half a lap apart: near one camera, far from the other
        assert first.pose(f).x + second.pose(f).x == pytest.approx(NEAR_X + FAR_X)
    assert layout.sightings("cam1") == SiteLayout(3, 6, 6, seed=4).sightings("cam1")
    assert layout.sightings("cam1") != SiteLayout(3, 6, 6, seed=5).sightings("cam1")
    assert SiteLayout(3, 4, 4).seen_by("r3") == ["cam3", "cam1"]  # cam0 is gw0's too


def test_layouts_that_cannot_work_are_refused_naming_the_option() -> None:
    with pytest.raises(InputError, match="each gateway needs one"):
        SiteLayout(gateways=3, cameras=2, robots=1)
    with pytest.raises(InputError, match="at most 4 fit"):
        SiteLayout(gateways=2, cameras=2, robots=5)
    assert main(["bench", "site", "--gateways", "0"]) == 2


def test_a_change_of_the_commanding_session_is_a_handover_with_its_gap() -> None:
    tally = SetpointTally()
    events = [
        {"t": 1.0, "reason": "command", "session": "aa"},
        {"t": 1.1, "reason": "stop", "session": "bb"},  # anyone may stop: not a handover
        {"t": 1.2, "reason": "command", "session": "aa"},
        {"t": 1.45, "reason": "command", "session": "bb"},
        {"t": 1.5, "rejected": "not_holder"},
    ]
    for event in events:
        tally.add(event)
    assert (tally.handovers, tally.handover_gaps_s) == (1, [pytest.approx(0.25)])
    assert tally.rejected == {"not_holder": 1}
    tally.reset()
    tally.add({"t": 2.0, "reason": "command", "session": "aa"})
    assert (tally.handovers, tally.sessions) == (1, {"aa", "bb"})


@pytest.mark.slow
@pytest.mark.process
def test_two_gateway_processes_share_a_robot_and_report_the_figures() -> None:
    cmd = [sys.executable, "-m", "nerfoot.cli", "-q", "bench", "site", "--gateways", "2"]
    cmd += ["--cameras", "2", "--robots", "1", "--seconds", "5", "--json"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    report = json.loads(done.stdout)
    assert {
        "per_gateway",
        "per_robot",
        "lease_handovers",
        "traffic",
        "cpu_pct_of_one_core",
        "machine",
    } <= set(report)
    assert set(report["per_gateway"]) == {"gw0", "gw1"}
    for gw in report["per_gateway"].values():
        (fps,) = gw["fps_per_camera"].values()
        assert fps > 5.0  # frames flowed (15 fps asked)
        assert gw["cpu_pct_of_one_core"] > 0
    (robot,) = report["per_robot"].values()
    assert robot["seen_by"] == ["gw0", "gw1"]
    assert robot["setpoints"].get("command", 0) > 0  # commands reached the robot
    assert robot["commanding_sessions"] >= 1
    assert {"cmd", "status", "edge/status", "view/gw0", "view/gw1"} <= set(
        robot["traffic"]["by_key"]
    )
    assert report["lease_handovers"] == robot["handovers"] >= 0
    commanded = sum(g["frame_to_command_ms"]["n"] for g in report["per_gateway"].values())
    assert commanded > 0 and any(
        g["frame_to_command_ms"]["p50"] is not None for g in report["per_gateway"].values()
    )
