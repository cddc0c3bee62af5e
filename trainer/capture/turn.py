"""How much of a turn a capture's robot covered, from its appearance alone: a full turn
brings back the first frames' picture, so the lag at which a frame's picture returns is
the number of frames a turn takes.

Each frame is described by the grey pixels of the window all its boxes cover (the robot
spins in place, so the window is fixed and the boxes' noise does not enter), smoothed and
normalised (flicker and exposure cancel). A later frame "returns" to a reference frame
when the reference lies as close to the path between that frame and its neighbour as a
frame lies to the path between its own two neighbours: what is left is noise and the
frame spacing, not a different view. A robot that looks the same after half a turn (most
wheeled robots nearly do) comes close there too, but its details (a mast, a handle, the
raised deck) keep it farther off than a true return; on captures far sparser than a few
degrees a frame the two can no longer be told apart (docs/capture-record.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Floats = npt.NDArray[np.float64]

RETURN_RATIO = 1.0
"""A return lies within the clip's median neighbour residual. Measured on simulated Husky
captures at 2.4-7 deg a frame (docs/capture-record.md): true returns 0.4-0.6 of it, the
half-turn look-alike 1.45-7.8 (at 10-15 deg a frame both come near 1: too sparse to tell)."""
DEPARTURE = 0.5
"""A return only counts once the picture has first moved away from the reference by this
fraction of its largest distance (the next frames are always close)."""
REFERENCES = 0.125
"""The first eighth of the frames are references; the lag is the median of their returns."""


@dataclass(frozen=True)
class TurnEstimate:
    """Turns covered (None: no frame returned to a reference's picture, under a turn),
    frames per turn, and how many references found their return."""

    turns: float | None
    frames_per_turn: float | None
    references: int
    returned: int


def _segment_distance(p: Floats, a: Floats, b: Floats) -> float:
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(p - a - t * ab))


def _path_distance(d: Floats, ref: int, j: int) -> float:
    """The distance of frame `ref`'s picture to the path through frames j-1, j, j+1."""
    return min(_segment_distance(d[ref], d[j - 1], d[j]), _segment_distance(d[ref], d[j], d[j + 1]))


def _return_lag(d: Floats, ref: int, limit: float) -> float | None:
    """Frames from `ref` to its first return (None if none), the first interior frame
    past the departure whose path distance is a local minimum under `limit`."""
    n = len(d)
    dist = np.linalg.norm(d[ref + 1 :] - d[ref], axis=1)
    if len(dist) < 3:
        return None
    away = np.nonzero(dist > DEPARTURE * dist.max())[0]
    if len(away) == 0:
        return None
    start = ref + 1 + int(away[0])
    path = {j: _path_distance(d, ref, j) for j in range(max(start, 1), n - 1)}
    for j in range(max(start, 1) + 1, n - 2):
        if path[j] <= path[j - 1] and path[j] <= path[j + 1] and path[j] < limit:
            return float(j - ref)
    return None


WRAP_RATIO = 1.4
"""A clip closes into a loop when its last frame and its first sit next to each other as
frames in the clip do: each lies within 1.4 residuals of the path through the other and
its own neighbour. Measured on simulated Husky captures (cam1 and cam2, 80 and 150
frames; docs/capture-record.md): clips of one turn 0.94-1.23, clips
ending 2 to 15 frames short of it or at the half-turn look-alike 1.49-3.6."""


def _closes_loop(d: Floats, residual: float) -> bool:
    """Whether the clip is one whole turn: its end steps onto its start like any frame
    onto the next (the sequence wraps around without a seam)."""
    end_side = _segment_distance(d[-1], d[-2], d[0])
    start_side = _segment_distance(d[0], d[-1], d[1])
    return max(end_side, start_side) < WRAP_RATIO * residual


def describe(window: npt.NDArray[np.float32]) -> Floats:
    """A frame's descriptor from its grey window (already smoothed): zero mean, unit RMS."""
    v = window.astype(np.float64).ravel()
    v -= v.mean()
    return v / max(float(np.sqrt(np.mean(v * v))) * np.sqrt(v.size), 1e-9)


def estimate_turns(descriptors: Floats) -> TurnEstimate:
    """The turns covered by frames with these descriptors (N, D), in order."""
    d = np.asarray(descriptors, dtype=np.float64)
    n = len(d)
    if n < 5:
        return TurnEstimate(None, None, 0, 0)
    residual = float(
        np.median([_segment_distance(d[i], d[i - 1], d[i + 1]) for i in range(1, n - 1)])
    )
    refs = range(max(1, round(REFERENCES * n)))
    lags = [lag for r in refs if (lag := _return_lag(d, r, RETURN_RATIO * residual)) is not None]
    if not lags:
        if _closes_loop(d, residual):  # one turn: the return is the step past the end
            return TurnEstimate((n - 1) / n, float(n), len(refs), 1)
        return TurnEstimate(None, None, len(refs), 0)
    period = float(np.median(lags))
    return TurnEstimate((n - 1) / period, period, len(refs), len(lags))
