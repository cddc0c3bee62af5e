"""Registration from floor markers: ArUco markers of known site positions, found in one
picture of each camera (OpenCV's `cv2.aruco`), their corners taken to the camera's floor
frame through the bundle's calibration of that camera, and the rigid 2D fit from the floor
frame to the site's (`nerfoot.geometry.rigid`).

Corners are taken through `image_to_floor`, the lens distortion included, so the picture
is used as the camera took it. One marker gives four corners, enough for a fit; markers
far apart fix the heading better than one does (the residuals' `spread_m` says how far).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.formats.bundle import BundleCamera
from nerfoot.formats.markers import MarkerLayout
from nerfoot.formats.site import Residuals, SiteCamera
from nerfoot.geometry import image_to_floor
from nerfoot.geometry.rigid import RigidFit, fit_rigid
from nerfoot.geometry.types import Pixels

log = logging.getLogger(__name__)

INLIER_M = 0.03
"""A marker corner is an inlier when the fit carries it within 3 cm of its site position:
a few pixels of corner error at the far side of a camera's floor (about 1 cm a pixel at
4 m), well below a marker placed or identified wrongly (its side, 20 to 30 cm, off)."""


@dataclass(frozen=True)
class MarkerView:
    """What one camera's picture showed of the layout, and the fit it gave."""

    camera: str
    found: tuple[int, ...]
    """the layout's markers detected, by id"""
    unknown: tuple[int, ...]
    """markers detected that the layout does not hold"""
    fit: RigidFit | None
    refused: str | None

    def entry(self) -> SiteCamera:
        """The camera's site entry (a fitted view only)."""
        assert self.fit is not None
        return SiteCamera.of(self.fit.transform, "markers", residuals=Residuals.of(self.fit))


def detect_markers(image: npt.NDArray[np.uint8], layout: MarkerLayout) -> dict[int, Pixels]:
    """Marker id -> its four corners in the picture (4, 2), ArUco's order (sub-pixel)."""
    parameters = cv2.aruco.DetectorParameters()
    parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(layout.aruco_dictionary(), parameters)
    corners, ids, _ = detector.detectMarkers(image)
    if ids is None:
        return {}
    return {
        int(i): np.asarray(c, dtype=np.float64).reshape(4, 2)
        for i, c in zip(ids.ravel(), corners, strict=True)
    }


def register_view(
    camera: str,
    image: npt.NDArray[np.uint8],
    calibration: BundleCamera,
    layout: MarkerLayout,
    threshold_m: float = INLIER_M,
) -> MarkerView:
    """One camera's floor frame in the site frame from the markers its picture shows."""
    height, width = image.shape[:2]
    lens = calibration.camera
    if (width, height) != (lens.width, lens.height):
        lens = lens.resized(width, height)  # a stream may be rescaled: the same optics
    seen = detect_markers(image, layout)
    found = tuple(sorted(i for i in seen if i in layout.markers))
    unknown = tuple(sorted(i for i in seen if i not in layout.markers))
    if unknown:
        log.warning("camera %s: markers %s are not in the layout", camera, list(unknown))
    if not found:
        return MarkerView(camera, found, unknown, None, "no marker of the layout in view")
    floor = np.concatenate([image_to_floor(lens, calibration.T_cam_floor, seen[i]) for i in found])
    site = np.concatenate([layout.markers[i].corners() for i in found])
    keep = np.all(np.isfinite(floor), axis=1)
    try:
        fit = fit_rigid(floor[keep], site[keep], threshold_m)
    except ValueError as exc:
        return MarkerView(camera, found, unknown, None, str(exc))
    return MarkerView(camera, found, unknown, fit, None)


def register_markers(
    images: Mapping[str, npt.NDArray[np.uint8]],
    calibrations: Mapping[str, BundleCamera],
    layout: MarkerLayout,
    threshold_m: float = INLIER_M,
) -> list[MarkerView]:
    """Every camera's view of the markers, fitted (`register_view`)."""
    return [
        register_view(name, image, calibrations[name], layout, threshold_m)
        for name, image in images.items()
    ]
