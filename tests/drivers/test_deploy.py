"""The example zenoh configs in deploy/zenoh parse, and the loopback ACL one carries commands."""

from __future__ import annotations

from pathlib import Path

import pytest
import zenoh

from drivers import Receiver, Setpoint, open_link
from tests.drivers.conftest import ROBOT, free_port, wait_for

pytestmark = pytest.mark.gateway

DEPLOY = Path(__file__).parents[2] / "deploy" / "zenoh"


@pytest.mark.parametrize("name", sorted(p.name for p in DEPLOY.glob("*.json5")))
def test_example_configs_parse(name: str) -> None:
    zenoh.Config.from_file(str(DEPLOY / name))


def test_loopback_acl_config_carries_commands(key: bytes) -> None:
    port = free_port()
    config = DEPLOY / "loopback-acl.json5"
    applied: list[Setpoint] = []
    rx_opts = {"config": config, "listen": [f"tcp/127.0.0.1:{port}"]}
    with (
        Receiver(
            transport="zenoh", robot_id=ROBOT, key=key, options=rx_opts, output=applied.append
        ),
        open_link(
            "zenoh", ROBOT, key, options={"config": config, "connect": [f"tcp/127.0.0.1:{port}"]}
        ) as link,
    ):
        wait_for(lambda: link.connected and link.status is not None, 10, "link and status")
        link.send_velocity(0.2, 0.0)
        wait_for(lambda: applied, 5, "the command")
        assert applied[0].v == pytest.approx(0.2)
