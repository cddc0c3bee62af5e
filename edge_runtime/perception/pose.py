"""Mask to robot pose: largest plausible component -> floor polygon -> fitted footprint.

The component's outline is mapped to the floor through the geometry core (the camera's
calibration), and the bundle's footprint is placed on it by matching area moments:
centroids give the position, principal axes the yaw up to a half turn, and the model's
heading output picks the half turn (or the yaw itself, for a footprint whose principal
axes are ill-defined, such as a square). The fit's IoU with the observed polygon is part
of the confidence the safety supervisor checks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt
from shapely.geometry import Polygon as ShapelyPolygon

from edge_runtime.perception.segmenter import Segmentation
from nerfoot.geometry import Camera, Footprint, Pose2D, camera_yaw_on_floor, image_to_floor
from nerfoot.geometry.masks import MIN_COMPONENT_FRACTION
from nerfoot.geometry.types import Mat4, Pixels, Points2

_ISOTROPIC = 1.15
"""Principal-axis ratio below which the heading output alone gives the yaw."""
WHOLE_AREA_FRACTION = 0.9
"""A view shows the whole robot when its outline, on the floor, covers at least this
fraction of the footprint's area and does not touch the picture's edge. The fit puts the
robot at the outline's centroid, so a missing strip of a tenth of the area moves it by
about a twentieth of the robot's length (2.5 cm for a 0.5 m robot): a partial view is
one whose fit drifts (docs/edge.md, "Handover")."""
EDGE_PX = 1.5
"""An outline point this close to the picture's border touches it (the contour of a mask
cut by the border runs along the first or last pixel)."""


@dataclass(frozen=True)
class Observation:
    """One robot seen in one frame of one camera."""

    camera: str
    t: float
    pose: Pose2D
    confidence: float
    outline_px: Pixels
    outline_floor: Points2
    area_px: int
    whole: bool = True
    """the view shows the whole robot (`WHOLE_AREA_FRACTION`, not cut by the picture's
    edge): the handover prefers such a view to a partial one"""


def _moments(poly: npt.ArrayLike) -> tuple[float, float, float, float]:
    """Centroid (x, y), principal-axis angle (mod pi) and axis ratio of a polygon."""
    m = cv2.moments(np.asarray(poly, np.float32).reshape(-1, 1, 2))
    cx, cy = m["m10"] / m["m00"], m["m01"] / m["m00"]
    a, b, c = m["mu20"], m["mu11"], m["mu02"]
    angle = 0.5 * math.atan2(2.0 * b, a - c)
    spread = math.sqrt(4.0 * b * b + (a - c) ** 2)
    lo, hi = max((a + c - spread) / 2.0, 1e-12), (a + c + spread) / 2.0
    return cx, cy, angle, math.sqrt(hi / lo)


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


class PoseFitter:
    """Fits the bundle's footprint to footprint masks of one camera."""

    def __init__(
        self,
        camera_name: str,
        camera: Camera,
        T_cam_floor: Mat4,
        footprint: Footprint,
        area_range: tuple[float, float] = (0.5, 2.0),
    ) -> None:
        self.camera_name = camera_name
        self.camera = camera
        self.T_cam_floor = T_cam_floor
        self.footprint = footprint
        self.area_range = area_range
        self._camera_yaw = camera_yaw_on_floor(T_cam_floor)
        self._fp = _moments(footprint.points)

    def for_size(self, width: int, height: int) -> Camera:
        """The calibration camera for frames of this size (streams may be rescaled)."""
        if (width, height) != (self.camera.width, self.camera.height):
            self.camera = self.camera.resized(width, height)
        return self.camera

    def observe(
        self,
        seg: Segmentation,
        t: float,
        *,
        max_robots: int = 1,
        yaw_hints: list[float | None] | None = None,
    ) -> list[Observation]:
        """Up to `max_robots` observations, largest component first. `yaw_hints[i]`
        (a tracker's prediction) replaces the heading output for the i-th component.

        Components are found on the model-resolution mask (of the whole frame, or of the
        window the crop model saw), then each one's box is resized to camera pixels and
        its outline traced there."""
        width, height = seg.image_size
        camera = self.for_size(width, height)
        low = (seg.logits > seg.logit_threshold).astype(np.uint8)
        per_logit = seg.camera_pixels_per_logit
        _, _, stats, _ = cv2.connectedComponentsWithStats(low, connectivity=8)
        order = np.argsort(-stats[1:, cv2.CC_STAT_AREA]) + 1
        min_area = MIN_COMPONENT_FRACTION * width * height
        out: list[Observation] = []
        for label in order:
            too_small = stats[label, cv2.CC_STAT_AREA] * per_logit < 0.5 * min_area
            if len(out) >= max_robots or too_small:
                break
            x0, y0 = stats[label, cv2.CC_STAT_LEFT], stats[label, cv2.CC_STAT_TOP]
            x1 = x0 + stats[label, cv2.CC_STAT_WIDTH]
            y1 = y0 + stats[label, cv2.CC_STAT_HEIGHT]
            u0, v0, u1, v1 = seg.camera_box(x0, y0, x1, y1)
            if u1 <= u0 or v1 <= v0:
                continue
            logits = seg.roi(u0, v0, u1, v1)
            n, labels, roi_stats, _ = cv2.connectedComponentsWithStats(
                (logits > seg.logit_threshold).astype(np.uint8), connectivity=8
            )
            if n < 2:
                continue
            best = int(np.argmax(roi_stats[1:, cv2.CC_STAT_AREA])) + 1
            area = int(roi_stats[best, cv2.CC_STAT_AREA])
            if area < min_area:
                continue
            hint = yaw_hints[len(out)] if yaw_hints and len(yaw_hints) > len(out) else None
            obs = self._fit(
                labels == best,
                logits,
                camera,
                offset=(u0, v0),
                yaw_hint=hint if hint is not None else self._camera_yaw + seg.heading,
                t=t,
                area=area,
            )
            if obs is not None:
                out.append(obs)
        return out

    def _fit(
        self,
        component: npt.NDArray[np.bool_],
        logits: npt.NDArray[np.float32],
        camera: Camera,
        *,
        offset: tuple[int, int],
        yaw_hint: float,
        t: float,
        area: int,
    ) -> Observation | None:
        contours, _ = cv2.findContours(
            component.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
        )
        contour = cv2.approxPolyDP(max(contours, key=cv2.contourArea), 0.7, closed=True)
        outline = contour.reshape(-1, 2).astype(np.float64) + offset
        if len(outline) < 3:
            return None
        floor = image_to_floor(camera, self.T_cam_floor, outline)
        floor = floor[np.all(np.isfinite(floor), axis=1)]
        if len(floor) < 3:
            return None
        observed = ShapelyPolygon(floor).buffer(0)
        lo, hi = self.area_range
        if not (lo * self.footprint.area <= observed.area <= hi * self.footprint.area):
            return None
        cx, cy, angle, ratio = _moments(floor)
        fx, fy, f_angle, f_ratio = self._fp
        if min(ratio, f_ratio) < _ISOTROPIC:
            yaw = yaw_hint
        else:
            base = angle - f_angle
            yaw = min((base, base + math.pi), key=lambda a: abs(_wrap(a - yaw_hint)))
        c, s = math.cos(yaw), math.sin(yaw)
        pose = Pose2D(cx - (c * fx - s * fy), cy - (s * fx + c * fy), _wrap(yaw))
        fitted = ShapelyPolygon(self.footprint.at(pose))
        inter = fitted.intersection(observed).area
        union = fitted.area + observed.area - inter
        iou = inter / union if union > 0 else 0.0
        sure = float(np.mean(1.0 / (1.0 + np.exp(-logits[component]))))
        u, v = outline[:, 0], outline[:, 1]
        cut = bool(
            np.any((u < EDGE_PX) | (v < EDGE_PX))
            or np.any((u > camera.width - 1 - EDGE_PX) | (v > camera.height - 1 - EDGE_PX))
        )
        return Observation(
            camera=self.camera_name,
            t=t,
            pose=pose,
            confidence=sure * iou,
            outline_px=outline,
            outline_floor=floor,
            area_px=area,
            whole=not cut and observed.area >= WHOLE_AREA_FRACTION * self.footprint.area,
        )
