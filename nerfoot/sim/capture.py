"""Simulated calibration captures: the robot spins in place in front of a CCTV camera.

Like a real calibration it is not perfect: the spin rate varies, the spin centre wanders
by a few millimetres, the light flickers, the detector's boxes are off by a few pixels and
some are missing, the sensor is noisy and the video is compressed. The truth (poses,
footprint, camera, exact silhouettes) goes to `truth/` (SPEC `nerfoot-capture/1`).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
from pydantic import ValidationError

from nerfoot.atomic import atomic_path, write_json
from nerfoot.errors import InputError
from nerfoot.formats.capture import Box, write_boxes, write_capture_json
from nerfoot.geometry import Camera, Pose2D
from nerfoot.geometry.types import Mat4
from nerfoot.sim.config import CameraSpec, WorldConfig, load_world_config
from nerfoot.sim.noise import DetectorNoise, SensorNoise, smooth_noise
from nerfoot.sim.outputs import check_replaceable
from nerfoot.sim.walkers import WALKER_LABEL, Walk, plan_walks
from nerfoot.sim.world import SimWorld, camera_from_spec, pose_matrix

log = logging.getLogger(__name__)

ROBOT = "robot"
WANDER_M = 0.004
"""Peak wander of the spin centre."""
RATE_VARIATION = 0.35
"""Peak relative variation of the spin rate."""
VIDEO_NAME = "video.mp4"
FRAMES_PATTERN = "frames/%06d.jpg"
WALKER_STREAM = 0x57A1C
"""Second key of the walkers' generator (`default_rng([seed, WALKER_STREAM])`): their
draws never shift the capture's own."""
_PLACEMENT_FLAGS = {
    "width": "--resolution",
    "height": "--resolution",
    "hfov_deg": "--fov",
    "dist": "--dist",
    "position_m": "--distance/--cam-height/--azimuth",
    "target_m": "--look-height",
}
"""The `sim capture` option behind each camera-spec field a placement sets."""


@dataclass(frozen=True)
class Placement:
    """Where the capture camera is, relative to the spin spot; None keeps the world's value.

    `azimuth_deg` is the direction from the spot to the camera, world frame, CCW from x.
    """

    distance_m: float | None = None
    height_m: float | None = None
    azimuth_deg: float | None = None
    look_height_m: float | None = None
    hfov_deg: float | None = None
    width: int | None = None
    height: int | None = None
    dist: tuple[float, float, float, float, float] | None = None

    def apply(self, spec: CameraSpec) -> CameraSpec:
        """The camera spec moved/changed as this placement says."""
        spot = np.array([spec.spin_spot.x, spec.spin_spot.y])
        pos = np.asarray(spec.position_m)
        rel = pos[:2] - spot
        distance = self.distance_m if self.distance_m is not None else float(np.hypot(*rel))
        azimuth = (
            math.radians(self.azimuth_deg)
            if self.azimuth_deg is not None
            else math.atan2(rel[1], rel[0])
        )
        height = self.height_m if self.height_m is not None else float(pos[2])
        look = self.look_height_m if self.look_height_m is not None else spec.target_m[2]
        if distance <= 0 or height <= 0:
            raise InputError("camera distance and height must be positive", field="--distance")
        eye = (
            spot[0] + distance * math.cos(azimuth),
            spot[1] + distance * math.sin(azimuth),
            height,
        )
        update: dict[str, Any] = {"position_m": eye, "target_m": (spot[0], spot[1], look)}
        for key in ("hfov_deg", "width", "height", "dist"):
            if getattr(self, key) is not None:
                update[key] = getattr(self, key)
        try:
            return CameraSpec.model_validate({**spec.model_dump(), **update})
        except ValidationError as exc:
            err = exc.errors()[0]
            key = str(err["loc"][0]) if err["loc"] else ""
            raise InputError(err["msg"], field=_PLACEMENT_FLAGS.get(key, key)) from None


def world_camera(
    world: str | Path | WorldConfig | None, camera: str | None, placement: Placement | None
) -> tuple[WorldConfig, CameraSpec]:
    """The world and the camera of it a simulated recording uses: `camera` (its first by
    default), moved or changed by `placement`."""
    config = world if isinstance(world, WorldConfig) else load_world_config(world)
    spec = config.camera(camera) if camera is not None else config.cameras[0]
    return config, spec if placement is None else placement.apply(spec)


@dataclass(frozen=True)
class Spin:
    """The robot's trajectory over the capture, world frame."""

    yaw: npt.NDArray[np.float64]
    centre: npt.NDArray[np.float64]

    @classmethod
    def make(cls, rng: np.random.Generator, frames: int, spins: float, start: Pose2D) -> Spin:
        """A non-uniform spin of `spins` turns, CCW or CW, about a wandering centre."""
        rate = 1.0 + RATE_VARIATION * smooth_noise(rng, frames, max(frames // 8, 2))[:, 0]
        rate = np.maximum(rate, 0.2)
        progress = np.concatenate([[0.0], np.cumsum(rate[:-1])])
        progress /= progress[-1] * frames / max(frames - 1, 1)
        direction = 1.0 if rng.random() < 0.7 else -1.0
        yaw = start.yaw + direction * 2.0 * math.pi * spins * progress
        wander = WANDER_M * smooth_noise(rng, frames, max(frames // 6, 2), dims=2)
        centre = np.array([start.x, start.y]) + wander
        return cls(yaw=yaw, centre=centre)

    def pose(self, i: int) -> Pose2D:
        """The robot's pose at frame `i`."""
        return Pose2D(float(self.centre[i, 0]), float(self.centre[i, 1]), float(self.yaw[i]))


class _Frames:
    """Where frames go: an mp4 (mp4v) when OpenCV can write one, else numbered JPEGs."""

    def __init__(self, folder: Path, fps: float, camera: Camera) -> None:
        self.folder = folder
        self.writer = cv2.VideoWriter(
            str(folder / VIDEO_NAME),
            cv2.VideoWriter.fourcc(*"mp4v"),
            fps,
            (camera.width, camera.height),
        )
        self.video = self.writer.isOpened()
        if not self.video:
            log.warning("OpenCV cannot write mp4 here; writing %s instead", FRAMES_PATTERN)
            (folder / "frames").mkdir()
        self.count = 0

    def write(self, bgr: npt.NDArray[np.uint8]) -> None:
        if self.video:
            self.writer.write(bgr)
        else:
            cv2.imwrite(
                str(self.folder / (FRAMES_PATTERN % self.count)),
                bgr,
                [cv2.IMWRITE_JPEG_QUALITY, 85],
            )
        self.count += 1

    def close(self) -> None:
        self.writer.release()


def _facing_frame(spin: Spin, T_cam_world: Mat4) -> int:
    """The frame where the robot's front points most directly at the camera."""
    cam_xy = np.linalg.inv(T_cam_world)[:2, 3]
    to_cam = cam_xy[None, :] - spin.centre
    forward = np.stack([np.cos(spin.yaw), np.sin(spin.yaw)], axis=1)
    cos = np.sum(forward * to_cam, axis=1) / np.linalg.norm(to_cam, axis=1)
    return int(np.argmax(cos))


@dataclass(frozen=True)
class _View:
    """The capture's camera: its spec, its intrinsics and its pose in the world."""

    spec: CameraSpec
    cam: Camera
    T_cam_world: Mat4


@dataclass
class _Recorded:
    """What the frame loop leaves for the capture's files."""

    poses: list[dict[str, Any]]
    boxes: dict[int, Box]
    video: bool
    walkers: list[dict[str, int]]
    """per frame: walker pixels in view, robot pixels they hide (empty without walkers)"""


def _record(
    sim: SimWorld,
    view: _View,
    spin: Spin,
    folder: Path,
    *,
    T_floor_world: Mat4,
    noise: tuple[np.random.Generator, SensorNoise, DetectorNoise],
    flicker_amplitude: float,
    walks: Sequence[Walk] = (),
) -> _Recorded:
    """Render every frame of `spin` into `folder` (frames, truth masks) with the lighting's
    flicker and drift, the sensor's noise and the detector's boxes, all drawn from the
    capture's generator in frame order; the truth poses in the capture's floor frame.
    `walks` (added to `sim` as `walker<k>`) cross the view; the truth counts per frame."""
    rng, sensor, detector = noise
    frames = len(spin.yaw)
    flicker = flicker_amplitude * smooth_noise(rng, frames, 5)[:, 0]
    drift = 0.08 * smooth_noise(rng, frames, frames // 3 + 1, dims=3)
    body = sim.robot_body(ROBOT)
    (folder / "truth" / "masks").mkdir(parents=True)
    sink = _Frames(folder, view.spec.fps, view.cam)
    recorded = _Recorded([], {}, video=sink.video, walkers=[])
    cut = 0
    try:
        for i in range(frames):
            pose = spin.pose(i)
            sim.set_robot_pose(ROBOT, pose)
            for k, walk in enumerate(walks):
                sim.set_walker_pose(f"walker{k}", walk.pose(i))
            nudge = (float(drift[i, 0]), float(drift[i, 1]), float(drift[i, 2]))
            light = sim.lit(1.0 + float(flicker[i]), nudge)
            frame = sim.render_frame(view.spec.name, light)
            mask = frame.segmentation == body
            if frame.hidden is not None:
                recorded.walkers.append(
                    {
                        "frame": i,
                        "walker_px": int((frame.segmentation == WALKER_LABEL).sum()),
                        "robot_hidden_px": int((frame.hidden & ~mask).sum()),
                    }
                )
            cut += int(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())
            cv2.imwrite(
                str(folder / "truth" / "masks" / f"{i:06d}.png"), mask.astype(np.uint8) * 255
            )
            sink.write(sensor.apply(frame.bgr, rng))
            box = detector.box(mask, rng)
            if box is not None:
                recorded.boxes[i] = box
            T_world_robot = pose_matrix(pose)
            recorded.poses.append(
                {
                    "frame": i,
                    "yaw_rad": float(spin.yaw[i] - spin.yaw[0]),
                    "T_cam_robot": (view.T_cam_world @ T_world_robot).tolist(),
                    "T_floor_robot": (T_floor_world @ T_world_robot).tolist(),
                }
            )
    finally:
        sink.close()
    if cut:
        log.warning("the robot is cut off by the image border in %d of %d frames", cut, frames)
    return recorded


def _write_truth(
    folder: Path,
    sim: SimWorld,
    view: _View,
    *,
    world_name: str,
    T_world_floor: Mat4,
    poses: list[dict[str, Any]],
) -> None:
    """`truth/`: the robot's poses, its true footprint and the true camera."""
    model = sim.robot_model(ROBOT)
    write_json(folder / "truth" / "poses.json", poses)
    write_json(
        folder / "truth" / "footprint.json",
        {
            "polygon_m": model.footprint.to_json(),
            "area_m2": model.footprint.area,
            "height_m": model.height_m,
            "robot": model.name,
            "urdf": str(model.urdf),
        },
    )
    write_json(
        folder / "truth" / "camera.json",
        {
            "K": view.cam.K.tolist(),
            "T_cam_world": view.T_cam_world.tolist(),
            "T_cam_floor": (view.T_cam_world @ T_world_floor).tolist(),
            "T_world_floor": T_world_floor.tolist(),
            "camera": view.cam.to_dict(),
            "world": world_name,
            "camera_name": view.spec.name,
        },
    )


def generate_capture(
    out: str | Path,
    *,
    robot: str = "husky",
    world: str | Path | WorldConfig | None = None,
    camera: str | None = None,
    frames: int = 150,
    spins: float = 1.0,
    seed: int = 0,
    placement: Placement | None = None,
    scale: str = "camera_height",
    sensor: SensorNoise | None = None,
    detector: DetectorNoise | None = None,
    walkers: int = 0,
) -> dict[str, Any]:
    """Write a simulated `nerfoot-capture/1` folder with `truth/`; returns a summary.

    `walkers` people cross the view during parts of the clip (`nerfoot.sim.walkers`),
    drawn from a generator of their own, so the rest of the capture is the same as
    without them; `truth/walkers.json` then says per frame how visible they are.
    """
    started = time.perf_counter()
    out = Path(out)
    check_replaceable(out, "capture.json")
    if frames < 2:
        raise InputError("need at least 2 frames", field="--frames")
    if spins <= 0:
        raise InputError("must be positive", field="--spins")
    if walkers < 0:
        raise InputError("must be >= 0", field="--walker")
    config, spec = world_camera(world, camera, placement)
    cam, T_cam_world = camera_from_spec(spec)
    rng = np.random.default_rng(seed)
    noise = (rng, sensor or SensorNoise(), detector or DetectorNoise())
    spot = spec.spin_spot
    start = Pose2D(spot.x, spot.y, math.radians(spot.yaw_deg))
    spin = Spin.make(rng, frames, spins, start)
    T_world_floor = pose_matrix(start)
    walks = plan_walks(
        np.random.default_rng([seed, WALKER_STREAM]),
        walkers,
        frames=frames,
        fps=spec.fps,
        camera_xy=spec.position_m[:2],
        spot_xy=(spot.x, spot.y),
        hfov_deg=spec.hfov_deg,
    )
    with SimWorld(config, robots={ROBOT: robot}, seed=seed) as sim, atomic_path(out) as tmp:
        sim.set_camera(spec.name, cam, T_cam_world)
        for k, walk in enumerate(walks):
            sim.add_walker(f"walker{k}", walk)
        view = _View(spec, cam, T_cam_world)
        recorded = _record(
            sim,
            view,
            spin,
            tmp,
            T_floor_world=np.asarray(np.linalg.inv(T_world_floor), dtype=np.float64),
            noise=noise,
            flicker_amplitude=config.lighting.flicker,
            walks=walks,
        )
        if walks:
            write_json(tmp / "truth" / "walkers.json", recorded.walkers)
        boxes = recorded.boxes
        write_boxes(tmp / "boxes.csv", boxes)
        facing = _facing_frame(spin, T_cam_world)
        cam_height = float(np.linalg.inv(T_cam_world)[2, 3])
        robot_length = float(np.ptp(sim.robot_model(ROBOT).footprint.points[:, 0]))
        write_capture_json(
            tmp,
            cam,
            spec.fps,
            video=VIDEO_NAME if recorded.video else None,
            frames=None if recorded.video else FRAMES_PATTERN,
            camera_height_m=cam_height if scale == "camera_height" else None,
            robot_length_m=robot_length if scale != "camera_height" else None,
            facing_camera_frame=facing,
        )
        _write_truth(
            tmp,
            sim,
            view,
            world_name=config.name,
            T_world_floor=T_world_floor,
            poses=recorded.poses,
        )
    summary = {
        "out": str(out),
        "frames": frames,
        "boxes": len(boxes),
        "video": VIDEO_NAME if recorded.video else FRAMES_PATTERN,
        "facing_camera_frame": facing,
        "camera_height_m": cam_height,
        **({"walker_frames": sum(w["walker_px"] > 0 for w in recorded.walkers)} if walks else {}),
        "seconds": time.perf_counter() - started,
    }
    log.info(
        "capture %s: %d frames, %d boxes in %.1f s", out, frames, len(boxes), summary["seconds"]
    )
    return summary
