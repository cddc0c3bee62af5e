"""Shared fixtures of the edge tests: a real synthetic bundle, a scene, configs and keys."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from edge_runtime.config import EdgeConfig
from edge_runtime.synthetic.model import make_synthetic_bundle
from edge_runtime.synthetic.scene import SyntheticScene, default_camera
from edge_runtime.synthetic.world import SyntheticWorld
from nerfoot.formats.bundle import Bundle
from nerfoot.geometry import Footprint, Pose2D
from tests.edge.harness import config, link_options

FOOTPRINT = Footprint.rectangle(-0.3, 0.4, -0.25, 0.25)
FLOOR = [[-0.5, -1.5], [3.0, -1.5], [3.0, 1.5], [-0.5, 1.5]]


@pytest.fixture(scope="session")
def bundle(tmp_path_factory: pytest.TempPathFactory) -> Bundle:
    root = tmp_path_factory.mktemp("edge") / "bundle"
    return make_synthetic_bundle(root, {"cam0": default_camera()}, FOOTPRINT)


@pytest.fixture(scope="session")
def scene() -> SyntheticScene:
    camera, T = default_camera()
    return SyntheticScene(camera, T, [np.asarray(FLOOR, float)], FOOTPRINT)


@pytest.fixture
def key_file(tmp_path: Path) -> Path:
    path = tmp_path / "robot.key"
    path.write_text(os.urandom(32).hex() + "\n")
    path.chmod(0o600)
    return path


def config_dict(bundle: Bundle, key_file: Path, source: str, **over: Any) -> dict[str, Any]:
    """A complete gateway config as a dict (tests tweak it)."""
    cfg: dict[str, Any] = {
        "bundle": {"path": str(bundle.root), "precision": "int8", "threads": 1},
        "cameras": {
            "cam0": {
                "source": source,
                "kind": "opencv",
                "calibration": "cam0",
                "floor": {"polygons": [FLOOR]},
                "robots": ["r1"],
                "fps": 15.0,
            }
        },
        "robots": {
            "r1": {
                "transport": "zenoh",
                "key_file": str(key_file),
                "limits": {"v_max": 0.5, "w_max": 1.5},
                "watchdog_ms": 400,
                "validity_ms": 250,
                "goals": [{"camera": "cam0", "waypoints": [[2.5, 0.0]]}],
            }
        },
        "zenoh": {"enabled": False},
        "http": {"port": 0},
    }
    for dotted, value in over.items():
        *parents, last = dotted.split("__")
        node = cfg
        for p in parents:
            node = node[p]
        node[last] = value
    return cfg


@pytest.fixture
def make_config(bundle: Bundle, key_file: Path) -> Callable[..., dict[str, Any]]:
    def make(source: str = "unused", **over: Any) -> dict[str, Any]:
        return config_dict(bundle, key_file, source, **over)

    return make


@pytest.fixture
def world(scene: SyntheticScene) -> SyntheticWorld:
    """One robot in front of the camera, driven by what its receiver applies."""
    return SyntheticWorld({"cam0": scene}, {"r1": Pose2D(0.6, 0.0, 0.0)})


@pytest.fixture
def loop_config(make_config: Callable[..., dict[str, Any]]) -> Callable[..., EdgeConfig]:
    """A closed-loop config: the synthetic camera, the robot's link to a receiver on `port`."""

    def make(port: int, **over: Any) -> EdgeConfig:
        raw = make_config("cam0", **over)
        raw["cameras"]["cam0"]["kind"] = "synthetic"
        raw["robots"]["r1"]["options"] = link_options(port)
        raw["safety"] = {"frame_budget_ms": 150, "track_loss_s": 0.3, "min_confidence": 0.6}
        raw["safety"].update(over.get("safety", {}))
        return config(raw)

    return make
