"""The gateway config is validated in full, with every error's key path, before any start."""

from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from edge_runtime.config import EdgeConfig, config_errors, load_config
from nerfoot.cli import main
from nerfoot.errors import InputError
from tests.edge.harness import write_toml

pytestmark = pytest.mark.gateway

ROOT = Path(__file__).resolve().parents[2]


def test_valid_config_loads(tmp_path: Path, make_config: Callable[..., dict[str, Any]]) -> None:
    path = write_toml(tmp_path / "edge.toml", make_config("video.avi"))
    config = load_config(path)
    assert isinstance(config, EdgeConfig)
    assert config.cameras["cam0"].source == str(tmp_path / "video.avi")
    assert config.planner.footprint == "footprint"


def test_key_files_as_systemd_credentials(
    tmp_path: Path, make_config: Callable[..., dict[str, Any]], monkeypatch: pytest.MonkeyPatch
) -> None:
    """`credential:NAME` is NAME in `$CREDENTIALS_DIRECTORY`: the unit may be renamed."""
    cfg = make_config("video.avi")
    key = Path(cfg["robots"]["r1"]["key_file"])
    creds = tmp_path / "creds"
    creds.mkdir()
    (creds / "r1.key").write_bytes(key.read_bytes())
    (creds / "r1.key").chmod(0o600)
    cfg["robots"]["r1"]["key_file"] = "credential:r1.key"
    path = write_toml(tmp_path / "edge.toml", cfg)
    monkeypatch.delenv("CREDENTIALS_DIRECTORY", raising=False)
    _, errors = config_errors(path)
    assert errors == [
        "robots.r1.key_file: Value error, 'credential:r1.key' needs $CREDENTIALS_DIRECTORY "
        "(set by systemd's LoadCredential=)"
    ]
    monkeypatch.setenv("CREDENTIALS_DIRECTORY", str(creds))
    assert load_config(path).robots["r1"].key_file == creds / "r1.key"
    cfg["robots"]["r1"]["key_file"] = "credential:../r1.key"
    _, errors = config_errors(write_toml(tmp_path / "edge.toml", cfg))
    assert errors and errors[0].startswith("robots.r1.key_file: Value error, 'credential:../")


def test_every_error_with_key_path(
    tmp_path: Path, make_config: Callable[..., dict[str, Any]]
) -> None:
    cfg = make_config("video.avi")
    cfg["cameras"]["cam0"]["fsp"] = 10
    cfg["robots"]["r1"]["limits"]["v_max"] = -1
    cfg["robots"]["r1"]["validity_ms"] = 900
    cfg["safety"] = {"frame_budget_ms": "soon"}
    path = write_toml(tmp_path / "edge.toml", cfg)
    _, errors = config_errors(path)
    joined = "\n".join(errors)
    assert "cameras.cam0.fsp: Extra inputs are not permitted" in joined
    assert "robots.r1.limits.v_max:" in joined
    assert "robots.r1.validity_ms: Value error, must be shorter" in joined
    assert "safety.frame_budget_ms:" in joined
    assert len(errors) == 4
    with pytest.raises(InputError, match=r"edge\.toml: cameras\.cam0\.fsp"):
        load_config(path)


def test_missing_files_and_references(
    tmp_path: Path, make_config: Callable[..., dict[str, Any]]
) -> None:
    cfg = make_config("video.avi")
    cfg["robots"]["r1"]["key_file"] = "nope.key"
    cfg["bundle"]["path"] = "nowhere"
    path = write_toml(tmp_path / "edge.toml", cfg)
    _, errors = config_errors(path)
    assert any(e.startswith("bundle.path:") for e in errors)
    assert any(e.startswith("robots.r1.key_file:") for e in errors)
    cfg = make_config("video.avi")
    cfg["cameras"]["cam0"]["calibration"] = "hall"
    _, errors = config_errors(write_toml(tmp_path / "edge1.toml", cfg))
    assert errors == ["cameras.cam0.calibration: 'hall' is not in the bundle (has: cam0)"]
    cfg = make_config("video.avi")
    cfg["cameras"]["cam0"]["robots"] = ["r9"]
    _, errors = config_errors(write_toml(tmp_path / "edge2.toml", cfg))
    assert "unknown robot 'r9'" in errors[0]


def test_check_config_cli(tmp_path: Path, make_config: Callable[..., dict[str, Any]]) -> None:
    cfg = make_config("video.avi")
    cfg["http"]["prot"] = 1
    cfg["planner"] = {"footprint": "circle"}
    path = write_toml(tmp_path / "edge.toml", cfg)
    nerfoot = [sys.executable, "-m", "nerfoot.cli"]
    bad = subprocess.run(
        [*nerfoot, "edge", "check-config", str(path)], capture_output=True, text=True, check=False
    )
    assert bad.returncode == 2
    lines = bad.stderr.strip().splitlines()
    assert any("http.prot: Extra inputs" in line for line in lines)
    assert any("planner.footprint:" in line for line in lines)
    good = write_toml(tmp_path / "good.toml", make_config("video.avi"))
    ok = subprocess.run(
        [*nerfoot, "edge", "check-config", str(good)], capture_output=True, text=True, check=False
    )
    assert ok.returncode == 0, ok.stderr


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "deploy").glob("*.toml")))
def test_example_configs_validate(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CREDENTIALS_DIRECTORY", "/run/credentials/nerfoot-edge.service")
    path = ROOT / "deploy" / name
    config, errors = config_errors(path)
    absent = ("no such file", "no bundle.json")  # the bundle and keys of a real install
    schema_errors = [e for e in errors if not any(a in e.lower() for a in absent)]
    assert config is not None and not schema_errors, errors


def _key(path: Path, data: bytes, mode: int = 0o600) -> str:
    path.write_bytes(data)
    path.chmod(mode)
    return str(path)


# Each case validated before and failed only at run time: the drivers raise on every send
# (stops included), refuse to open the link, or the daemon runs with a link it never opens.
UNWORKABLE: dict[str, tuple[Callable[[dict[str, Any], Path], None], str]] = {
    "validity above the drivers' cap": (
        lambda c, _: c["robots"]["r1"].update(validity_ms=2000, watchdog_ms=3000),
        r"robots\.r1\.validity_ms: Value error, must be at most 1000 ",
    ),
    "infinite speed limit": (
        lambda c, _: c["robots"]["r1"]["limits"].update(v_max=float("inf")),
        r"robots\.r1\.limits\.v_max: Input should be a finite number",
    ),
    "NaN threshold": (
        lambda c, _: c.update(safety={"min_confidence": float("nan")}),
        r"safety\.min_confidence: Input should be a finite number",
    ),
    "NaN floor point": (
        lambda c, _: c["cameras"]["cam0"]["floor"].update(
            polygons=[[[0.0, 0.0], [1.0, float("nan")], [1.0, 1.0]]]
        ),
        r"cameras\.cam0\.floor\.polygons\.0\.1\.1: Input should be a finite number",
    ),
    "speed classic CAN cannot carry": (
        lambda c, _: c["robots"]["r1"].update(
            transport="can", limits={"v_max": 0.5, "w_max": 40.0}
        ),
        r"robots\.r1\.limits\.w_max: 40\.0 is more than the can transport carries \(32\.767\)",
    ),
    "CAN interface python-can does not have": (
        lambda c, _: c["robots"]["r1"].update(transport="can", options={"interface": "sockcan"}),
        r"robots\.r1\.options\.interface: python-can has no 'sockcan' \(has: .*socketcan",
    ),
    "option the zenoh transport refuses": (
        lambda c, _: c["robots"]["r1"].update(options={"conect": ["tcp/127.0.0.1:7447"]}),
        r"robots\.r1\.options: zenoh options: conect: Extra inputs are not permitted",
    ),
    "serial without a port": (
        lambda c, _: c["robots"]["r1"].update(transport="serial"),
        r"robots\.r1\.options: serial options: port: Field required",
    ),
    "endpoint zenoh cannot parse": (
        lambda c, _: c["robots"]["r1"].update(options={"connect": ["127.0.0.1:7447"]}),
        r"robots\.r1\.options: zenoh refuses these settings: .*127\.0\.0\.1:7447",
    ),
    "robot id the drivers refuse": (
        lambda c, _: (
            c["robots"].update({"r/1": c["robots"].pop("r1")}),
            c["cameras"]["cam0"].update(robots=["r/1"]),
        ),
        r"robots\.r/1: robot_id: 'r/1' must be 1 to 32 letters",
    ),
    "key file others can read": (
        lambda c, d: c["robots"]["r1"].update(key_file=_key(d / "k", b"7" * 64, 0o644)),
        r"robots\.r1\.key_file: \S+/k: key file is accessible by group or others \(mode 644\)",
    ),
    "key file of 16 bytes": (
        lambda c, d: c["robots"]["r1"].update(key_file=_key(d / "k", b"7" * 32 + b"\n")),
        r"robots\.r1\.key_file: \S+/k: key file must hold 32 raw bytes or 64 hex digits",
    ),
    "operator key file others can read": (
        lambda c, d: c["zenoh"].update(operator_key_file=_key(d / "op", b"7" * 64, 0o640)),
        r"zenoh\.operator_key_file: \S+/op: key file is accessible by group or others",
    ),
    "token file others can read": (
        lambda c, d: c["http"].update(token_file=_key(d / "tok", b"7" * 64, 0o604)),
        r"http\.token_file: \S+/tok: key file is accessible by group or others",
    ),
    "zenoh config that is not one": (
        lambda c, d: c["zenoh"].update(enabled=True, config=_key(d / "z.json5", b"{mode: 3")),
        r"zenoh\.config: \S+/z\.json5: not a valid zenoh config",
    ),
    "planner option the planner refuses": (
        lambda c, _: c.update(planner={"options": {"horizon": 2.0}}),
        r"planner\.options: unknown planner parameters: horizon",
    ),
    "planner option out of its range": (
        lambda c, _: c.update(planner={"options": {"margin_m": -0.1}}),
        r"planner\.options: horizon_s, period_s must be > 0 and margin_m >= 0",
    ),
    "fewer arc samples than the planner needs": (
        lambda c, _: c.update(planner={"steps": 2}),
        r"planner\.steps: Input should be greater than or equal to 3",
    ),
    "watchdog the receiver refuses": (
        lambda c, _: c["robots"]["r1"].update(watchdog_ms=20_000),
        r"robots\.r1\.watchdog_ms: Input should be less than or equal to 10000",
    ),
    "camera option its backend refuses": (
        lambda c, _: c["cameras"]["cam0"].update(options={"hw_acceleration": "cuda"}),
        r"cameras\.cam0\.options\.hw_acceleration: Input should be 'none', 'any'",
    ),
    "camera option its backend does not have": (
        lambda c, _: c["cameras"]["cam0"].update(options={"buffer": 3}),
        r"cameras\.cam0\.options\.buffer: Extra inputs are not permitted",
    ),
    "track log where a folder is": (
        lambda c, tmp: c.update(track_log=str(tmp)),
        r"track_log: .* is a folder",
    ),
    "daemon endpoint zenoh cannot parse": (
        lambda c, _: c["zenoh"].update(enabled=True, listen=["localhost"]),
        r"zenoh: zenoh refuses these settings: .*localhost",
    ),
}


@pytest.mark.parametrize("case", sorted(UNWORKABLE))
def test_unworkable_config_is_exit_2_with_key_path(
    case: str,
    tmp_path: Path,
    make_config: Callable[..., dict[str, Any]],
    capsys: pytest.CaptureFixture[str],
) -> None:
    change, expected = UNWORKABLE[case]
    cfg = make_config("video.avi")
    change(cfg, tmp_path)
    path = write_toml(tmp_path / "edge.toml", cfg)
    assert main(["edge", "check-config", str(path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert re.match(re.escape(f"{path}: ") + expected, lines[0]), lines[0]
    with pytest.raises(InputError) as refused:
        load_config(path)
    assert re.match(re.escape(f"{path}: ") + expected, " ".join(str(refused.value).split()))


def test_check_config_stays_light(
    tmp_path: Path, make_config: Callable[..., dict[str, Any]]
) -> None:
    # the cross-checks reuse the drivers' and planner's own rules, not onnxruntime or aiohttp
    path = write_toml(tmp_path / "edge.toml", make_config("video.avi"))
    probe = (
        "import sys; from nerfoot.cli import main; status = main(['edge', 'check-config', "
        f"{str(path)!r}]); heavy = {{'onnxruntime', 'torch', 'aiohttp'}} & set(sys.modules); "
        "print(status, sorted(heavy))"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, cwd=ROOT
    )
    assert out.stdout.split() == ["0", "[]"], out.stderr
