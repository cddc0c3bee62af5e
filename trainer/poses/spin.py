"""The spin model: a static camera, a robot turning about a vertical axis on the floor."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
import numpy.typing as npt

from nerfoot.geometry import make_transform, rot_z
from nerfoot.geometry.types import Mat3, Mat4


@dataclass(frozen=True)
class SpinModel:
    """Everything the poses follow from, in the camera frame (OpenCV axes, metres).

    `up` is the floor normal (the spin axis direction), `axis_floor` the point where the
    spin axis meets the floor, and `angles` the robot's heading per frame about `up`
    (counter-clockwise seen from above). The robot frame of frame f is the floor frame
    turned by `angles[f]`; the floor frame has x pointing horizontally from the axis
    towards the camera, z up.
    """

    up: npt.NDArray[np.float64]
    axis_floor: npt.NDArray[np.float64]
    angles: dict[int, float] = field(default_factory=dict)

    @property
    def camera_height(self) -> float:
        """Height of the camera centre above the floor."""
        return float(-self.axis_floor @ self.up)

    @property
    def tilt(self) -> float:
        """Angle between the optical axis and the horizontal plane (down positive), radians."""
        return float(np.arcsin(np.clip(-self.up[2], -1.0, 1.0)))

    def R_cam_floor(self) -> Mat3:
        """Rotation of the floor frame (x towards the camera, z up) into the camera frame."""
        z = self.up / np.linalg.norm(self.up)
        to_cam = -self.axis_floor
        x = to_cam - (to_cam @ z) * z
        if np.linalg.norm(x) < 1e-9:
            # Camera straight above the axis: any horizontal x; take the image's x axis.
            x = np.array([1.0, 0.0, 0.0]) - z[0] * z
        x = x / np.linalg.norm(x)
        y = np.cross(z, x)
        return np.stack([x, y, z], axis=1)

    def T_cam_floor(self) -> Mat4:
        """The floor frame (origin on the floor under the axis) in the camera frame."""
        return self._T_cam_floor.copy()

    @cached_property
    def _T_cam_floor(self) -> Mat4:
        return make_transform(self.R_cam_floor(), self.axis_floor)

    def T_cam_robot(self, frame: int) -> Mat4:
        """The robot at `frame` in the camera frame."""
        T: Mat4 = self._T_cam_floor @ make_transform(rot_z(self.angles[frame]), np.zeros(3))
        return T

    def scaled(self, factor: float) -> SpinModel:
        """The same model with every length multiplied by `factor`."""
        return replace(self, axis_floor=self.axis_floor * factor)

    def shifted_angles(self, offset: float) -> SpinModel:
        """The same model with every heading increased by `offset` (a new forward)."""
        return replace(self, angles={f: a + offset for f, a in self.angles.items()})


def wrap(angle: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Angles wrapped to (-pi, pi]."""
    a = np.asarray(angle, dtype=np.float64)
    out: npt.NDArray[np.float64] = np.angle(np.exp(1j * a))
    return out
