"""Simulated evaluation sets: the robot at random free places and headings in a camera's view.

Each image comes with the exact footprint mask: the truth footprint at the robot's pose,
projected onto the image (SPEC `nerfoot-evalset/1`), hidden parts included.
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
from shapely.geometry import Polygon
from shapely.prepared import prep

from nerfoot.errors import InputError
from nerfoot.formats.evalset import EvalSetWriter
from nerfoot.geometry import Camera, Footprint, Pose2D
from nerfoot.geometry.floor import heading_in_camera
from nerfoot.geometry.polygon import footprint_mask, footprint_pixels
from nerfoot.geometry.types import Mat4
from nerfoot.sim.config import WorldConfig, load_world_config
from nerfoot.sim.noise import SensorNoise
from nerfoot.sim.outputs import check_replaceable
from nerfoot.sim.world import SimWorld

log = logging.getLogger(__name__)

ROBOT = "robot"
MARGIN_PX = 4.0
_MAX_TRIES = 200
JPEG_QUALITY = 88


def _in_image(px: npt.NDArray[np.float64], camera: Camera) -> bool:
    ok = np.all(np.isfinite(px))
    lo, hi = MARGIN_PX, np.array([camera.width, camera.height]) - 1.0 - MARGIN_PX
    return bool(ok and np.all(px >= lo) and np.all(px <= hi))


def sample_pose(
    rng: np.random.Generator,
    free: list[Polygon],
    footprint: Footprint,
    camera: Camera,
    T_cam_world: Mat4,
) -> Pose2D:
    """A random pose whose whole footprint is on free floor and inside the image."""
    areas = np.array([p.area for p in free])
    prepared = [prep(p) for p in free]
    for _ in range(_MAX_TRIES):
        k = int(rng.choice(len(free), p=areas / areas.sum()))
        x0, y0, x1, y1 = free[k].bounds
        pose = Pose2D(rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(-math.pi, math.pi))
        if not prepared[k].contains(Polygon(footprint.at(pose))):
            continue
        if _in_image(footprint_pixels(footprint, pose, camera, T_cam_world, step=0.05), camera):
            return pose
    raise InputError("no free floor in the camera's view fits the robot", field="--camera")


def _compress(bgr: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return np.asarray(cv2.imdecode(buf, cv2.IMREAD_COLOR), dtype=np.uint8)


def generate_evalset(
    out: str | Path,
    *,
    robot: str = "husky",
    world: str | Path | WorldConfig | None = None,
    camera: str | None = None,
    count: int = 200,
    seed: int = 0,
    sensor: SensorNoise | None = None,
) -> dict[str, Any]:
    """Write a simulated `nerfoot-evalset/1` folder; returns a summary."""
    started = time.perf_counter()
    check_replaceable(Path(out), "meta.json")
    config = world if isinstance(world, WorldConfig) else load_world_config(world)
    spec = config.camera(camera) if camera is not None else config.cameras[0]
    rng = np.random.default_rng(seed)
    sensor = sensor or SensorNoise()
    with SimWorld(config, robots={ROBOT: robot}, seed=seed) as sim:
        cam, T_cam_world = sim.cameras[spec.name]
        footprint = sim.robot_footprint(ROBOT)
        free = sim.drivable_floor(spec.name, frame="world")
        meta: dict[str, Any] = {
            "robot": {"name": sim.robot_model(ROBOT).name, "footprint_m": footprint.to_json()},
            "camera_name": spec.name,
            "T_cam_floor": sim.T_cam_floor(spec.name).tolist(),
            "seed": seed,
        }
        with EvalSetWriter(out, cam, T_cam_world, **meta) as writer:
            for _ in range(count):
                pose = sample_pose(rng, free, footprint, cam, T_cam_world)
                sim.set_robot_pose(ROBOT, pose)
                light = sim.lit(
                    float(rng.uniform(0.8, 1.15)),
                    (float(rng.normal(0, 0.2)), float(rng.normal(0, 0.2)), 0.0),
                )
                image = _compress(sensor.apply(sim.render(spec.name, light), rng))
                mask = footprint_mask(footprint, pose, cam, T_cam_world)
                writer.add(
                    image,
                    mask,
                    pose.x,
                    pose.y,
                    pose.yaw,
                    heading_rad=heading_in_camera(T_cam_world, pose.yaw),
                )
    summary = {"out": str(out), "count": count, "seconds": time.perf_counter() - started}
    log.info("evalset %s: %d images in %.1f s", out, count, summary["seconds"])
    return summary
