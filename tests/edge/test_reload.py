"""A bundle swapped without a restart: SIGHUP, or a signed `nerfoot edge reload` over zenoh,
loads the bundle at `bundle.path` beside the running one and swaps it in; a tampered one is
refused while the old one keeps driving (issue 29, item 3). `nerfoot edge run` as a process,
its bundle path a symbolic link that the test points at each new bundle, as a deployment
would."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from drivers import generate_key, write_key
from edge_runtime.synthetic.scene import SyntheticScene
from nerfoot.formats.bundle import Bundle
from nerfoot.formats.signature import sign_bundle, write_signing_key
from nerfoot.geometry import Pose2D
from nerfoot.net import free_port
from tests.edge.harness import (
    edge_process,
    http_json,
    http_text,
    link_options,
    receiver,
    wait,
    write_toml,
)

pytestmark = [pytest.mark.gateway, pytest.mark.slow, pytest.mark.process]


def _point(link: Path, target: Path) -> None:
    """Point the symbolic link `link` at `target` atomically."""
    tmp = link.with_name(link.name + ".new")
    tmp.symlink_to(target)
    tmp.replace(link)


def _variant(src: Path, dst: Path, key: Path | None, note: str, shrink_m: float = 0.0) -> Path:
    """A copy of bundle `src` with a metrics note (another bundle.json) and a footprint
    shrunk by `shrink_m`, signed with `key` (None: the copied signature is left stale)."""
    shutil.copytree(src, dst)
    meta = json.loads((dst / "bundle.json").read_text())
    meta.setdefault("metrics", {})["note"] = note
    meta["robot"]["footprint_m"][0][0] += shrink_m
    (dst / "bundle.json").write_text(json.dumps(meta))
    if key is not None:
        sign_bundle(dst, key)
    return dst


def _reload(endpoint: str, key: Path) -> tuple[int, dict[str, Any]]:
    """`nerfoot edge reload` to gateway `gw` as its own process: exit status, answer."""
    cmd = [sys.executable, "-m", "nerfoot.cli", "-q", "edge", "reload", "--gateway", "gw"]
    cmd += ["--key", str(key), "--connect", endpoint, "--timeout", "60", "--json"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=90, check=False)
    return done.returncode, json.loads(done.stdout)


@dataclass
class _Rig:
    """The running gateway, its robot, and how the test reaches them."""

    edge: Any
    robot: Any
    http: int
    endpoint: str
    operator: Path
    current: Path

    def bundle(self) -> dict[str, Any]:
        """/status's bundle section."""
        return dict(http_json(self.http)["bundle"])

    def drives_on(self, what: str) -> None:
        """The robot drives after now."""
        t = time.monotonic()
        wait(lambda: self.robot.driving(t), what=what)


def _by_sighup(rig: _Rig, second: Path, tampered: Path) -> None:
    """SIGHUP swaps in `second`, then refuses `tampered` while `second` drives on."""
    sha_first = rig.bundle()["sha256"]
    _point(rig.current, second)
    rig.edge.proc.send_signal(signal.SIGHUP)
    wait(lambda: (rig.bundle()["reload"] or {}).get("result") == "ok")
    status = rig.bundle()
    assert status["sha256"] not in (None, sha_first) and status["ok"]
    metrics = http_text(rig.http, "/metrics")
    assert f'sha256="{status["sha256"]}"' in metrics  # nerfoot_edge_bundle_info
    created = (second / "bundle.json").stat().st_mtime
    assert status["created"] == time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(created))
    assert f'created="{status["created"]}"' in metrics
    rig.drives_on("driving on the second bundle")

    _point(rig.current, tampered)
    rig.edge.proc.send_signal(signal.SIGHUP)
    wait(lambda: rig.bundle()["reload"]["result"] == "refused")
    assert "does not match bundle.json" in rig.bundle()["reload"]["error"]
    rig.drives_on("the old bundle driving on")
    assert rig.bundle()["sha256"] == status["sha256"]  # still the second one


def _by_zenoh(rig: _Rig, third: Path, tampered: Path, forged: Path) -> None:
    """`nerfoot edge reload` swaps in `third`, refuses `tampered`, and a reload signed with
    a key that is not the operator's is rejected; `third` drives on."""
    sha_before = rig.bundle()["sha256"]
    _point(rig.current, third)
    status, answer = _reload(rig.endpoint, rig.operator)
    assert status == 0 and answer["result"] == "ok", answer
    assert answer["bundle"]["sha256"] not in (None, sha_before)
    rig.drives_on("driving on the bundle reloaded over zenoh")
    _point(rig.current, tampered)
    status, answer = _reload(rig.endpoint, rig.operator)
    assert status == 1 and answer["result"] == "refused"
    assert "does not match bundle.json" in answer["error"]
    status, answer = _reload(rig.endpoint, forged)
    assert status == 1 and answer["reason"] == "bad_tag"
    assert rig.bundle()["reload_requests_rejected"] == {"bad_tag": 1}
    rig.drives_on("the zenoh-reloaded bundle driving on")


def test_sighup_and_zenoh_swap_a_signed_bundle_and_refuse_a_tampered_one(
    tmp_path: Path,
    bundle: Bundle,
    scene: SyntheticScene,
    key_file: Path,
    make_config: Callable[..., dict[str, Any]],
) -> None:
    key = tmp_path / "signing.key"
    public = write_signing_key(key)
    first = _variant(bundle.root, tmp_path / "bundle-1", key, "first")
    second = _variant(first, tmp_path / "bundle-2", key, "second")
    tampered = _variant(second, tmp_path / "bundle-3", None, "tampered", shrink_m=0.05)
    third = _variant(first, tmp_path / "bundle-4", key, "third")
    operator, forged = tmp_path / "operator.key", tmp_path / "forged.key"
    write_key(operator, generate_key())
    write_key(forged, generate_key())
    current = tmp_path / "current"
    current.symlink_to(first)

    video = tmp_path / "hall.avi"
    scene.write_video(str(video), [Pose2D(0.8 + 0.01 * i, 0.0, 0.0) for i in range(30)], fps=15)
    port, http, bus = free_port(), free_port(), free_port()
    endpoint = f"tcp/127.0.0.1:{bus}"
    raw = make_config(str(video), http__port=http, bundle__path=str(current))
    raw["zenoh"] = {
        "listen": [endpoint], "operator_key_file": str(operator), "gateway_id": "gw",
    }  # fmt: skip
    raw["state_dir"] = str(tmp_path / "state")
    raw["bundle"]["public_key"] = str(public)
    raw["cameras"]["cam0"]["loop"] = True
    raw["robots"]["r1"]["options"] = link_options(port)
    cfg = write_toml(tmp_path / "edge.toml", raw)
    with receiver("r1", key_file, port) as robot, edge_process(cfg) as edge:
        wait(lambda: robot.driving(0.0), timeout=20, what="driving on the first bundle")
        rig = _Rig(edge, robot, http, endpoint, operator, current)
        _by_sighup(rig, second, tampered)
        _by_zenoh(rig, third, tampered, forged)
        edge.proc.send_signal(signal.SIGTERM)
        assert edge.proc.wait(timeout=15) == 0
    assert "bundle reload refused, the running bundle stays" in edge.stderr
    assert current.readlink() == tampered
