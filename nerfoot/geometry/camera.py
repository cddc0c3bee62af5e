"""The one camera model: pinhole with optional OpenCV distortion (k1, k2, p1, p2, k3)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from nerfoot.geometry.transforms import apply
from nerfoot.geometry.types import Mat3, Mat4, Pixels, Points3

_NEWTON_ITERATIONS = 20


@dataclass(frozen=True)
class Camera:
    """Intrinsics of one camera, as in capture.json (`model` is "pinhole" or "opencv")."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    model: str = field(default="pinhole")

    @property
    def K(self) -> Mat3:
        """The 3x3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def distorted(self) -> bool:
        """Whether any distortion coefficient is nonzero."""
        return any(abs(d) > 0.0 for d in self.dist)

    @classmethod
    def from_K(
        cls, K: npt.ArrayLike, width: int, height: int, dist: npt.ArrayLike | None = None
    ) -> Camera:
        """A camera from a 3x3 K matrix and optional 5 distortion coefficients."""
        K = np.asarray(K, dtype=np.float64)
        d = tuple(float(x) for x in np.asarray(dist if dist is not None else np.zeros(5)).ravel())
        d5 = (d + (0.0,) * 5)[:5]
        return cls(
            width=int(width),
            height=int(height),
            fx=float(K[0, 0]),
            fy=float(K[1, 1]),
            cx=float(K[0, 2]),
            cy=float(K[1, 2]),
            dist=(d5[0], d5[1], d5[2], d5[3], d5[4]),
            model="opencv" if any(d5) else "pinhole",
        )

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float) -> Camera:
        """The pinhole whose image spans `hfov_deg` horizontally: square pixels, principal
        point at the image centre (where pixel centres put it, (w - 1) / 2)."""
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)

    def to_dict(self) -> dict[str, Any]:
        """The capture.json `camera` object."""
        return {
            "model": self.model,
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "dist": list(self.dist),
        }

    def resized(self, width: int, height: int) -> Camera:
        """The same camera for the image resized to `width` x `height` (pixel centres kept)."""
        return self.crop(0.0, 0.0, width, height, (width / self.width, height / self.height))

    def crop(
        self,
        u0: float,
        v0: float,
        width: int,
        height: int,
        scale: tuple[float, float] = (1.0, 1.0),
    ) -> Camera:
        """The camera whose `width` x `height` image is this one's from pixel (u0, v0) on,
        enlarged by `scale` (its pixels per this camera's pixel; pixel centres kept, as
        `cv2.resize` and `cv2.warpAffine` align them): a crop, a zoom, or both."""
        sx, sy = scale
        return replace(
            self,
            width=width,
            height=height,
            fx=self.fx * sx,
            fy=self.fy * sy,
            # (c + 0.5 - u0) * s - 0.5, written so that a plain crop (s = 1) is exact
            cx=(self.cx - u0) * sx + 0.5 * (sx - 1.0),
            cy=(self.cy - v0) * sy + 0.5 * (sy - 1.0),
        )

    def distort(self, xy: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Ideal normalised coordinates (N, 2) to distorted normalised coordinates."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if not self.distorted:
            return xy.copy()
        k1, k2, p1, p2, k3 = self.dist
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return np.stack([xd, yd], axis=1)

    def undistort(self, xy_distorted: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Distorted normalised coordinates (N, 2) back to ideal ones.

        Newton's method on the distortion map, started at the distorted point: it converges
        to machine precision in a few steps where OpenCV's fixed-point iteration crawls near
        the image corners of strong barrel lenses.
        """
        xyd = np.asarray(xy_distorted, dtype=np.float64).reshape(-1, 2)
        if not self.distorted:
            return xyd.copy()
        k1, k2, p1, p2, k3 = self.dist
        x, y = xyd[:, 0].copy(), xyd[:, 1].copy()
        for _ in range(_NEWTON_ITERATIONS):
            r2 = x * x + y * y
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
            fx = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xyd[:, 0]
            fy = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - xyd[:, 1]
            j11 = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
            j12 = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
            j21 = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
            j22 = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
            det = j11 * j22 - j12 * j21
            step_x = (j22 * fx - j12 * fy) / det
            step_y = (j11 * fy - j21 * fx) / det
            x -= step_x
            y -= step_y
            if float(np.max(np.abs(step_x) + np.abs(step_y))) < 1e-15:
                break
        return np.stack([x, y], axis=1)

    def project(self, points_cam: npt.ArrayLike) -> Pixels:
        """Points (N, 3) in the camera frame to pixels (N, 2); points behind give NaN."""
        p = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
        z = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = p[:, :2] / z[:, None]
        xy[z <= 0] = np.nan
        return self.normalized_to_pixels(self.distort(xy))

    def project_from(self, T_cam_x: Mat4, points_x: npt.ArrayLike) -> Pixels:
        """Points (N, 3) in frame x, seen by this camera at pose `T_cam_x`, to pixels."""
        return self.project(apply(T_cam_x, points_x))

    def normalized_to_pixels(self, xy: npt.ArrayLike) -> Pixels:
        """Normalised (distorted) image coordinates to pixels."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return np.stack([self.fx * xy[:, 0] + self.cx, self.fy * xy[:, 1] + self.cy], axis=1)

    def pixels_to_normalized(self, uv: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Pixels to normalised (still distorted) image coordinates."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        return np.stack([(uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy], axis=1)

    def unproject(self, uv: npt.ArrayLike) -> Points3:
        """Pixels (N, 2) to ray directions (N, 3) in the camera frame, with z = 1."""
        xy = self.undistort(self.pixels_to_normalized(uv))
        return np.concatenate([xy, np.ones((xy.shape[0], 1))], axis=1)

    def undistort_pixels(self, uv: npt.ArrayLike) -> Pixels:
        """Pixels of the distorted image to pixels of the ideal pinhole image (same K)."""
        return self.normalized_to_pixels(self.undistort(self.pixels_to_normalized(uv)))
