"""The floor normal from the scene's lines: a drawn room seen through a distorting lens."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.geometry import Camera, look_at, rotvec_to_matrix
from trainer.poses.scene_lines import fuse_floor, refine_segments, scene_floor

CAMERA = Camera(
    width=640, height=480, fx=420.0, fy=420.0, cx=319.5, cy=239.5, dist=(-0.1, 0.02, 0, 0, 0)
)
T_CAM_WORLD = look_at([0.0, 0.0, 2.5], [3.5, 0.4, 0.0])
UP = T_CAM_WORLD[:3, 2]
"""The world's z axis (the floor normal) in the camera frame."""


def _draw(img: npt.NDArray[np.uint8], a: list[float], b: list[float]) -> None:
    """A 3D segment from a to b (world), projected through the lens as a polyline."""
    pts = np.linspace(a, b, 200)
    uv = CAMERA.project_from(T_CAM_WORLD, pts)
    uv = uv[np.isfinite(uv).all(axis=1)]
    cv2.polylines(img, [np.round(uv * 16).astype(np.int32)], False, 40, 2, cv2.LINE_AA, shift=4)


def _room(
    floor_lines: bool = True, poles: bool = True, ramp: bool = False
) -> npt.NDArray[np.uint8]:
    """Six identical grey frames of a room: plank seams on the floor along x, poles."""
    img = np.full((480, 640), 150, np.uint8)
    if floor_lines:
        for y in np.arange(-2.0, 2.01, 0.3):
            _draw(img, [1.0, y, 0.0], [7.0, y, 0.0])
    if poles:
        for x, y in [(2.0, -1.5), (2.5, 1.6), (4.5, -1.8), (5.0, 1.9), (6.0, -0.5)]:
            _draw(img, [x, y, 0.0], [x, y, 1.2])
    if ramp:
        # A sloping handrail family, 12 degrees up: neither vertical nor horizontal.
        for y in np.arange(-1.0, 1.01, 0.25):
            _draw(img, [2.0, y, 0.2], [5.0, y + 0.5, 0.2 + 3.0 * np.tan(np.deg2rad(12))])
    return np.stack([img] * 6)


def _robot_masks() -> npt.NDArray[np.bool_]:
    masks = np.zeros((6, 480, 640), bool)
    centre = CAMERA.project_from(T_CAM_WORLD, [[3.5, 0.4, 0.2]])[0].round().astype(int)
    cv2.circle(masks[0].view(np.uint8), (int(centre[0]), int(centre[1])), 30, 1, -1)
    return masks


def _angle_deg(a: npt.NDArray[np.float64], b: npt.NDArray[np.float64]) -> float:
    cos = a @ b / np.linalg.norm(a) / np.linalg.norm(b)
    return float(np.degrees(np.arccos(np.clip(cos, -1, 1))))


def test_floor_normal_from_seams_and_poles() -> None:
    prior = rotvec_to_matrix(np.deg2rad([1.0, 0.5, 0.0])) @ UP
    found = scene_floor(_room(), _robot_masks(), CAMERA, prior, 1.0)
    assert found is not None
    kinds = sorted(f.kind for f in found.families)
    assert "vertical" in kinds and "horizontal" in kinds
    assert _angle_deg(found.up, UP) < 0.05  # from 1.1 degrees off
    assert found.sigma_deg < 0.15
    assert len(found.pinned) == 2
    assert found.figures()["scene_line_families"] >= 2


def test_a_sloping_family_is_left_out() -> None:
    prior = rotvec_to_matrix(np.deg2rad([0.8, 0.0, 0.0])) @ UP
    found = scene_floor(_room(ramp=True), _robot_masks(), CAMERA, prior, 1.0)
    assert found is not None
    assert _angle_deg(found.up, UP) < 0.05
    assert any(f.kind == "unused" for f in found.families)


def test_floor_lines_alone_leave_the_other_direction_to_the_prior() -> None:
    prior = rotvec_to_matrix(np.deg2rad([0.0, 0.0, 0.0])) @ UP
    found = scene_floor(_room(poles=False), _robot_masks(), CAMERA, prior, 1.0)
    assert found is not None
    assert [f.kind for f in found.families] == ["horizontal"]
    assert found.sigma_deg > 0.5  # one family pins one direction only
    assert len(found.pinned) == 1
    seams = T_CAM_WORLD[:3, 0]  # the seams run along the world's x: that is what is pinned
    assert abs(float(found.pinned[0] @ seams)) > 0.99


def test_a_plain_scene_gives_nothing() -> None:
    masks = _robot_masks()
    assert scene_floor(_room(False, False), masks, CAMERA, UP, 1.0) is None
    assert fuse_floor([], UP, 1.0) is None


def test_a_segment_is_refitted_to_its_edge() -> None:
    """A blurred, noisy step edge at a sub-pixel position: a segment 0.5 deg and 0.4 px off
    it comes back onto it."""
    angle = np.deg2rad(17.0)
    normal = np.array([-np.sin(angle), np.cos(angle)])
    centre = np.array([160.3, 120.7])
    fine = 8  # supersampled, then averaged: an antialiased edge
    ys, xs = np.mgrid[0 : 240 * fine, 0 : 320 * fine]
    pts = (np.stack([xs, ys], axis=-1) + 0.5) / fine - 0.5
    bright = ((pts - centre) @ normal > 0).astype(np.float32) * 120.0 + 60.0
    img = cv2.resize(bright, (320, 240), interpolation=cv2.INTER_AREA)
    img = cv2.GaussianBlur(img, (0, 0), 0.6)
    img += np.random.default_rng(0).normal(0.0, 2.5, img.shape).astype(np.float32)
    grey = np.clip(img, 0, 255).astype(np.uint8)
    off = np.deg2rad(0.5)
    along = np.array([np.cos(angle + off), np.sin(angle + off)])
    start = centre + 0.4 * normal - 60.0 * along
    seg = np.array([[*start, *(start + 120.0 * along)]])
    ((x0, y0, x1, y1),) = refine_segments(grey, seg)
    direction = np.array([x1 - x0, y1 - y0]) / np.hypot(x1 - x0, y1 - y0)
    assert np.degrees(np.arcsin(abs(direction @ normal))) < 0.05
    assert abs((np.array([x0, y0]) - centre) @ normal) < 0.05
    assert abs((np.array([x1, y1]) - centre) @ normal) < 0.05
    assert np.hypot(x1 - x0, y1 - y0) > 119.0  # the ends stay where LSD put them
