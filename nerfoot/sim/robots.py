"""Robots from URDF, and their ground-truth footprint seen from straight above.

The footprint is measured, not assumed: the robot is rendered alone from 1 km above with a
telephoto lens (1 mm per pixel, parallax < 0.05 %), so every visual part counts, wheels,
bumpers and overhangs included, whatever meshes or primitives the URDF uses. The outline
of the silhouette, with slots narrower than `GAP_M` closed, is the footprint, in the SPEC
robot frame: origin on the floor under the URDF root link's origin (the spin axis), x
forward, y left.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import pybullet_data
from shapely.geometry import MultiPoint, Polygon

from nerfoot.errors import InputError
from nerfoot.geometry import Camera, Footprint, Pose2D, image_to_floor, look_at
from nerfoot.geometry.polygon import FOOTPRINT_GAP_M, close_gaps
from nerfoot.geometry.types import Mat4
from nerfoot.sim.bullet import p
from nerfoot.sim.quiet import c_output_to_log
from nerfoot.sim.render import Light, projection_matrix, render, view_matrix
from nerfoot.sim.urdf_textures import paint_textures

log = logging.getLogger(__name__)

BUILTIN = {"husky": "husky/husky.urdf"}
"""Robot names that `--robot` accepts besides a path to a URDF file."""

_DISTANCE_M = 1000.0
_PIXEL_M = 0.001
_COARSE_PIXEL_M = 0.005
_COARSE_SIZE = 800
_MAX_PIXELS = 2400
GAP_M = FOOTPRINT_GAP_M
"""Gaps narrower than this between parts seen from above count as part of the footprint
(the Husky's 17 mm wheel-to-chassis and 10 mm bumper-to-wheel slits; the concavity between
a side's two wheels stays: a wider closing would round its corners onto the floor)."""


@dataclass(frozen=True)
class WheelJoint:
    """A wheel joint to turn while the robot spins: angle = `factor` * yaw."""

    index: int
    factor: float


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A robot ready to place in a world: its URDF, truth footprint and how it stands."""

    name: str
    urdf: Path
    footprint: Footprint
    height_m: float
    ground_offset_m: float
    """Height of the URDF root above the floor when the robot's lowest point touches it."""
    wheels: tuple[WheelJoint, ...]


def resolve_urdf(robot: str) -> tuple[str, Path]:
    """`husky` or a path to a .urdf file, to (name, URDF path); InputError if neither."""
    if robot in BUILTIN:
        return robot, Path(pybullet_data.getDataPath()) / BUILTIN[robot]
    path = Path(robot)
    if path.suffix.lower() != ".urdf":
        raise InputError(f"expected one of {sorted(BUILTIN)} or a .urdf file", field="--robot")
    if not path.is_file():
        raise InputError("URDF file is missing", path=path, field="--robot")
    return path.stem, path.resolve()


def load_body(client: int, urdf: Path, position: tuple[float, float, float] = (0, 0, 0)) -> int:
    """Load a URDF into a pybullet client as a fixed, kinematic body, with the textures its
    materials name."""
    try:
        with c_output_to_log():
            body = int(
                p.loadURDF(
                    str(urdf), basePosition=position, useFixedBase=True, physicsClientId=client
                )
            )
    except p.error as exc:
        raise InputError(f"pybullet cannot load this URDF ({exc})", path=urdf) from None
    painted = paint_textures(client, body, urdf)
    if painted:
        log.info("%s: %d visuals painted with their URDF textures", urdf.name, painted)
    return body


def place_body(client: int, body: int, model: RobotModel, pose: Pose2D) -> None:
    """Stand the robot's body on the floor at `pose` (its client's frame); wheels turn with yaw."""
    quat = p.getQuaternionFromEuler((0.0, 0.0, pose.yaw))
    p.resetBasePositionAndOrientation(
        body, (pose.x, pose.y, model.ground_offset_m), quat, physicsClientId=client
    )
    for wheel in model.wheels:
        p.resetJointState(body, wheel.index, wheel.factor * pose.yaw, physicsClientId=client)


def top_camera(
    center: tuple[float, float], pixel_m: float, size: int, z_sign: float
) -> tuple[Camera, Mat4]:
    """A telephoto camera 1 km above (z_sign 1) or below (-1) `center`, `pixel_m` per pixel."""
    f = _DISTANCE_M / pixel_m
    camera = Camera(size, size, f, f, (size - 1) / 2.0, (size - 1) / 2.0)
    eye = (center[0], center[1], z_sign * _DISTANCE_M)
    T = look_at(eye, (center[0], center[1], 0.0), up=(1.0, 0.0, 0.0))
    return camera, T


def _silhouette(
    client: int, body: int, center: tuple[float, float], pixel_m: float, size: int, *, z_sign: float
) -> tuple[npt.NDArray[np.bool_], Camera, Mat4]:
    camera, T = top_camera(center, pixel_m, size, z_sign)
    frame = render(client, camera, T, Light(), near=_DISTANCE_M - 10.0, far=_DISTANCE_M + 10.0)
    return frame.segmentation == body, camera, T


def _extent(
    mask: npt.NDArray[np.bool_], camera: Camera, T: Mat4
) -> tuple[float, float, float, float]:
    ys, xs = np.nonzero(mask)
    corners = np.array([[xs.min(), ys.min()], [xs.max(), ys.max()]], dtype=np.float64)
    xy = image_to_floor(camera, T, corners)
    return (
        float(xy[:, 0].min()),
        float(xy[:, 0].max()),
        float(xy[:, 1].min()),
        float(xy[:, 1].max()),
    )


def silhouette_outline(
    mask: npt.NDArray[np.bool_], camera: Camera, T: Mat4, pixel_m: float
) -> Footprint:
    """The footprint outlined by a top-view mask seen by `top_camera` (slots < GAP_M closed)."""
    # Close slots narrower than GAP_M (between wheels and chassis, under bumper mounts): the
    # outline a planner can use, and one that does not flip with a pixel (the Husky's
    # 17 mm slits are 4 pixels narrower than the closing disc).
    m = close_gaps(mask, GAP_M / pixel_m).astype(np.uint8) * 255
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if len(contours) > 1:
        log.warning(
            "robot silhouette has %d separate parts; using their convex hull", len(contours)
        )
        pts = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(np.float64)
        hull = MultiPoint(image_to_floor(camera, T, pts)).convex_hull
        poly = hull.buffer(pixel_m / 2.0, join_style="mitre")
    else:
        xy = image_to_floor(camera, T, contours[0].reshape(-1, 2).astype(np.float64))
        # Contours run through the centres of the edge pixels: grow by half a pixel.
        poly = Polygon(xy).buffer(0).buffer(pixel_m / 2.0, join_style="mitre")
    poly = poly.simplify(pixel_m / 2.0)
    if not isinstance(poly, Polygon):
        poly = max(poly.geoms, key=lambda g: g.area)
    return Footprint(np.asarray(poly.exterior.coords)[:-1])


def _depth_extreme(client: int, body: int, center: tuple[float, float], z_sign: float) -> float:
    """Highest (z_sign = 1) or lowest (-1) point of the body, from a depth render."""
    near, far = _DISTANCE_M - 10.0, _DISTANCE_M + 10.0
    camera, T = top_camera(center, _COARSE_PIXEL_M, _COARSE_SIZE, z_sign)
    _, _, _, depth, seg = p.getCameraImage(
        camera.width,
        camera.height,
        viewMatrix=view_matrix(T),
        projectionMatrix=projection_matrix(camera, near, far),
        renderer=p.ER_TINY_RENDERER,
        physicsClientId=client,
    )
    d = np.asarray(depth, dtype=np.float64).reshape(camera.height, camera.width)
    hit = np.asarray(seg).reshape(camera.height, camera.width) == body
    dist = far * near / (far - (far - near) * d[hit])
    return z_sign * (_DISTANCE_M - float(dist.min()))


def _wheels(client: int, body: int, ground_offset: float) -> tuple[WheelJoint, ...]:
    wheels = []
    for j in range(p.getNumJoints(body, physicsClientId=client)):
        info = p.getJointInfo(body, j, physicsClientId=client)
        name, kind, axis = info[1].decode(), info[2], info[13]
        if "wheel" not in name or kind != p.JOINT_REVOLUTE:
            continue
        state = p.getLinkState(body, j, physicsClientId=client)
        radius = float(state[4][2]) + ground_offset
        if radius <= 0.01 or abs(axis[1]) < 0.9:
            continue
        # Spinning in place at rate w, a wheel at lateral offset y rolls forward at -w * y.
        wheels.append(WheelJoint(j, -float(state[4][1]) / radius * float(np.sign(axis[1]))))
    return tuple(wheels)


@lru_cache(maxsize=8)
def _measure(name: str, urdf: Path, mtime: float) -> RobotModel:
    del mtime  # part of the cache key: a changed URDF is measured again
    client = p.connect(p.DIRECT)
    try:
        body = load_body(client, urdf)
        center = (0.0, 0.0)
        pixel, size = _COARSE_PIXEL_M, _COARSE_SIZE
        for _ in range(4):  # grow the coarse view until the whole robot fits
            mask, cam, T = _silhouette(client, body, center, pixel, size, z_sign=1.0)
            if not mask.any():
                raise InputError("robot has no visible geometry", path=urdf)
            border = mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any()
            if not border:
                break
            pixel *= 2.0
        x0, x1, y0, y1 = _extent(mask, cam, T)
        center = ((x0 + x1) / 2.0, (y0 + y1) / 2.0)
        span = max(x1 - x0, y1 - y0) + 4.0 * pixel + 2.0 * GAP_M
        fine_pixel = max(_PIXEL_M, span / _MAX_PIXELS)
        fine_size = int(np.ceil(span / fine_pixel)) + 8
        mask, cam, T = _silhouette(client, body, center, fine_pixel, fine_size, z_sign=1.0)
        footprint = silhouette_outline(mask, cam, T, fine_pixel)
        top = _depth_extreme(client, body, center, 1.0)
        bottom = _depth_extreme(client, body, center, -1.0)
        wheels = _wheels(client, body, -bottom)
    finally:
        p.disconnect(client)
    model = RobotModel(
        name=name,
        urdf=urdf,
        footprint=footprint,
        height_m=top - bottom,
        ground_offset_m=-bottom,
        wheels=wheels,
    )
    log.info(
        "robot %s: footprint %.3f m2, %d vertices, height %.3f m, %d wheels",
        name,
        footprint.area,
        len(footprint.points),
        model.height_m,
        len(wheels),
    )
    return model


def robot_model(robot: str) -> RobotModel:
    """The robot named `robot` (`husky` or a URDF path), measured once per process."""
    name, urdf = resolve_urdf(robot)
    return _measure(name, urdf, urdf.stat().st_mtime)
