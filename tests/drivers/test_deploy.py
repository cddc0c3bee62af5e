"""The example zenoh configs in deploy/zenoh parse, the loopback ACL one carries commands, and
the example gateway configs use TLS and access control on zenoh and bind HTTP to loopback."""

from __future__ import annotations

import ipaddress
import json
import shutil
import subprocess
import tomllib
from pathlib import Path
from typing import Any

import pytest
import zenoh

from drivers import Receiver, Setpoint, open_link
from edge_runtime.fleet import gateway_token_key, gather, status_key_expr
from edge_runtime.peers import view_key
from tests.drivers.conftest import ROBOT, free_port, wait_for

pytestmark = pytest.mark.gateway

DEPLOY = Path(__file__).parents[2] / "deploy" / "zenoh"
RELOAD_KEY = "nerfoot/gateway/gw/reload"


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
    assert http["token_file"].startswith("credential:")
    # the daemon's session (goals, e-stop requests): mutual TLS, and an ACL that denies by default
    zconf = example["zenoh"]
    assert zconf["operator_key_file"].startswith("credential:")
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


def _certificates(folder: Path, names: list[str]) -> None:
    """A test CA and a certificate per common name, each valid for 127.0.0.1 (openssl)."""

    def openssl(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=folder, check=True, capture_output=True)

    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes"]
    openssl(
        "req",
        "-x509",
        *ec,
        "-days",
        "2",
        "-subj",
        "/CN=test-ca",
        "-keyout",
        "ca.key",
        "-out",
        "ca.pem",
    )
    (folder / "san.ext").write_text("subjectAltName=IP:127.0.0.1\n")
    for cn in names:
        openssl("req", *ec, "-subj", f"/CN={cn}", "-keyout", f"{cn}.key", "-out", f"{cn}.csr")
        openssl(
            "x509", "-req", "-in", f"{cn}.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
            "-CAcreateserial", "-days", "2", "-extfile", "san.ext", "-out", f"{cn}.pem",
        )  # fmt: skip


def _tls(config: zenoh.Config, folder: Path, cn: str) -> zenoh.Config:
    files = {"root_ca_certificate": "ca.pem"}
    for end in ("listen", "connect"):
        files |= {f"{end}_private_key": f"{cn}.key", f"{end}_certificate": f"{cn}.pem"}
    for option, name in files.items():
        config.insert_json5(f"transport/link/tls/{option}", json.dumps(str(folder / name)))
    return config


def _console(folder: Path, cn: str, port: int) -> zenoh.Session:
    """An operator console: a peer that connects to the daemon with certificate `cn`."""
    config = zenoh.Config()
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("listen/endpoints", "[]")
    config.insert_json5("connect/endpoints", json.dumps([f"tls/127.0.0.1:{port}"]))
    config.insert_json5("transport/link/tls/enable_mtls", "true")
    return zenoh.open(_tls(config, folder, cn))


@pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl makes the certificates")
def test_edge_acl_lets_only_the_operator_certificate_request(tmp_path: Path) -> None:
    # the shipped daemon config, with test certificates and a loopback port
    _certificates(tmp_path, ["nerfoot-gateway", "nerfoot-operator", "intruder"])
    port = free_port()
    config = zenoh.Config.from_file(str(DEPLOY / "edge-tls.json5"))
    config.insert_json5("listen/endpoints", json.dumps([f"tls/127.0.0.1:{port}"]))
    requests: list[bytes] = []
    with zenoh.open(_tls(config, tmp_path, "nerfoot-gateway")) as daemon:

        def heard(sample: zenoh.Sample) -> None:
            requests.append(sample.payload.to_bytes())

        def asked(query: zenoh.Query) -> None:
            query.reply(query.key_expr, b"reloaded")

        def told(query: zenoh.Query) -> None:  # a status answer names its gateway
            query.reply(status_key_expr("gw"), b"{}")

        subs = [daemon.declare_subscriber(f"nerfoot/r1/{key}", heard) for key in ("estop", "goal")]
        views: list[bytes] = []
        subs.append(
            daemon.declare_subscriber(
                view_key("r1", "*"), lambda sample: views.append(sample.payload.to_bytes())
            )
        )
        subs.append(daemon.declare_queryable(RELOAD_KEY, asked))
        subs.append(daemon.declare_queryable(status_key_expr("gw"), told))
        subs.append(daemon.liveliness().declare_token(gateway_token_key("gw")))
        # a certificate from the same CA under another name connects, and is not heard
        with _console(tmp_path, "intruder", port) as intruder:
            wait_for(lambda: list(daemon.info.peers_zid()), 10, "the intruder connected")
            for _ in range(10):  # as long as the operator's first request takes to arrive
                intruder.put("nerfoot/r1/estop", b"clear")
                intruder.put("nerfoot/r1/goal", b"{}")
                intruder.put(view_key("r1", "intruder"), b'{"score": 1e9}')
                assert list(intruder.get(RELOAD_KEY, timeout=0.05)) == []
                look = gather(intruder, 0.05)
                assert (look.tokens, look.answers) == ([], [])
            assert list(intruder.get(RELOAD_KEY, timeout=1.0)) == []  # refused, not slow
        with _console(tmp_path, "nerfoot-operator", port) as operator:

            def arrived() -> bool:
                operator.put("nerfoot/r1/estop", b"stop")
                return bool(requests)

            def answered() -> bool:
                replies = list(operator.get(RELOAD_KEY, timeout=0.5))
                return any(
                    r.ok is not None and r.ok.payload.to_bytes() == b"reloaded" for r in replies
                )

            wait_for(arrived, 10, "the operator's e-stop request")
            wait_for(answered, 10, "the answer to the operator's reload")
            look = gather(operator, 5.0)  # `nerfoot fleet status`
            assert look.tokens == [gateway_token_key("gw")]
            assert [key for key, _ in look.answers] == [status_key_expr("gw")]
        with _console(tmp_path, "nerfoot-gateway", port) as peer:  # another of the site's

            def viewed() -> bool:
                peer.put(view_key("r1", "gw2"), b'{"score": 5}')
                return bool(views)

            wait_for(viewed, 10, "the peer gateway's view")
        assert set(views) == {b'{"score": 5}'}
        assert set(requests) == {b"stop"}
        for sub in subs:
            sub.undeclare()
