"""Simulated chessboard views through a simulated camera's lens (`nerfoot sim chessboard`).

A printed board with its white margin is held at random poses in front of the camera:
varied distance, tilted up to `max_tilt_deg`, anywhere over the image but always wholly
in it. Each view is rendered exactly: a plane's pinhole image is a homography of the
board, so the texture is warped onto a supersampled canvas (area-averaged down, as a
sensor integrates light), then bent by the simulator's own lens (`LensWarp`) and given its
sensor noise (`SensorNoise`). No pybullet render is needed; the lens is the one
`sim capture` uses for the same world camera, so a calibration of these views can be
checked against the camera's truth.

Writes `images/0000.png ...`, `video.mp4` (each view held for a few frames, as a hand
holds a board still) and `truth/camera.json` (a `nerfoot-camera/1` file).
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
from pydantic import BaseModel, ConfigDict, Field

from nerfoot.atomic import atomic_path
from nerfoot.errors import InputError
from nerfoot.formats.camera_file import write_camera_json
from nerfoot.geometry import Camera, make_transform, rot_z, rotvec_to_matrix
from nerfoot.geometry.board import ChessBoard
from nerfoot.geometry.types import Mat4
from nerfoot.sim.capture import Placement, world_camera
from nerfoot.sim.config import WorldConfig
from nerfoot.sim.lens import LensWarp
from nerfoot.sim.noise import SensorNoise
from nerfoot.sim.outputs import check_replaceable
from nerfoot.sim.world import camera_from_spec

log = logging.getLogger(__name__)

TRUTH_CAMERA = "truth/camera.json"
VIDEO_NAME = "video.mp4"
_SUPERSAMPLE = 3
"""Canvas pixels per image pixel per side: 9 samples a pixel put an edge's grey level
within 1/18 of the step of its exact area coverage, below the sensor noise."""
_TEXELS_PER_SQUARE = 64
"""Texture resolution; square edges fall on texel edges, so nearest lookup is exact."""
_EDGE_SAMPLES = 16
"""Points per paper edge checked to lie in the image (a distorted edge is curved)."""
_MAX_TRIES = 2000
"""Poses drawn per view before giving up (a board too large for the image)."""
_PUSHES = 6
"""Slides of a board that sticks out of the image, before it is redrawn."""
_PUSH_GAIN = 1.1
"""Each slide overshoots a little: the lens bends the board as it moves outwards."""


class ChessboardViews(BaseModel):
    """How the board is held: the spread of poses the views are drawn from."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    max_tilt_deg: float = Field(
        default=50.0,
        ge=0.0,
        le=70.0,
        description="largest tilt of the board out of the image plane (0: all fronto-parallel)",
    )
    max_roll_deg: float = Field(
        default=30.0, ge=0.0, le=180.0, description="largest turn of the board in its own plane"
    )
    width_fraction: tuple[float, float] = Field(
        default=(0.3, 0.6),
        description="the paper's width when fronto-parallel, as a fraction of the image width",
    )
    max_view_angle_deg: float = Field(
        default=60.0,
        gt=0.0,
        lt=90.0,
        description="largest angle between the board's normal and the line of sight to it "
        "(beyond it, the squares are too foreshortened for a detector)",
    )
    margin_px: float = Field(
        default=3.0, ge=0.0, description="the paper keeps this far inside the image border"
    )
    frames_per_view: int = Field(
        default=3, ge=1, description="frames each view is held for in video.mp4"
    )


def _outline(board: ChessBoard) -> npt.NDArray[np.float64]:
    """Points along the paper's edges (4 * _EDGE_SAMPLES, 3), board frame."""
    x0, y0, x1, y1 = board.paper()
    s = np.linspace(0.0, 1.0, _EDGE_SAMPLES, endpoint=False)
    xs, ys = x0 + (x1 - x0) * s, y0 + (y1 - y0) * s
    edges = [
        np.stack([xs, np.full_like(s, y0)], 1),
        np.stack([np.full_like(s, x1), ys], 1),
        np.stack([x1 + x0 - xs, np.full_like(s, y1)], 1),
        np.stack([np.full_like(s, x0), y1 + y0 - ys], 1),
    ]
    xy = np.concatenate(edges)
    return np.concatenate([xy, np.zeros((xy.shape[0], 1))], axis=1)


def _inside(px: npt.NDArray[np.float64], width: int, height: int, margin: float) -> bool:
    lo, hi = margin, np.array([width - 1.0 - margin, height - 1.0 - margin])
    return bool(np.all(np.isfinite(px)) and np.all(px >= lo) and np.all(px <= hi))


def _pushed_in(
    camera: Camera,
    R: npt.NDArray[np.float64],
    depth: float,
    uv: npt.NDArray[np.float64],
    board: ChessBoard,
    *,
    margin: float,
) -> Mat4 | None:
    """The board turned by `R`, its centre `depth` away along the ray of pixel `uv`, then
    slid across the image until all of it is inside, as a hand pushes it into a corner
    (aimed at random pixels and dropped where it sticks out, it would rarely reach the
    image's edges); None where it cannot fit."""
    x0, y0, x1, y1 = board.paper()
    centre = np.array([(x0 + x1) / 2.0, (y0 + y1) / 2.0, 0.0])
    outline = _outline(board)
    lo = np.array([margin, margin])
    hi = np.array([camera.width - 1.0 - margin, camera.height - 1.0 - margin])
    for _ in range(_PUSHES):
        T = make_transform(R, camera.unproject(uv)[0] * depth - R @ centre)
        pts = outline @ R.T + T[:3, 3]
        if np.any(pts[:, 2] <= 0.0):
            return None
        px = camera.project(pts)
        if not np.all(np.isfinite(px)):
            return None
        over = np.maximum(lo - px.min(axis=0), 0.0) - np.maximum(px.max(axis=0) - hi, 0.0)
        if not np.any(over):
            return T
        uv = uv + _PUSH_GAIN * over
    return None


def sample_pose(
    warp: LensWarp, board: ChessBoard, views: ChessboardViews, rng: np.random.Generator
) -> Mat4:
    """A random `T_cam_board` at which the whole paper is in the (distorted) image."""
    camera, canvas = warp.camera, warp.render_camera
    x0, _, x1, _ = board.paper()
    outline = _outline(board)
    cos_max = math.cos(math.radians(views.max_view_angle_deg))
    lo, hi = views.width_fraction
    for _ in range(_MAX_TRIES):
        tilt = math.radians(rng.uniform(0.0, views.max_tilt_deg))
        axis = rng.uniform(0.0, 2.0 * math.pi)
        roll = math.radians(rng.uniform(-views.max_roll_deg, views.max_roll_deg))
        R = rotvec_to_matrix(tilt * np.array([math.cos(axis), math.sin(axis), 0.0])) @ rot_z(roll)
        depth = camera.fx * (x1 - x0) / (rng.uniform(lo, hi) * camera.width)
        uv = rng.uniform([0.0, 0.0], [camera.width - 1.0, camera.height - 1.0])
        T = _pushed_in(camera, R, depth, uv, board, margin=views.margin_px)
        if T is None:
            continue
        pts = outline @ R.T + T[:3, 3]
        sight = pts.mean(axis=0) / np.linalg.norm(pts.mean(axis=0))
        if float(R[:, 2] @ sight) >= cos_max and _inside(
            canvas.project(pts), canvas.width, canvas.height, 0.0
        ):
            return T
    raise InputError(
        f"no pose puts the whole board in the image in {_MAX_TRIES} tries; use a smaller "
        "board or a wider --fov",
        field="--board",
    )


def board_texture(board: ChessBoard) -> npt.NDArray[np.float32]:
    """The printed sheet: 0 black, 1 white, `_TEXELS_PER_SQUARE` texels a square."""
    n = _TEXELS_PER_SQUARE
    m = round(board.margin_squares * n)
    cells = (np.indices((board.rows + 1, board.cols + 1)).sum(axis=0) % 2).astype(np.float32)
    pattern = np.kron(cells, np.ones((n, n), np.float32))
    return np.pad(pattern, m, constant_values=1.0)


def render_view(
    warp: LensWarp,
    board: ChessBoard,
    texture: npt.NDArray[np.float32],
    T_cam_board: Mat4,
    rng: np.random.Generator,
) -> npt.NDArray[np.uint8]:
    """The clean distorted image (BGR) of the board at `T_cam_board` over a plain wall."""
    s = _SUPERSAMPLE
    canvas = warp.render_camera
    fine = canvas.crop(0.0, 0.0, canvas.width * s, canvas.height * s, (s, s))
    x0, y0, _, _ = board.paper()
    texel = board.square_m / _TEXELS_PER_SQUARE
    # texel centre t lies at x0 + (t + 0.5) * texel on the board
    H_board_tex = np.array([[texel, 0.0, x0 + texel / 2], [0.0, texel, y0 + texel / 2], [0, 0, 1]])
    R, t = T_cam_board[:3, :3], T_cam_board[:3, 3]
    H_img_board = fine.K @ np.column_stack([R[:, 0], R[:, 1], t])
    warped = cv2.warpPerspective(
        texture,
        H_img_board @ H_board_tex,
        (fine.width, fine.height),
        flags=cv2.INTER_NEAREST,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=-1.0,
    )
    black, white = rng.uniform(15.0, 50.0), rng.uniform(180.0, 240.0)
    wall = rng.uniform(70.0, 170.0)
    grey = np.where(warped < 0.0, wall, black + (white - black) * warped).astype(np.float32)
    small = cv2.resize(grey, (canvas.width, canvas.height), interpolation=cv2.INTER_AREA)
    bgr = cv2.cvtColor(np.clip(small + 0.5, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)
    return warp.image(np.asarray(bgr, dtype=np.uint8))


def generate_chessboard(
    out: str | Path,
    *,
    board: ChessBoard,
    count: int = 20,
    seed: int = 0,
    world: str | Path | WorldConfig | None = None,
    camera: str | None = None,
    placement: Placement | None = None,
    views: ChessboardViews | None = None,
    sensor: SensorNoise | None = None,
) -> dict[str, Any]:
    """Write `count` simulated views of `board` through a world camera's lens to `out`."""
    started = time.perf_counter()
    out = Path(out)
    check_replaceable(out, TRUTH_CAMERA)
    if count < 1:
        raise InputError("must be at least 1", field="--count")
    config, spec = world_camera(world, camera, placement)
    cam, _ = camera_from_spec(spec)
    warp = LensWarp.for_camera(cam)
    views = views or ChessboardViews()
    sensor = sensor or SensorNoise()
    texture = board_texture(board)
    rng = np.random.default_rng(seed)
    with atomic_path(out) as tmp:
        (tmp / "images").mkdir(parents=True)
        video = cv2.VideoWriter(
            str(tmp / VIDEO_NAME),
            cv2.VideoWriter.fourcc(*"mp4v"),
            spec.fps,
            (cam.width, cam.height),
        )
        has_video = video.isOpened()
        if not has_video:
            log.warning("OpenCV cannot write mp4 here; no %s", VIDEO_NAME)
        try:
            for i in range(count):
                clean = render_view(warp, board, texture, sample_pose(warp, board, views, rng), rng)
                cv2.imwrite(str(tmp / "images" / f"{i:04d}.png"), sensor.apply(clean, rng))
                for _ in range(views.frames_per_view if has_video else 0):
                    video.write(sensor.apply(clean, rng))
        finally:
            video.release()
        write_camera_json(
            tmp / TRUTH_CAMERA,
            cam,
            {"method": "simulated", "world": config.name, "camera_name": spec.name},
        )
    summary: dict[str, Any] = {
        "out": str(out),
        "views": count,
        "video": VIDEO_NAME if has_video else None,
        "camera": cam.to_dict(),
        "seconds": time.perf_counter() - started,
    }
    log.info("chessboard %s: %d views in %.1f s", out, count, summary["seconds"])
    return summary
