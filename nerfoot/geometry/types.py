"""Array shape aliases used in signatures across the geometry core."""

from typing import TypeAlias

import numpy as np
import numpy.typing as npt

Array: TypeAlias = npt.NDArray[np.float64]
Mat3: TypeAlias = npt.NDArray[np.float64]
"""(3, 3)"""
Mat4: TypeAlias = npt.NDArray[np.float64]
"""(4, 4) homogeneous rigid transform"""
Points3: TypeAlias = npt.NDArray[np.float64]
"""(N, 3) points"""
Points2: TypeAlias = npt.NDArray[np.float64]
"""(N, 2) points on the floor, metres"""
Pixels: TypeAlias = npt.NDArray[np.float64]
"""(N, 2) pixel coordinates (u, v)"""
Mask: TypeAlias = npt.NDArray[np.bool_] | npt.NDArray[np.uint8]
"""(H, W) binary mask: bool, or uint8 with nonzero = set"""
