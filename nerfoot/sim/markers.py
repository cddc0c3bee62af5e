"""ArUco markers drawn on the floor of a camera picture, as the camera would see them lying
there: every pixel taken to the floor through the camera (lens distortion included), into
the site frame, and into each marker's own frame, where the marker (with its quiet white
border) is sampled bilinearly; the picture shows through everywhere else. For testing
`nerfoot site register --markers` against known marker and camera poses."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.formats.markers import MarkerLayout
from nerfoot.geometry import Camera, Pose2D, image_to_floor
from nerfoot.geometry.types import Mat4

CELL_PX = 8
"""Texture pixels per marker cell: a few to a camera pixel on the floor (1 to 3 cm), so
bilinear sampling blurs edges as a lens does without leaving out detail."""
QUIET_CELLS = 1
"""The white border around each marker, in cells (ArUco needs one to find the square)."""


def draw_floor_markers(
    image: npt.NDArray[np.uint8],
    camera: Camera,
    T_cam_floor: Mat4,
    T_site_floor: Pose2D,
    layout: MarkerLayout,
    *,
    floor_mask: npt.NDArray[np.uint8] | None = None,
) -> npt.NDArray[np.uint8]:
    """`image` (BGR, the camera's size) with the layout's markers on its floor; the camera
    at `T_cam_floor` over its floor frame, which lies at `T_site_floor` in the site frame.
    With `floor_mask` (nonzero where the picture shows the floor: `SimWorld.drivable_mask`)
    a marker is drawn only there, so furniture in front of it hides it."""
    height, width = image.shape[:2]
    vs, us = np.mgrid[0:height, 0:width]
    uv = np.column_stack([us.ravel(), vs.ravel()]).astype(np.float64)
    # pixels that miss the floor (above the horizon) land far from every marker
    site = np.nan_to_num(T_site_floor.apply(image_to_floor(camera, T_cam_floor, uv)), nan=1e6)
    out = image.astype(np.float64)
    shown = np.ones((height, width, 1))
    if floor_mask is not None:
        shown = (np.asarray(floor_mask) > 0).astype(np.float64)[:, :, None]
    dictionary = layout.aruco_dictionary()
    cells = dictionary.markerSize + 2  # the bits and the black border
    for marker_id, marker in layout.markers.items():
        texture = cv2.copyMakeBorder(
            cv2.aruco.generateImageMarker(dictionary, marker_id, cells * CELL_PX),
            *(QUIET_CELLS * CELL_PX,) * 4,
            cv2.BORDER_CONSTANT,
            value=255,
        )
        size = texture.shape[0]
        pose = Pose2D(marker.x, marker.y, np.radians(marker.yaw_deg))
        local = pose.inverse().apply(site)
        scale = (cells * CELL_PX) / marker.side_m  # texture pixels a metre
        map_u = (local[:, 0] * scale + size / 2.0 - 0.5).reshape(height, width).astype(np.float32)
        map_v = (size / 2.0 - local[:, 1] * scale - 0.5).reshape(height, width).astype(np.float32)
        grey = cv2.remap(texture, map_u, map_v, cv2.INTER_LINEAR, borderValue=0)
        cover = cv2.remap(np.full_like(texture, 255), map_u, map_v, cv2.INTER_LINEAR, borderValue=0)
        alpha = (cover.astype(np.float64) / 255.0)[:, :, None] * shown
        out = alpha * grey.astype(np.float64)[:, :, None] + (1.0 - alpha) * out
    drawn: npt.NDArray[np.uint8] = np.clip(out + 0.5, 0, 255).astype(np.uint8)
    return drawn
