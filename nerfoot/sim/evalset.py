"""Simulated evaluation sets: the robot at random free places and headings in a camera's view.

Each image comes with the exact footprint mask: the truth footprint at the robot's pose,
projected onto the image (SPEC `nerfoot-evalset/1`), hidden parts included. With
occluders, people stand between the camera and the robot in part of the images, and each
item says how much of the robot stays visible (`visible_fraction`): the label is still the
whole footprint, as the gateway needs it.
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
from shapely.geometry import Point, Polygon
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
from nerfoot.sim.render import Frame
from nerfoot.sim.walkers import CLOTHES, SKIN, Walk, pick
from nerfoot.sim.world import SimWorld

log = logging.getLogger(__name__)

ROBOT = "robot"
MARGIN_PX = 4.0
_MAX_TRIES = 200
JPEG_QUALITY = 88
OCCLUDED_SHARE = 0.5
"""Share of the images in which people stand in front of the robot, with `occluders`."""
OCCLUDER_STREAM = 0x0CC1
"""Second key of the occluders' generator (`default_rng([seed, OCCLUDER_STREAM])`): a set
without occluders draws nothing from it, so its bytes stay those of before."""
OCCLUDER_REACH = (0.2, 0.7)
"""Where a person stands on the floor line from the robot to the camera, as a share of it."""
OCCLUDER_SIDE_M = 0.6
"""...and how far to either side of that line (so the robot is hidden from not at all to
mostly)."""
OCCLUDER_CLEARANCE_M = 0.35
"""A person's centre stays this far outside the robot's footprint (they do not stand in it)."""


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


def _visible(frame: Frame, body: int) -> float:
    """The share of the robot's silhouette that no person hides."""
    seen = frame.segmentation == body
    whole = seen | frame.hidden if frame.hidden is not None else seen
    return round(float(seen.sum()) / max(int(whole.sum()), 1), 4)


def _compress(bgr: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return np.asarray(cv2.imdecode(buf, cv2.IMREAD_COLOR), dtype=np.uint8)


def _people(rng: np.random.Generator, count: int) -> list[Walk]:
    """The looks of `count` people (walkers who stand where they are put)."""
    return [
        Walk(
            shirt=pick(rng, CLOTHES),
            trousers=pick(rng, CLOTHES),
            skin=pick(rng, SKIN),
            start=(0.0, 0.0),
            end=(0.0, 0.0),
            first=0,
            last=0,
        )
        for _ in range(count)
    ]


def _stand_people(
    sim: SimWorld,
    rng: np.random.Generator,
    people: int,
    pose: Pose2D,
    *,
    footprint: Footprint,
    camera_xy: npt.NDArray[np.float64],
) -> None:
    """Stand up to `people` people between the camera and the robot at `pose` in
    OCCLUDED_SHARE of the images (the others get none), out of the robot's footprint."""
    shown = int(rng.integers(1, people + 1)) if rng.random() < OCCLUDED_SHARE else 0
    robot = Polygon(footprint.at(pose)).buffer(OCCLUDER_CLEARANCE_M)
    here = np.array([pose.x, pose.y])
    line = camera_xy - here
    side = np.array([-line[1], line[0]]) / max(float(np.linalg.norm(line)), 1e-9)
    for k in range(people):
        spot = None
        if k < shown:
            for _ in range(_MAX_TRIES):
                xy = (
                    here
                    + rng.uniform(*OCCLUDER_REACH) * line
                    + rng.uniform(-OCCLUDER_SIDE_M, OCCLUDER_SIDE_M) * side
                )
                if not robot.contains(Point(xy)):
                    spot = Pose2D(float(xy[0]), float(xy[1]), float(rng.uniform(-math.pi, math.pi)))
                    break
        sim.set_walker_pose(f"person{k}", spot)


def generate_evalset(
    out: str | Path,
    *,
    robot: str = "husky",
    world: str | Path | WorldConfig | None = None,
    camera: str | None = None,
    count: int = 200,
    seed: int = 0,
    sensor: SensorNoise | None = None,
    occluders: int = 0,
) -> dict[str, Any]:
    """Write a simulated `nerfoot-evalset/1` folder; returns a summary. With `occluders`
    > 0, up to that many people stand in front of the robot in OCCLUDED_SHARE of the
    images, and every item carries `visible_fraction` (of the robot's silhouette)."""
    if occluders < 0:
        raise InputError("must be >= 0", field="--occluders")
    occ_rng = np.random.default_rng([seed, OCCLUDER_STREAM])
    started = time.perf_counter()
    check_replaceable(Path(out), "meta.json")
    config = world if isinstance(world, WorldConfig) else load_world_config(world)
    spec = config.camera(camera) if camera is not None else config.cameras[0]
    rng = np.random.default_rng(seed)
    sensor = sensor or SensorNoise()
    with SimWorld(config, robots={ROBOT: robot}, seed=seed) as sim:
        cam, T_cam_world = sim.cameras[spec.name]
        camera_xy = np.asarray(np.linalg.inv(T_cam_world)[:2, 3], dtype=np.float64)
        for k, look in enumerate(_people(occ_rng, occluders)):
            sim.add_walker(f"person{k}", look)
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
                if occluders:
                    _stand_people(
                        sim, occ_rng, occluders, pose, footprint=footprint, camera_xy=camera_xy
                    )
                light = sim.lit(
                    float(rng.uniform(0.8, 1.15)),
                    (float(rng.normal(0, 0.2)), float(rng.normal(0, 0.2)), 0.0),
                )
                frame = sim.render_frame(spec.name, light)
                image = _compress(sensor.apply(frame.bgr, rng))
                mask = footprint_mask(footprint, pose, cam, T_cam_world)
                extra: dict[str, Any] = {}
                if occluders:
                    extra["visible_fraction"] = _visible(frame, sim.robot_body(ROBOT))
                writer.add(
                    image,
                    mask,
                    pose.x,
                    pose.y,
                    pose.yaw,
                    heading_rad=heading_in_camera(T_cam_world, pose.yaw),
                    **extra,
                )
    summary = {"out": str(out), "count": count, "seconds": time.perf_counter() - started}
    log.info("evalset %s: %d images in %.1f s", out, count, summary["seconds"])
    return summary
