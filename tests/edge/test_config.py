"""The gateway config is validated in full, with every error's key path, before any start."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from edge_runtime.config import EdgeConfig, config_errors, load_config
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
def test_example_configs_validate(name: str) -> None:
    path = ROOT / "deploy" / name
    config, errors = config_errors(path)
    schema_errors = [e for e in errors if " no such file " not in e and " no bundle.json " not in e]
    assert config is not None and not schema_errors, errors
