"""A live simulated room with CCTV cameras and robots: pybullet DIRECT, CPU renderer.

Frames. The *world frame* is the world file's: z = 0 on the floor, x/y as its corners.
Each camera has a *floor frame* (SPEC): z = 0 on the floor, origin at the camera's
`spin_spot` (where the robot spins for that camera's calibration capture), x along the
spot's heading, which is the robot's heading at the capture's first frame. A bundle
trained on that capture reports `T_cam_floor` in this floor frame; `T_world_floor(name)`
relates the two. Poses and polygons default to the world frame; pass `frame=<camera>`
to give or get them in a camera's floor frame.
"""

from __future__ import annotations

import logging
import math
import shutil
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry import MultiPoint, MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from drivers.closing import Closing
from nerfoot.errors import InputError
from nerfoot.geometry import (
    Camera,
    Footprint,
    Pose2D,
    apply,
    invert,
    look_at,
    make_transform,
    rot_z,
)
from nerfoot.geometry.floor import image_to_floor, pixel_rays
from nerfoot.geometry.polygon import rasterize
from nerfoot.geometry.types import Mat4
from nerfoot.sim.bullet import p
from nerfoot.sim.config import CameraSpec, Furniture, Surface, WorldConfig, load_world_config
from nerfoot.sim.lens import LensWarp
from nerfoot.sim.render import NEAR_M, Frame, Light, render
from nerfoot.sim.robots import RobotModel, load_body, place_body, robot_model
from nerfoot.sim.textures import write_texture
from nerfoot.sim.walkers import HEIGHT_M, WALKER_LABEL, WIDTH_M, Walk

log = logging.getLogger(__name__)

_FAR_FLOOR_M = 60.0
_BORDER_SAMPLES = 48
_WINDOW_MARGIN_PX = 16  # > 3 sigma of the shadow blur: no seam at the window edge
_SHADOW_BLUR_PX = 4.0
_MIN_LIGHT_Z = 0.2
_AWAY_M = -100.0
"""Height a walker out of view is parked at: under the floor, behind the camera's near plane."""


@dataclass
class _Robot:
    model: RobotModel
    body: int
    pose: Pose2D


def camera_from_spec(spec: CameraSpec) -> tuple[Camera, Mat4]:
    """Intrinsics (square pixels, centred principal point) and `T_cam_world` of a camera."""
    camera = replace(
        Camera.from_hfov(spec.width, spec.height, spec.hfov_deg),
        dist=spec.dist,
        model="opencv" if any(spec.dist) else "pinhole",
    )
    return camera, look_at(spec.position_m, spec.target_m)


def pose_matrix(pose: Pose2D) -> Mat4:
    """The 4x4 transform of a floor pose (robot frame to the pose's frame)."""
    return make_transform(rot_z(pose.yaw), (pose.x, pose.y, 0.0))


def transform_pose(T: Mat4, pose: Pose2D) -> Pose2D:
    """`pose` carried by the rigid transform `T`: a camera's `T_world_floor` takes its floor
    poses to the world, its inverse brings world poses into that floor frame."""
    return _pose_of(T @ pose_matrix(pose))


def _quad(
    client: int,
    corners: npt.NDArray[np.float64],
    uvs: npt.NDArray[np.float64],
    normal: npt.NDArray[np.float64],
    texture: int,
) -> int:
    # The renderer culls back faces: wind the triangles so they face along `normal`.
    facing = np.cross(corners[1] - corners[0], corners[2] - corners[0]) @ normal
    indices = [0, 1, 2, 0, 2, 3] if facing > 0 else [0, 2, 1, 0, 3, 2]
    shape = p.createVisualShape(
        p.GEOM_MESH,
        vertices=corners.tolist(),
        indices=indices,
        uvs=uvs.tolist(),
        normals=[normal.tolist()] * 4,
        physicsClientId=client,
    )
    body = int(p.createMultiBody(0, -1, shape, physicsClientId=client))
    p.changeVisualShape(
        body, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1], physicsClientId=client
    )
    return body


def furniture_boxes(
    item: Furniture,
) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """(centre, half extents) of each box of a piece, in its own frame (z up from the floor)."""
    L, D, H = item.size_m
    if item.kind == "box":
        return [((0.0, 0.0, H / 2), (L / 2, D / 2, H / 2))]
    if item.kind == "table":
        top, leg = 0.04, 0.05
        boxes = [((0.0, 0.0, H - top / 2), (L / 2, D / 2, top / 2))]
        for sx in (-1, 1):
            for sy in (-1, 1):
                c = (sx * (L / 2 - leg), sy * (D / 2 - leg), (H - top) / 2)
                boxes.append((c, (leg / 2, leg / 2, (H - top) / 2)))
        return boxes
    board = 0.025
    boxes = [((sx * (L / 2 - board / 2), 0.0, H / 2), (board / 2, D / 2, H / 2)) for sx in (-1, 1)]
    boxes.append(((0.0, -D / 2 + board / 2, H / 2), (L / 2, board / 2, H / 2)))
    for k in range(5):
        z = board / 2 + k * (H - board) / 4
        boxes.append(((0.0, 0.0, z), (L / 2 - board, D / 2, board / 2)))
    return boxes


class SimWorld(Closing):
    """A room, its cameras and robots in one pybullet DIRECT client (use as a context manager)."""

    def __init__(
        self,
        config: WorldConfig,
        robots: Mapping[str, str] | None = None,
        seed: int = 0,
    ) -> None:
        self.config = config
        self.seed = seed
        self.light = Light(
            direction=config.lighting.direction,
            color=config.lighting.color,
            ambient=config.lighting.ambient,
            diffuse=config.lighting.diffuse,
            specular=config.lighting.specular,
        )
        # The static room and the robots live in two clients: the room is rendered once per
        # camera and the robots, rendered in a window around them, are composited over it by
        # depth (exact occlusion, ~5x faster than rendering the whole room every frame).
        self._client = int(p.connect(p.DIRECT))
        self._actors = int(p.connect(p.DIRECT))
        self._backgrounds: dict[str, Frame] = {}
        self._texture_dir = Path(tempfile.mkdtemp(prefix="nerfoot-tex-"))
        self._textures: dict[tuple[str, tuple[float, float, float]], int] = {}
        self._cameras: dict[str, tuple[Camera, Mat4]] = {}
        self._warps: dict[str, LensWarp] = {}
        self._robots: dict[str, _Robot] = {}
        self._walkers_client = -1
        """pybullet client of the walkers, connected with the first (composited like robots)"""
        self._walkers: dict[str, tuple[int, Pose2D | None]] = {}
        try:
            self._build_room()
            for spec in config.cameras:
                self.set_camera(spec.name, *camera_from_spec(spec))
            for name, robot in (robots or {}).items():
                self.add_robot(name, robot)
        except BaseException:
            self.close()
            raise

    @classmethod
    def load(
        cls,
        path: str | Path | None = None,
        robots: Mapping[str, str] | None = None,
        seed: int = 0,
    ) -> SimWorld:
        """A world from a TOML file (the shipped default when `path` is None)."""
        return cls(load_world_config(path), robots=robots, seed=seed)

    # ------------------------------------------------------------------ building
    def _texture(self, surface: Surface) -> int:
        key = (surface.texture, surface.color)
        if key not in self._textures:
            seed = self.seed * 1000 + len(self._textures)
            path = write_texture(self._texture_dir, surface.texture, surface.color, seed)
            self._textures[key] = int(p.loadTexture(str(path), physicsClientId=self._client))
        return self._textures[key]

    def _build_room(self) -> None:
        room = self.config.room
        corners = np.asarray(room.corners_m, dtype=np.float64)
        x0, y0 = corners.min(axis=0)
        x1, y1 = corners.max(axis=0)
        rect = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        tile = room.floor.tile_m
        bodies = [
            _quad(
                self._client,
                np.column_stack([rect, np.full(4, z)]),
                rect / tile,
                np.asarray(normal),
                self._texture(surface),
            )
            for z, surface, normal in (
                (0.0, room.floor, (0.0, 0.0, 1.0)),
                (room.wall_height_m, room.walls, (0.0, 0.0, -1.0)),
            )
        ]
        self._floor_body = bodies[0]
        """the floor's pybullet body: its id marks floor pixels in segmentation buffers"""
        poly = Polygon(corners)
        if not poly.exterior.is_ccw:
            corners = corners[::-1]
        wall_tex = self._texture(room.walls)
        for i in range(len(corners)):
            a, b = corners[i], corners[(i + 1) % len(corners)]
            length = float(np.linalg.norm(b - a))
            edge = (b - a) / length
            inward = np.array([-edge[1], edge[0], 0.0])
            h = room.wall_height_m
            quad = np.array([[*a, 0.0], [*b, 0.0], [*b, h], [*a, h]])
            uvs = np.array([[0, 0], [length, 0], [length, h], [0, h]]) / room.walls.tile_m
            _quad(self._client, quad, uvs, inward, wall_tex)
        for item in self.config.furniture:
            self._add_furniture(item)

    def _add_furniture(self, item: Furniture) -> None:
        boxes = furniture_boxes(item)
        shape = p.createVisualShapeArray(
            shapeTypes=[p.GEOM_BOX] * len(boxes),
            halfExtents=[list(h) for _, h in boxes],
            visualFramePositions=[list(c) for c, _ in boxes],
            rgbaColors=[[*item.color, 1.0]] * len(boxes),
            physicsClientId=self._client,
        )
        orientation = p.getQuaternionFromEuler((0.0, 0.0, math.radians(item.yaw_deg)))
        body = int(
            p.createMultiBody(
                0,
                -1,
                shape,
                basePosition=(*item.position_m, 0.0),
                baseOrientation=orientation,
                physicsClientId=self._client,
            )
        )
        if item.texture != "plain":
            surface = Surface(texture=item.texture, color=(1.0, 1.0, 1.0), tile_m=1.0)
            p.changeVisualShape(
                body, -1, textureUniqueId=self._texture(surface), physicsClientId=self._client
            )

    # ------------------------------------------------------------------ cameras
    @property
    def cameras(self) -> dict[str, tuple[Camera, Mat4]]:
        """Every camera by name: (intrinsics, `T_cam_world`)."""
        return dict(self._cameras)

    def set_camera(self, name: str, camera: Camera, T_cam_world: Mat4) -> None:
        """Add a camera, or move/replace the one called `name`."""
        self._cameras[name] = (camera, np.asarray(T_cam_world, dtype=np.float64))
        self._warps[name] = LensWarp.for_camera(camera)
        self._backgrounds.pop(name, None)

    def _camera(self, name: str) -> tuple[Camera, Mat4]:
        if name not in self._cameras:
            raise InputError(
                f"no camera {name!r}; the world has {sorted(self._cameras)}", field="camera"
            )
        return self._cameras[name]

    def T_world_floor(self, camera_name: str) -> Mat4:
        """The floor frame of camera `camera_name` in the world frame (its spin spot)."""
        spot = self.config.camera(camera_name).spin_spot
        return pose_matrix(Pose2D(spot.x, spot.y, math.radians(spot.yaw_deg)))

    def T_cam_floor(self, camera_name: str) -> Mat4:
        """Camera pose over its own floor frame (what a trained bundle estimates)."""
        _, T_cam_world = self._camera(camera_name)
        return T_cam_world @ self.T_world_floor(camera_name)

    # ------------------------------------------------------------------ floor
    def free_space(self) -> BaseGeometry:
        """The floor not covered by furniture (world frame): room polygon minus furniture."""
        room = Polygon(self.config.room.corners_m)
        pieces = []
        for item in self.config.furniture:
            L, D, _ = item.size_m
            rect = Footprint.rectangle(-L / 2, L / 2, -D / 2, D / 2)
            pose = Pose2D(item.position_m[0], item.position_m[1], math.radians(item.yaw_deg))
            pieces.append(Polygon(rect.at(pose)))
        return room.difference(shapely.union_all(pieces)) if pieces else room

    def view_region(self, camera_name: str) -> Polygon:
        """The floor a camera sees (world frame), cut off at the horizon and 60 m away."""
        camera, T_cam_world = self._camera(camera_name)
        n = _BORDER_SAMPLES
        w, h = camera.width - 1.0, camera.height - 1.0
        t = np.linspace(0.0, 1.0, n, endpoint=False)
        border = np.concatenate(
            [
                np.stack([t * w, np.zeros(n)], 1),
                np.stack([np.full(n, w), t * h], 1),
                np.stack([w - t * w, np.full(n, h)], 1),
                np.stack([np.zeros(n), h - t * h], 1),
            ]
        )
        origins, dirs = pixel_rays(camera, T_cam_world, border)
        pts = []
        for o, d in zip(origins, dirs, strict=True):
            s = -o[2] / d[2] if d[2] < -1e-9 else math.inf
            horizontal = d[:2] / max(float(np.linalg.norm(d[:2])), 1e-12)
            reach = min(s * float(np.linalg.norm(d[:2])), _FAR_FLOOR_M)
            pts.append(o[:2] + horizontal * reach)
        return Polygon(np.asarray(pts)).buffer(0)

    def drivable_floor(self, camera_name: str, frame: str = "floor") -> list[Polygon]:
        """Free floor in view of a camera, as polygons (holes around furniture kept).

        `frame="floor"` (default) gives them in the camera's floor frame, the frame of a
        bundle trained on that camera's capture; `frame="world"` in the world frame.
        """
        region = self.free_space().intersection(self.view_region(camera_name))
        if frame == "floor":
            T = invert(self.T_world_floor(camera_name))
            m = [T[0, 0], T[0, 1], T[1, 0], T[1, 1], T[0, 3], T[1, 3]]
            region = shapely.affinity.affine_transform(region, m)
        elif frame != "world":
            raise ValueError(f"frame must be 'floor' or 'world', not {frame!r}")
        polys = list(region.geoms) if isinstance(region, MultiPolygon) else [region]
        return [g for g in polys if isinstance(g, Polygon) and g.area > 1e-6]

    def drivable_mask(self, camera_name: str) -> npt.NDArray[np.uint8]:
        """The drivable floor as the camera sees it: uint8 image, 255 = free floor.

        Per pixel (lens distortion included): the pixel shows the floor (the empty room's
        render has the floor there, not furniture or a wall in front of it) and its ray
        meets the floor on free space. This is what an integrator paints over a camera
        picture: floor hidden behind furniture is not drivable, since nothing there can be
        seen (a robot there would have no track), and a tall cabinet's face in the image is
        not floor, which the box controller's image check relies on.
        """
        camera, T_cam_world = self._camera(camera_name)
        vs, us = np.mgrid[0 : camera.height, 0 : camera.width]
        uv = np.stack([us.ravel(), vs.ravel()], axis=1).astype(np.float64)
        xy = image_to_floor(camera, T_cam_world, uv)
        ok = np.all(np.isfinite(xy), axis=1)
        inside = np.zeros(len(uv), dtype=bool)
        inside[ok] = shapely.contains_xy(self.free_space(), xy[ok, 0], xy[ok, 1])
        labels = self._warps[camera_name].labels(self._background(camera_name).segmentation)
        seen = inside.reshape(camera.height, camera.width) & (labels == self._floor_body)
        mask: npt.NDArray[np.uint8] = (seen * 255).astype(np.uint8)
        return mask

    # ------------------------------------------------------------------ robots
    def add_robot(self, name: str, robot: str) -> RobotModel:
        """Place robot `robot` (`husky` or a URDF path) in the room, at the origin."""
        model = robot_model(robot)
        body = load_body(self._actors, model.urdf, (0.0, 0.0, model.ground_offset_m))
        self._robots[name] = _Robot(model, body, Pose2D(0.0, 0.0, 0.0))
        return model

    @property
    def robot_names(self) -> list[str]:
        """The robots in the room, in the order they were added."""
        return list(self._robots)

    def _robot(self, name: str) -> _Robot:
        if name not in self._robots:
            raise InputError(
                f"no robot {name!r}; the world has {sorted(self._robots)}", field="robot"
            )
        return self._robots[name]

    def robot_model(self, name: str) -> RobotModel:
        """The robot's model (URDF, truth footprint, height)."""
        return self._robot(name).model

    def robot_footprint(self, name: str) -> Footprint:
        """The robot's truth footprint (SPEC robot frame)."""
        return self._robot(name).model.footprint

    def robot_body(self, name: str) -> int:
        """The robot's pybullet body id (its value in segmentation buffers)."""
        return self._robot(name).body

    def robot_pose(self, name: str, frame: str | None = None) -> Pose2D:
        """Where the robot is: world frame, or camera `frame`'s floor frame."""
        pose = self._robot(name).pose
        if frame is None:
            return pose
        return transform_pose(invert(self.T_world_floor(frame)), pose)

    def set_robot_pose(self, name: str, pose: Pose2D, frame: str | None = None) -> None:
        """Move the robot (world frame, or camera `frame`'s floor frame); wheels turn with yaw."""
        robot = self._robot(name)
        if frame is not None:
            pose = transform_pose(self.T_world_floor(frame), pose)
        place_body(self._actors, robot.body, robot.model, pose)
        robot.pose = pose

    def T_world_robot(self, name: str) -> Mat4:
        """The robot frame (on the floor under its spin axis) in the world frame."""
        return pose_matrix(self._robot(name).pose)

    # ------------------------------------------------------------------ walkers
    def add_walker(self, name: str, walk: Walk) -> None:
        """Add a walker (people crossing a capture), its look from `walk`; out of the
        room until `set_walker_pose` places it."""
        if self._walkers_client < 0:
            self._walkers_client = int(p.connect(p.DIRECT))
        parts = walk.boxes()
        shape = p.createVisualShapeArray(
            shapeTypes=[p.GEOM_BOX] * len(parts),
            halfExtents=[list(h) for _, h, _ in parts],
            visualFramePositions=[list(c) for c, _, _ in parts],
            rgbaColors=[[*rgb, 1.0] for _, _, rgb in parts],
            physicsClientId=self._walkers_client,
        )
        body = int(p.createMultiBody(0, -1, shape, physicsClientId=self._walkers_client))
        self._walkers[name] = (body, None)
        self.set_walker_pose(name, None)

    def set_walker_pose(self, name: str, pose: Pose2D | None) -> None:
        """Stand walker `name` at `pose` (world frame), or take it out of view (None)."""
        body, _ = self._walkers[name]
        where = (pose.x, pose.y, 0.0) if pose is not None else (0.0, 0.0, _AWAY_M)
        quat = p.getQuaternionFromEuler((0.0, 0.0, pose.yaw if pose is not None else 0.0))
        p.resetBasePositionAndOrientation(body, where, quat, physicsClientId=self._walkers_client)
        self._walkers[name] = (body, pose)

    # ------------------------------------------------------------------ rendering
    def _background(self, camera_name: str) -> Frame:
        if camera_name not in self._backgrounds:
            _, T_cam_world = self._camera(camera_name)
            camera = self._warps[camera_name].render_camera
            self._backgrounds[camera_name] = render(self._client, camera, T_cam_world, self.light)
        return self._backgrounds[camera_name]

    def _robot_window(
        self, camera: Camera, T_cam_world: Mat4, light: Light
    ) -> tuple[int, int, int, int]:
        """Pixel window (u0, v0, u1, v1) holding every robot and its shadow; all if unsure."""
        pts = []
        d = np.asarray(light.direction, dtype=np.float64)
        for robot in self._robots.values():
            box = robot.model.footprint.bounding_box().at(robot.pose)
            cast = box - robot.model.height_m * d[:2] / max(d[2], _MIN_LIGHT_Z)
            for xy, z in ((box, 0.0), (box, robot.model.height_m), (cast, 0.0)):
                pts.append(np.column_stack([xy, np.full(len(xy), z)]))
        if not pts:
            return (0, 0, 0, 0)
        px = camera.project_from(T_cam_world, np.concatenate(pts))
        if not np.all(np.isfinite(px)):
            return (0, 0, camera.width, camera.height)
        u0, v0 = np.floor(px.min(axis=0)).astype(int) - _WINDOW_MARGIN_PX
        u1, v1 = np.ceil(px.max(axis=0)).astype(int) + _WINDOW_MARGIN_PX
        return (
            int(np.clip(u0, 0, camera.width)),
            int(np.clip(v0, 0, camera.height)),
            int(np.clip(u1, 0, camera.width)),
            int(np.clip(v1, 0, camera.height)),
        )

    def _shadow(self, camera: Camera, T_cam_world: Mat4, light: Light) -> npt.NDArray[np.float32]:
        """Soft shadow factor per pixel (1 = lit): each robot's box cast along the light."""
        strength = self.config.lighting.shadows
        shade = np.zeros((camera.height, camera.width), np.float32)
        d = np.asarray(light.direction, dtype=np.float64)
        for robot in self._robots.values():
            base = robot.model.footprint.at(robot.pose)
            cast = base - robot.model.height_m * d[:2] / max(d[2], _MIN_LIGHT_Z)
            hull = MultiPoint(np.concatenate([base, cast])).convex_hull
            px = camera.project_from(
                T_cam_world,
                np.column_stack(
                    [np.asarray(hull.exterior.coords), np.zeros(len(hull.exterior.coords))]
                ),
            )
            shade = np.maximum(shade, rasterize(px, camera.width, camera.height).astype(np.float32))
        soft = np.asarray(cv2.GaussianBlur(shade / 255.0, (0, 0), _SHADOW_BLUR_PX), np.float32)
        factor: npt.NDArray[np.float32] = 1.0 - strength * soft
        return factor

    def render_frame(self, camera_name: str, light: Light | None = None) -> Frame:
        """Colour image, segmentation and depth of a camera, lens distortion applied.

        Robots' pixels in `segmentation` hold `robot_body(name)`, walkers' `WALKER_LABEL`;
        everything else is -1. With walkers in the world, `hidden` marks the robot pixels
        they hide.
        """
        light = light or self.light
        _, T_cam_world = self._camera(camera_name)
        warp = self._warps[camera_name]
        camera = warp.render_camera
        bg = self._background(camera_name)
        out = bg.bgr.copy()
        seg = np.full(bg.segmentation.shape, -1, np.int32)
        depth = bg.depth.copy()
        u0, v0, u1, v1 = self._robot_window(camera, T_cam_world, light)
        if u1 > u0 and v1 > v0:
            # Everything a robot changes (its pixels, its shadow) lies in this window.
            window = camera.crop(u0, v0, u1 - u0, v1 - v0)
            sub = (slice(v0, v1), slice(u0, u1))
            region = out[sub].astype(np.float32)
            if self.config.lighting.shadows > 0:
                region *= self._shadow(window, T_cam_world, light)[:, :, None]
            _overlay(render(self._actors, window, T_cam_world, light), region, seg[sub], depth[sub])
            out[sub] = np.clip(region + 0.5, 0, 255).astype(np.uint8)
        hidden = self._walk_over(camera, T_cam_world, light, out=out, seg=seg, depth=depth)
        if light.gain != 1.0:
            out = np.asarray(cv2.convertScaleAbs(out, alpha=light.gain), dtype=np.uint8)
        return Frame(
            bgr=warp.image(out),
            segmentation=warp.labels(seg),
            depth=warp.depth(depth),
            hidden=None if hidden is None else warp.labels(hidden.astype(np.int32)) > 0,
        )

    def _walk_over(
        self,
        camera: Camera,
        T_cam_world: Mat4,
        light: Light,
        *,
        out: npt.NDArray[np.uint8],
        seg: npt.NDArray[np.int32],
        depth: npt.NDArray[np.float32],
    ) -> npt.NDArray[np.bool_] | None:
        """Composite the walkers over a rendered view (in place, by depth, no shadows);
        the robot pixels they hide, or None when the world has none."""
        if not self._walkers:
            return None
        hidden = np.zeros(seg.shape, bool)
        u0, v0, u1, v1 = self._walker_window(camera, T_cam_world)
        if u1 > u0 and v1 > v0:
            window = camera.crop(u0, v0, u1 - u0, v1 - v0)
            sub = (slice(v0, v1), slice(u0, u1))
            robot = seg[sub] >= 0
            fg = render(self._walkers_client, window, T_cam_world, light)
            near = _overlay(fg, out[sub], seg[sub], depth[sub], label=WALKER_LABEL)
            hidden[sub] = near & robot
        return hidden

    def _walker_window(self, camera: Camera, T_cam_world: Mat4) -> tuple[int, int, int, int]:
        """Pixel window (u0, v0, u1, v1) holding every walker in view; all if unsure."""
        pts = []
        for _, pose in self._walkers.values():
            if pose is None:
                continue
            box = Footprint.rectangle(-WIDTH_M, WIDTH_M, -WIDTH_M, WIDTH_M).at(pose)
            for z in (0.0, HEIGHT_M):
                pts.append(np.column_stack([box, np.full(len(box), z)]))
        if not pts:
            return (0, 0, 0, 0)
        corners = np.concatenate(pts)
        in_front = apply(T_cam_world, corners)[:, 2] > NEAR_M
        if not in_front.any():
            return (0, 0, 0, 0)
        px = camera.project_from(T_cam_world, corners)
        if not in_front.all() or not np.all(np.isfinite(px)):
            return (0, 0, camera.width, camera.height)
        u0, v0 = np.floor(px.min(axis=0)).astype(int) - 1
        u1, v1 = np.ceil(px.max(axis=0)).astype(int) + 2
        return (
            int(np.clip(u0, 0, camera.width)),
            int(np.clip(v0, 0, camera.height)),
            int(np.clip(u1, 0, camera.width)),
            int(np.clip(v1, 0, camera.height)),
        )

    def render(self, camera_name: str, light: Light | None = None) -> npt.NDArray[np.uint8]:
        """What camera `camera_name` sees now, BGR uint8 (noise-free)."""
        return self.render_frame(camera_name, light).bgr

    def lit(self, brightness: float, direction_jitter: tuple[float, float, float]) -> Light:
        """The world's light, `brightness` times as bright, direction nudged (robots only)."""
        d = tuple(a + b for a, b in zip(self.light.direction, direction_jitter, strict=True))
        return replace(self.light, direction=(d[0], d[1], d[2]), gain=brightness)

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Disconnect pybullet and remove the texture files (idempotent)."""
        for client in (self._client, self._actors, self._walkers_client):
            if client >= 0:
                p.disconnect(client)
        self._client = self._actors = self._walkers_client = -1
        shutil.rmtree(self._texture_dir, ignore_errors=True)


def _overlay(
    fg: Frame,
    region: npt.NDArray[np.float32] | npt.NDArray[np.uint8],
    seg: npt.NDArray[np.int32],
    depth: npt.NDArray[np.float32],
    label: int | None = None,
) -> npt.NDArray[np.bool_]:
    """Paste a window's render over the view's window where it is nearer (in place);
    `label` marks its pixels in `seg` instead of its own ids. Returns where it was pasted."""
    near: npt.NDArray[np.bool_] = (fg.segmentation >= 0) & (fg.depth < depth)
    region[near] = fg.bgr[near]
    seg[near] = fg.segmentation[near] if label is None else label
    depth[near] = fg.depth[near]
    return near


def _pose_of(T: Mat4) -> Pose2D:
    return Pose2D(float(T[0, 3]), float(T[1, 3]), math.atan2(float(T[1, 0]), float(T[0, 0])))
