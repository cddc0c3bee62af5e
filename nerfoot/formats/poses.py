"""The work folder's poses files (`[{"frame", "T_cam_robot": 4x4}, ...]`, SPEC): read, write.

One reader for `DIR/poses.json` (stage poses) and `DIR/field/poses.json` (refined by stage nerf).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from nerfoot.atomic import write_json
from nerfoot.errors import InputError
from nerfoot.geometry.types import Mat4


def read_poses(path: Path) -> dict[int, Mat4]:
    """A poses file (`[{"frame", "T_cam_robot": 4x4}, ...]`) as {frame: T_cam_robot}."""
    try:
        items: Any = json.loads(path.read_text(encoding="utf-8"))
    except OSError:
        raise InputError("file is missing (run `nerfoot train --until poses`)", path=path) from None
    except ValueError as exc:
        raise InputError(f"not JSON ({exc})", path=path) from None
    if not isinstance(items, list):
        raise InputError("must be a JSON list", path=path)
    poses: dict[int, Mat4] = {}
    for i, item in enumerate(items):
        try:
            frame = int(item["frame"])
            T = np.asarray(item["T_cam_robot"], dtype=np.float64)
        except (KeyError, TypeError, ValueError):
            raise InputError("needs frame and T_cam_robot", path=path, field=f"[{i}]") from None
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise InputError("not a finite 4x4 matrix", path=path, field=f"[{i}].T_cam_robot")
        poses[frame] = T
    return poses


def write_poses(path: Path, poses: dict[int, Mat4]) -> None:
    """Write {frame: T_cam_robot} in the SPEC poses format, atomically."""
    write_json(
        path, [{"frame": f, "T_cam_robot": np.asarray(T).tolist()} for f, T in poses.items()]
    )
