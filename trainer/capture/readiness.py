"""Will training work on this capture? `nerfoot check-capture`'s verdicts, each a measured
value against a threshold tied to what the trainer needs (docs/capture-record.md).

Measured without the trainer's heavy stages, from the frames, the boxes and capture.json:
the turn covered (`trainer.capture.turn`), blur and clipped exposure inside the boxes, the
robot's size, the boxes' consistency, the camera's shake, and the metric scale.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from nerfoot.formats.capture import Capture
from trainer.capture.measures import FrameMeasures, measure, robot_size_px
from trainer.capture.turn import estimate_turns

MIN_TURNS = 0.95
"""The poses stage needs a full turn: its fallback finds the spin's period as the lag at
which the silhouettes repeat (or takes the whole clip as one turn), and SfM's circle fit
needs frames over 270 deg and does not extrapolate the headings (trainer/poses/stage.py
MIN_ARC_DEG, docs/poses.md). A clip of exactly one turn ends a frame step before its start
and reads 1 - 1/frames (0.99 at 80 frames): the bound leaves it that step."""
BLUR_RATIO = 0.5
"""A frame whose sharpness inside the box is under half the clip's median is blurred (a
fast part of the spin, the focus hunting)."""
MAX_BLURRED = 0.1
"""At most a tenth of the frames blurred: the masks' temporal consistency replaces a frame
that disagrees with both neighbours, not runs of them (docs/poses.md)."""
MAX_CLIPPED = 0.1
"""At most a tenth of the boxes' pixels clipped to black or white: a clipped pixel has no
texture for SfM's features and no colour difference from clipped floor for the masks."""
MIN_ROBOT_PX = 40.0
"""The robot at least 40 px (sqrt of box area): the smallest the poses were measured on is
cam2's ~50-px robot, where 1-2 px of outline error already cost 2-4 % of the silhouette
and 1-2 deg of tilt (docs/poses.md, "What falls short")."""
MAX_BOX_JUMP = 0.5
"""Between consecutive frames a box's centre or size moves at most half the robot's size: a
spin in place moves it a few pixels, a detector's noise a few more (the simulator's boxes:
up to 0.24 on a 64-px robot); a jump of half the robot is a box on something else, and the
masks take their seeds from the boxes."""
MAX_MISSING = 0.2
"""At most a fifth of the frames without a box: the masks interpolate missing boxes from
their neighbours (trainer/masks/boxes.py), which holds over short gaps of a slow spin."""
MAX_SHAKE_PX = 1.0
"""The background may move by at most a pixel against the first frame: the poses model a
static camera, and the masks' background is a per-pixel median over the frames, whose
edges a moving camera leaves in every frame's difference as robot."""


@dataclass(frozen=True)
class Verdict:
    """One check: what was measured, the threshold it is held to, and why it passes or not."""

    value: float | str | None
    threshold: float | None
    ok: bool
    reason: str


@dataclass(frozen=True)
class Readiness:
    """Every verdict, and whether training would work (all pass)."""

    verdicts: dict[str, Verdict]
    measures: FrameMeasures

    @property
    def ok(self) -> bool:
        """Whether every verdict passes."""
        return all(v.ok for v in self.verdicts.values())

    def to_json(self) -> dict[str, Any]:
        """`{name: {value, threshold, ok, reason}}`."""
        return {name: asdict(v) for name, v in self.verdicts.items()}


def _turn(m: FrameMeasures) -> Verdict:
    est = estimate_turns(np.array(m.descriptors))
    if est.turns is None:
        return Verdict(
            None,
            MIN_TURNS,
            False,
            "no frame returns to the first frames' picture: under a full turn; record "
            "until the robot has turned past where it started",
        )
    ok = est.turns >= MIN_TURNS
    return Verdict(
        round(est.turns, 3),
        MIN_TURNS,
        ok,
        f"the picture returns after {est.frames_per_turn:.1f} frames "
        f"({est.returned} of {est.references} reference frames): {est.turns:.2f} turns",
    )


def _blur(m: FrameMeasures) -> Verdict:
    sharp = np.array(list(m.sharpness.values()))
    median = float(np.median(sharp))
    blurred = float(np.mean(sharp < BLUR_RATIO * median))
    return Verdict(
        round(blurred, 4),
        MAX_BLURRED,
        blurred <= MAX_BLURRED,
        f"{blurred:.0%} of the boxed frames under {BLUR_RATIO:g} of the clip's median "
        f"sharpness inside the box (Laplacian variance {median:.1f})",
    )


def _exposure(m: FrameMeasures) -> Verdict:
    dark = float(np.mean(list(m.clipped_dark.values())))
    bright = float(np.mean(list(m.clipped_bright.values())))
    clipped = dark + bright
    return Verdict(
        round(clipped, 4),
        MAX_CLIPPED,
        clipped <= MAX_CLIPPED,
        f"inside the boxes {dark:.1%} of the pixels clipped dark, {bright:.1%} bright",
    )


def _size(cap: Capture) -> Verdict:
    size = robot_size_px(cap.boxes)
    return Verdict(
        round(size, 1),
        MIN_ROBOT_PX,
        size >= MIN_ROBOT_PX,
        f"the robot is {size:.0f} px (median sqrt of box area)"
        + ("" if size >= MIN_ROBOT_PX else "; move the camera closer or zoom in"),
    )


def _box_jumps(cap: Capture) -> Verdict:
    size = robot_size_px(cap.boxes)
    worst, at = 0.0, -1
    for f in sorted(cap.boxes):
        a, b = cap.boxes.get(f), cap.boxes.get(f + 1)
        if a is None or b is None:
            continue
        centre = float(np.hypot(b.center[0] - a.center[0], b.center[1] - a.center[1]))
        grow = abs(np.sqrt(b.width * b.height) - np.sqrt(a.width * a.height))
        jump = max(centre, float(grow)) / size
        if jump > worst:
            worst, at = jump, f
    return Verdict(
        round(worst, 4),
        MAX_BOX_JUMP,
        worst <= MAX_BOX_JUMP,
        f"the largest move of a box's centre or size between consecutive frames is "
        f"{worst:.2f} of the robot's size (frames {at}-{at + 1})"
        if at >= 0
        else "no two consecutive frames have boxes",
    )


def _missing(cap: Capture) -> Verdict:
    missing = 1.0 - len(cap.boxes) / cap.frame_count
    return Verdict(
        round(missing, 4),
        MAX_MISSING,
        missing <= MAX_MISSING,
        f"{cap.frame_count - len(cap.boxes)} of {cap.frame_count} frames have no box",
    )


def _shake(m: FrameMeasures) -> Verdict:
    shifts = {f: s for f, s in m.shift_px.items() if f > 0}
    if not shifts:
        return Verdict(0.0, MAX_SHAKE_PX, True, "one frame: nothing to compare")
    frame = max(shifts, key=lambda f: shifts[f])
    worst = shifts[frame]
    return Verdict(
        round(worst, 3) if np.isfinite(worst) else None,
        MAX_SHAKE_PX,
        bool(worst <= MAX_SHAKE_PX),
        f"the background outside the boxes moves by up to {worst:.2f} px against the first "
        f"frame (frame {frame})" + ("" if worst <= MAX_SHAKE_PX else "; fix the camera firmly"),
    )


def _scale(cap: Capture) -> Verdict:
    if cap.camera_height_m is not None:
        return Verdict(
            cap.camera_height_m, None, True, "scale from camera_height_m (camera above floor)"
        )
    return Verdict(cap.robot_length_m, None, True, "scale from robot_length_m (robot's length)")


def assess(cap: Capture) -> Readiness:
    """Every verdict on `cap` (a loaded, valid capture: it has boxes)."""
    m = measure(cap)
    verdicts = {
        "turns": _turn(m),
        "blur": _blur(m),
        "exposure": _exposure(m),
        "robot_size_px": _size(cap),
        "box_jumps": _box_jumps(cap),
        "missing_boxes": _missing(cap),
        "camera_shake_px": _shake(m),
        "scale": _scale(cap),
    }
    return Readiness(verdicts, m)
