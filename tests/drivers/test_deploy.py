"""The example zenoh configs in deploy/zenoh parse, the loopback ACL one carries commands, and
the example gateway configs use TLS and access control on zenoh and bind HTTP to loopback."""

from __future__ import annotations

import ipaddress
import json
import tomllib
from pathlib import Path
from typing import Any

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


def _example(name: str) -> dict[str, Any]:
    return tomllib.loads((DEPLOY.parent / name).read_text(encoding="utf-8"))


def _shipped(installed: str) -> Path:
    """The deploy/zenoh file that install.sh puts at `installed` (/etc/nerfoot/zenoh/...)."""
    assert installed.startswith("/etc/nerfoot/zenoh/"), installed
    return DEPLOY / Path(installed).name


def _json(config: zenoh.Config, key: str) -> Any:
    return json.loads(config.get_json(key))


@pytest.mark.parametrize("name", sorted(p.name for p in DEPLOY.parent.glob("*.toml")))
def test_example_gateways_use_tls_acl_and_loopback_http(name: str) -> None:
    example = _example(name)
    http = example["http"]
    assert ipaddress.ip_address(http["host"]).is_loopback
    assert http["token_file"].startswith("/run/credentials/nerfoot-edge.service/")
    # the daemon's session (goals, e-stop requests): mutual TLS, and an ACL that denies by default
    zconf = example["zenoh"]
    assert zconf["operator_key_file"].startswith("/run/credentials/nerfoot-edge.service/")
    daemon = zenoh.Config.from_file(str(_shipped(zconf["config"])))
    assert _json(daemon, "access_control/enabled") is True
    assert _json(daemon, "access_control/default_permission") == "deny"
    assert _json(daemon, "transport/link/tls/enable_mtls") is True
    assert all(e.startswith("tls/") for e in _json(daemon, "listen/endpoints"))
    # each robot link over zenoh: mutual TLS to the robot, whose own config holds the ACL
    for robot in example["robots"].values():
        if robot["transport"] != "zenoh":
            continue
        link = zenoh.Config.from_file(str(_shipped(robot["options"]["config"])))
        assert _json(link, "transport/link/tls/enable_mtls") is True
        assert all(e.startswith("tls/") for e in robot["options"]["connect"])
