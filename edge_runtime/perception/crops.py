"""Where the crop model looks: a window around each tracked robot, from its predicted pose.

The window holds the image box of the robot's prism (footprint box x height) at every
position the robot may have reached since it was last seen: the track's prediction moved by
`slack_m` plus its speed times the time since (`CropsConfig`), each way along both floor
axes. Then the bundle's rule (`model.roi`: margin and smallest side) makes it square. A
robot the tracker does not vouch for (no live confirmed track) gets no window: it is found
by the full-frame model, which also runs every `full_frame_every` frames as a check.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from edge_runtime.perception.tracker import Tracker
from nerfoot.formats.bundle import RoiSpec
from nerfoot.geometry import Camera, Pose2D
from nerfoot.geometry.types import Mat4
from nerfoot.geometry.window import Window, prism_box, robot_window


def robot_window_at(
    camera: Camera,
    T_cam_floor: Mat4,
    corners: npt.NDArray[np.float64],
    pose: Pose2D,
    *,
    slack_m: float,
    rule: RoiSpec,
) -> Window | None:
    """The crop window of a robot at `pose`, give or take `slack_m` along each floor axis
    (None where the robot's prism reaches behind the camera)."""
    poses = [pose] + [
        Pose2D(pose.x + dx, pose.y + dy, pose.yaw)
        for dx in (-slack_m, slack_m)
        for dy in (-slack_m, slack_m)
    ]
    box = prism_box(camera, T_cam_floor, corners, poses)
    return None if box is None else robot_window(box, rule.margin, rule.min_side_px)


def tracked_window(
    tracker: Tracker,
    t: float,
    *,
    camera: Camera,
    T_cam_floor: Mat4,
    corners: npt.NDArray[np.float64],
    rule: RoiSpec,
    slack_m: float,
    slack_s: float,
) -> Window | None:
    """The window for a frame taken at `t` of a robot `tracker` follows: None unless its
    track is live and confirmed (a robot to find is the full-frame model's)."""
    track = tracker.track
    if track is None or not (tracker.alive(t) and tracker.confirmed()):
        return None
    speed = math.hypot(track.vx, track.vy)
    slack = slack_m + speed * (slack_s + max(0.0, t - track.t))
    return robot_window_at(camera, T_cam_floor, corners, track.predict(t), slack_m=slack, rule=rule)
