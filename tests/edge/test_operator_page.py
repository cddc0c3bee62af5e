"""The operator page (issue 28, part 4) in headless Chromium: served by the daemon with no
build step, it shows every camera's live frames and each robot's state, and a click on a
robot's E-STOP stops the simulated robot, without the token the other pages need; with the
operator key typed in, the page signs an e-stop release and a goal clicked on the camera's
view, which the daemon verifies as it verifies them from zenoh, and the robot drives again.

`NERFOOT_OPERATOR_SCREENSHOT=docs/operator-page.png` keeps the page's screenshot."""

from __future__ import annotations

import asyncio
import json
import math
import os
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import zenoh

from drivers import generate_key, write_key
from edge_runtime.config import EdgeConfig
from edge_runtime.daemon import EdgeDaemon
from edge_runtime.daemon_thread import DaemonThread
from edge_runtime.synthetic.world import SyntheticWorld
from nerfoot.geometry import floor_metres_per_pixel, floor_to_image
from nerfoot.net import free_port
from tests.edge.browser import browser_page, chromium
from tests.edge.harness import Robot, receiver, wait

pytestmark = [pytest.mark.gateway, pytest.mark.slow]

SHOT = os.environ.get("NERFOOT_OPERATOR_SCREENSHOT")
GOAL = (2.6, -0.7)
"""the floor point (cam0's floor frame, m) the test clicks as a goal"""
CLICK_PX = 3.0
"""image pixels a click may land from where it was aimed: the view is scaled to the page
(about 1.5 image pixels a CSS pixel here) and the mouse lands on whole CSS pixels"""


@contextmanager
def _peer(endpoint: str) -> Iterator[zenoh.Session]:
    """A zenoh session connected to `endpoint`, as another gateway's would be."""
    conf = zenoh.Config()
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    with zenoh.open(conf) as session:
        yield session


def _post(url: str) -> int:
    request = urllib.request.Request(url, method="POST")
    try:
        with urllib.request.urlopen(request, timeout=5) as answer:
            return int(answer.status)
    except urllib.error.HTTPError as exc:
        return exc.code


CARD = '[data-robot="r1"]'
NOTE = f"document.querySelector('{CARD} .note[role=status]').textContent"


async def _drive_the_page(
    url: str,
    profile: Path,
    robot: Robot,
    key: str,
    *,
    goal_at: tuple[float, float],
    tolerance_m: float,
) -> float:
    """Open the page, check it, press E-STOP, type the key, release, click a goal; when
    the release was clicked."""
    async with browser_page(url, profile) as page:
        await page.call("Page.enable")
        frame = '[data-camera="cam0"]'
        size = await page.wait_for(f"document.querySelector('{frame}')?.dataset.frame")
        assert size == "640x480"  # a live frame decoded in the grid
        await page.wait_for(f"document.querySelector('{CARD}')?.dataset.state")
        text = await page.evaluate(f"document.querySelector('{CARD}').innerText")
        assert "frame→cmd" in text and "p50" in text and "held, holder this gateway" in text
        t_click = time.monotonic()
        await page.click(f"{CARD} button.estop")
        await page.wait_for(f"document.querySelector('{CARD}').dataset.state === 'estop'")
        assert (await page.evaluate(NOTE)).startswith("e-stop latched")
        await asyncio.sleep(0.3)
        first = robot.first({"estop"}, t_click)
        assert first is not None and first.t - t_click < 1.0
        assert {sp.reason for sp in robot.since(first.t)} == {"estop"}  # latched: no motion

        await page.type("#operator-key", key)
        await page.click("#hold-key")
        await page.wait_for(f"!document.querySelector('{CARD} .signed').hidden")
        assert await page.evaluate("document.querySelector('#operator-key').value") == ""
        t_release = time.monotonic()
        await page.click(f"{CARD} button.release")
        await page.wait_for(f"document.querySelector('{CARD}').dataset.state !== 'estop'")
        await page.click(f"{CARD} button.goal")
        await page.click(f"{frame} img", at=goal_at)
        await page.wait_for(f"{NOTE}.startsWith('goal (')")
        goal = f"document.querySelector('{CARD} [data-field=goal]').textContent"
        shown = await page.wait_for(goal + r".match(/^\((.+), (.+)\) on cam0$/)")
        # where the click lands: within a pixel or two of the goal's, rounded to cm as shown
        assert math.dist((float(shown[1]), float(shown[2])), GOAL) < tolerance_m
        if SHOT:  # driving to the clicked goal, a few polls later
            polled = int(await page.evaluate("document.body.dataset.polled"))
            await page.wait_for(f"Number(document.body.dataset.polled) >= {polled + 2}")
            await page.screenshot(Path(SHOT))
        return t_release


@pytest.mark.skipif(chromium() is None, reason="chromium is not installed")
def test_the_page_shows_frames_stops_releases_and_sends_a_goal(
    tmp_path: Path,
    loop_config: Callable[..., EdgeConfig],
    world: SyntheticWorld,
    key_file: Path,
) -> None:
    port, bus = free_port(), f"tcp/127.0.0.1:{free_port()}"
    token, operator = tmp_path / "http.token", tmp_path / "operator.key"
    write_key(token, generate_key())
    write_key(operator, generate_key())
    cfg = loop_config(
        port,
        state_dir=str(tmp_path / "state"),
        http__token_file=str(token),
        zenoh={"enabled": True, "listen": [bus], "operator_key_file": str(operator)},
    )
    spread: list[bytes] = []  # what another gateway of the robot hears
    robot: Robot
    with (
        receiver("r1", key_file, port, world) as robot,
        DaemonThread(EdgeDaemon(cfg, context={"world": world}), http=True) as d,
        _peer(bus) as other,
    ):
        other.declare_subscriber("nerfoot/r1/estop", lambda s: spread.append(s.payload.to_bytes()))
        wait(lambda: robot.driving(0.0), what="the robot driving")
        base = f"http://127.0.0.1:{d.daemon.http_port}"
        assert _post(f"{base}/robots/nobody/estop") == 404  # no token needed to be told
        url = f"{base}/?token={token.read_text().strip()}"  # the cookie, then the page
        calibration = d.daemon.pipelines["cam0"].model.calibration
        u, v = floor_to_image(calibration.camera, calibration.T_cam_floor, [GOAL])[0]
        at = (u / calibration.camera.width, v / calibration.camera.height)
        metres_per_px = floor_metres_per_pixel(calibration.camera, calibration.T_cam_floor, [GOAL])
        tolerance_m = CLICK_PX * float(metres_per_px[0]) + 0.01
        key = operator.read_text().strip()
        t_release = asyncio.run(
            _drive_the_page(
                url, tmp_path / "profile", robot, key, goal_at=at, tolerance_m=tolerance_m
            )
        )
        wait(lambda: spread == [b"stop"], what="the e-stop request spread on zenoh")
        assert robot.first({"reset"}, t_release) is not None  # the signed release: a reset
        assert not d.daemon.latches.latched("r1")
        wait(lambda: robot.driving(t_release), what="the robot driving to the clicked goal")
        goal = d.daemon.status()["robots"]["r1"]["goal"]
        assert goal is not None and math.dist(goal["waypoints"][-1], GOAL) < tolerance_m, goal
        assert d.daemon.bus is not None and d.daemon.bus.rejected["r1"].total() == 0
        assert _post(f"{base}/robots/r1/estop") == 200  # again, without the token
