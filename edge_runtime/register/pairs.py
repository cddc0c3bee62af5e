"""The robot seen by two cameras at the same time: pose pairs from a track log.

Two cameras' frames are not taken at the same instants. Each pose of camera a is paired
with camera b's pose of the same robot at that time: b's nearest frame must be within half
a frame of it, and b's poses on either side of it (two consecutive frames, no gap between
them) are interpolated to a's time. Without the interpolation a robot driving at 0.5 m/s
past cameras half a frame apart at 10 fps would pair poses 2.5 cm apart, in the direction
it drives: a bias, not noise, wherever it mostly drives one way.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from nerfoot.formats.tracks import TrackRecord

F64 = npt.NDArray[np.float64]

_GAP_FRAMES = 1.5
"""Two frames of a camera more than this many frame periods apart have a gap between
them (frames dropped, the robot unseen): nothing is interpolated across it."""


@dataclass(frozen=True)
class PosePairs:
    """The same moments as two cameras saw them: `poses_a[i]` (x, y, yaw in a's floor
    frame) and `poses_b[i]` (in b's)."""

    a: str
    b: str
    poses_a: F64
    poses_b: F64

    def __len__(self) -> int:
        return len(self.poses_a)


def _track(records: Sequence[TrackRecord], robot: str, camera: str) -> tuple[F64, F64]:
    """Times (N,) and poses (N, 3) of one robot in one camera, in time order."""
    rows = sorted(
        (r.t, r.x, r.y, r.yaw) for r in records if r.robot == robot and r.camera == camera
    )
    table = np.asarray(rows, dtype=np.float64).reshape(-1, 4)
    return table[:, 0], table[:, 1:]


def frame_period(times: F64) -> float:
    """A camera's frame period, s: the median interval between its successive records
    (a robot unseen for a while makes a few long intervals, which the median ignores);
    inf with fewer than two records."""
    steps = np.diff(times)
    steps = steps[steps > 0]
    return float(np.median(steps)) if len(steps) else float("inf")


def pair_poses(records: Sequence[TrackRecord], a: str, b: str) -> PosePairs:
    """Every pose of camera `a` with camera `b`'s pose of the same robot at that moment,
    over all robots of the log (module docstring)."""
    out_a, out_b = [], []
    for robot in sorted({r.robot for r in records}):
        t_a, p_a = _track(records, robot, a)
        t_b, p_b = _track(records, robot, b)
        if len(t_a) < 1 or len(t_b) < 2:
            continue
        period = min(frame_period(t_a), frame_period(t_b))
        after = np.searchsorted(t_b, t_a)
        inside = (after > 0) & (after < len(t_b))
        j = np.clip(after, 1, len(t_b) - 1)
        t0, t1 = t_b[j - 1], t_b[j]
        nearest = np.minimum(np.abs(t_a - t0), np.abs(t1 - t_a))
        ok = inside & (nearest <= period / 2.0) & (t1 - t0 <= _GAP_FRAMES * frame_period(t_b))
        s = ((t_a - t0) / np.where(t1 > t0, t1 - t0, 1.0))[ok]
        q0, q1 = p_b[j - 1][ok], p_b[j][ok]
        turn = np.arctan2(np.sin(q1[:, 2] - q0[:, 2]), np.cos(q1[:, 2] - q0[:, 2]))
        between = q0 + s[:, None] * (q1 - q0)
        between[:, 2] = q0[:, 2] + s * turn
        out_a.append(p_a[ok])
        out_b.append(between)
    empty = np.zeros((0, 3))
    return PosePairs(
        a,
        b,
        np.concatenate(out_a) if out_a else empty,
        np.concatenate(out_b) if out_b else empty,
    )
