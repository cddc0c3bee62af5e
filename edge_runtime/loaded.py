"""Everything the daemon derives from one bundle, built off the event loop in one piece.

At start and on a reload (SIGHUP or `nerfoot edge reload`, `docs/operations.md`) the bundle
is loaded, verified (hashes, models, signature), its model warmed up, and each camera's
fitter, floor and planners made from its calibrations, all before the daemon sees any of it;
the daemon then swaps the whole `LoadedBundle` in between two frames. A bundle that fails
any step never replaces the one in use.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from edge_runtime.config import EdgeConfig
from edge_runtime.perception.pose import PoseFitter
from edge_runtime.perception.segmenter import Segmenter
from edge_runtime.planner.floor import DrivableFloor
from edge_runtime.robot_planners import Planning
from nerfoot.errors import InputError
from nerfoot.formats.bundle import Bundle, BundleCamera, load_bundle
from nerfoot.geometry.window import prism_corners


@dataclass(frozen=True)
class CameraModel:
    """What one camera's pipeline takes from the bundle."""

    calibration: BundleCamera
    fitter: PoseFitter
    floor: DrivableFloor
    prism: npt.NDArray[np.float64]
    """the robot's prism corners (8, 3), robot frame: what a crop window must hold"""


@dataclass(frozen=True)
class LoadedBundle:
    """A verified bundle, its warmed-up segmenter, the planners of every (robot, camera)
    and each camera's model."""

    bundle: Bundle
    segmenter: Segmenter
    planning: Planning
    cameras: dict[str, CameraModel]

    @property
    def extent_m(self) -> float:
        """The footprint's longest side, metres (the motion check's scale)."""
        points = self.bundle.footprint.points
        return float((points.max(axis=0) - points.min(axis=0)).max())


def load(config: EdgeConfig) -> LoadedBundle:
    """Load `config.bundle` for `config`'s cameras (blocking: run it off the loop);
    InputError naming the file and field of the first problem."""
    cfg = config.bundle
    bundle = load_bundle(cfg.path, precisions=(cfg.precision,), public_key=cfg.public_key)
    for name, cam in config.cameras.items():
        if cam.calibration not in bundle.cameras:
            raise InputError(
                f"camera {name!r} uses calibration {cam.calibration!r}, not in the bundle",
                path=cfg.path,
                field=f"cameras.{name}.calibration",
            )
    segmenter = Segmenter(bundle, cfg.precision, cfg.threads)
    segmenter.warm_up()
    planning = Planning(config.planner, bundle.footprint, bundle.spec.robot.height_m)
    cameras = {}
    for name, cam in config.cameras.items():
        calib = bundle.camera(cam.calibration)
        cameras[name] = CameraModel(
            calib,
            PoseFitter(name, calib.camera, calib.T_cam_floor, bundle.footprint),
            planning.floor(cam, calib),
            prism_corners(bundle.footprint, bundle.spec.robot.height_m),
        )
        for rid in cam.robots:
            planning.add_camera(rid, name, cam, calib)
    return LoadedBundle(bundle, segmenter, planning, cameras)
