"""Lens calibration from a recording of a printed chessboard (`nerfoot lens calibrate`), and
the explicit field-of-view fallback for a camera nobody can calibrate.

The calibration is OpenCV's (Zhang's method, `calibrateCamera`, 5 distortion coefficients
k1, k2, p1, p2, k3). What is ours is the judgement of the recording: it is refused, with
what to do about it, when it cannot fix the lens: too few distinct views, corners that
leave much of the image unseen (the distortion would be extrapolated there), or board
poses too alike in tilt to separate the focal length from the board's distance.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field

from nerfoot.errors import InputError
from nerfoot.geometry import Camera, rotvec_to_matrix
from nerfoot.geometry.board import ChessBoard
from trainer.capture.frames import read_frames
from trainer.capture.views import View, find_corners, is_new, spread_out

log = logging.getLogger(__name__)

MIN_VIEWS = 8
"""Fewest distinct views calibrated from. The 9 intrinsics (fx, fy, cx, cy, 5 distortion
coefficients) need several board orientations; with fewer views the high-order terms
(k3) fit the corner noise. OpenCV's guide asks for 10 to 20."""
COVERAGE_GRID = (8, 6)
"""Columns and rows of the grid over the image that coverage counts cells of."""
MIN_COVERAGE = 0.65
"""Least fraction of the grid's cells holding a detected corner. Outside the corners'
reach the distortion is extrapolated, and a 5-coefficient polynomial extrapolated to the
image's corners is off by pixels (docs/capture-lens.md)."""
MIN_NORMAL_SPREAD_DEG = 12.0
"""Least RMS angle of the board's normals about their mean (from the calibration's view
poses). Parallel boards (all fronto-parallel, or all tilted alike) leave the focal length
and the board's distance interchangeable (docs/capture-lens.md)."""
HIGH_RMS_PX = 1.0
"""Reprojection RMS above which the corners are suspect (motion blur, rolling shutter, a
bent board): the calibration is written, with a warning."""
_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)


class LensSettings(BaseModel):
    """What `nerfoot lens calibrate` is told about the board and the recording."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    cols: int = Field(ge=2, description="inner corners along a row of the board")
    rows: int = Field(ge=2, description="inner corners down a column of the board")
    square_mm: float = Field(gt=0, description="side of a printed square, millimetres")
    sample_hz: float = Field(
        default=3.0,
        gt=0,
        description="frames examined per second of video (a waved board barely moves "
        "between frames; every image of a folder is examined)",
    )
    max_frames: int | None = Field(
        default=None, ge=1, description="stop after this many frames (needed for live streams)"
    )
    max_views: int = Field(
        default=40,
        ge=MIN_VIEWS,
        description="most views calibrated from, the most unlike each other (more add time, "
        "not accuracy)",
    )

    @property
    def board(self) -> ChessBoard:
        """The board, in metres."""
        return ChessBoard(self.cols, self.rows, self.square_mm / 1000.0)


class RecordingRefusedError(Exception):
    """The recording cannot fix the lens (exit 1): why, and what was measured."""

    def __init__(self, reason: str, figures: dict[str, Any]) -> None:
        super().__init__(reason)
        self.figures = figures


@dataclass(frozen=True)
class LensCalibration:
    """The calibrated camera and the report that goes beside it in camera.json."""

    camera: Camera
    report: dict[str, Any]


def coverage(views: list[View], width: int, height: int) -> float:
    """Fraction of the `COVERAGE_GRID` cells over the image that hold a detected corner."""
    cols, rows = COVERAGE_GRID
    corners = np.concatenate([v.corners for v in views]) if views else np.zeros((0, 2))
    cell_u = np.clip((corners[:, 0] + 0.5) * cols / width, 0, cols - 1).astype(int)
    cell_v = np.clip((corners[:, 1] + 0.5) * rows / height, 0, rows - 1).astype(int)
    return len(set(zip(cell_u.tolist(), cell_v.tolist(), strict=True))) / (cols * rows)


def normal_spread_deg(rvecs: list[npt.NDArray[np.float64]]) -> float:
    """RMS angle, degrees, of the boards' normals (camera frame) about their mean direction."""
    normals = np.array([rotvec_to_matrix(np.ravel(r))[:, 2] for r in rvecs])
    mean = normals.mean(axis=0)
    mean /= np.linalg.norm(mean)
    angles = np.arccos(np.clip(normals @ mean, -1.0, 1.0))
    return math.degrees(float(np.sqrt(np.mean(angles**2))))


def _collect(source: str, settings: LensSettings) -> tuple[list[View], tuple[int, int], int, int]:
    """The distinct views of the board in `source`, the image size, frames examined and
    frames in which the board was found."""
    board, kept = settings.board, list[View]()
    size: tuple[int, int] | None = None
    examined = found = 0
    for index, image in read_frames(source, settings.sample_hz, settings.max_frames):
        h, w = image.shape[:2]
        if size is None:
            size = (w, h)
        elif size != (w, h):
            raise InputError(
                f"frame {index} is {w}x{h}, the first was {size[0]}x{size[1]}", path=source
            )
        examined += 1
        corners = find_corners(image, board)
        if corners is None:
            continue
        found += 1
        view = View(index, corners)
        if is_new(view, kept, math.hypot(w, h)):
            kept.append(view)
    if size is None:
        raise InputError("no frames", path=source, field="SOURCE")
    views = spread_out(kept, settings.max_views, math.hypot(*size))
    log.info(
        "%s: board found in %d of %d frames examined, %d distinct views used",
        source,
        found,
        examined,
        len(views),
    )
    return views, size, examined, found


def calibrate_lens(source: str, settings: LensSettings) -> LensCalibration:
    """Calibrate the camera of a chessboard recording; `RecordingRefusedError` where the
    recording cannot fix its lens, `InputError` where the source cannot be read."""
    views, (width, height), examined, found = _collect(source, settings)
    figures: dict[str, Any] = {
        "method": "chessboard",
        "source": source,
        "board": f"{settings.cols}x{settings.rows}",
        "square_mm": settings.square_mm,
        "frames_examined": examined,
        "frames_with_board": found,
        "views": len(views),
        "coverage": coverage(views, width, height),
        "coverage_grid": "{}x{}".format(*COVERAGE_GRID),
    }
    if len(views) < MIN_VIEWS:
        raise RecordingRefusedError(
            f"only {len(views)} distinct view{'' if len(views) == 1 else 's'} of the whole "
            f"board ({found} of {examined} "
            f"frames showed it); need at least {MIN_VIEWS}: move and tilt the board between "
            "views, keep all of it in the image",
            figures,
        )
    if figures["coverage"] < MIN_COVERAGE:
        raise RecordingRefusedError(
            f"the corners reach {math.floor(100 * figures['coverage'])} % of the image "
            f"({figures['coverage_grid']} cells), need {100 * MIN_COVERAGE:.0f} %: "
            "bring the board to the image's corners and edges too",
            figures,
        )
    objects = [settings.board.object_points().astype(np.float32)] * len(views)
    images = [v.corners.astype(np.float32).reshape(-1, 1, 2) for v in views]
    rms, K, dist, rvecs, _, std, _, per_view = cv2.calibrateCameraExtended(
        objects, images, (width, height), np.eye(3), np.zeros(5), criteria=_CRITERIA
    )
    camera = Camera.from_K(K, width, height, np.ravel(dist))
    spread = normal_spread_deg([np.asarray(r, dtype=np.float64) for r in rvecs])
    figures.update(
        rms_px=float(rms),
        per_view_rms_px=[round(float(e), 4) for e in np.ravel(per_view)],
        normal_spread_deg=spread,
        std_px={k: float(s) for k, s in zip(("fx", "fy", "cx", "cy"), np.ravel(std), strict=False)},
        frames=[v.frame for v in views],
    )
    if spread < MIN_NORMAL_SPREAD_DEG:
        raise RecordingRefusedError(
            f"the board's tilt varies by only {spread:.1f} deg (RMS spread of its normals); "
            f"need {MIN_NORMAL_SPREAD_DEG:.0f} deg to fix the focal length: tilt it 30-45 deg "
            "towards and away from the camera, left, right, up and down",
            figures,
        )
    if rms > HIGH_RMS_PX:
        log.warning(
            "reprojection RMS %.2f px is high (> %.1f): blurred frames or a bent board?",
            rms,
            HIGH_RMS_PX,
        )
    log.info(
        "lens: fx %.1f fy %.1f cx %.1f cy %.1f, RMS %.3f px over %d views, coverage %.0f %%",
        camera.fx,
        camera.fy,
        camera.cx,
        camera.cy,
        rms,
        len(views),
        100 * figures["coverage"],
    )
    return LensCalibration(camera, figures)


def fov_camera(width: int, height: int, hfov_deg: float) -> LensCalibration:
    """The explicit fallback: a pinhole spanning `hfov_deg`, centred, with no distortion."""
    if not 1.0 <= hfov_deg < 180.0:
        raise InputError("must be between 1 and 180 degrees", field="--hfov")
    if width < 1 or height < 1:
        raise InputError("must be at least 1x1", field="--size")
    camera = Camera.from_hfov(width, height, hfov_deg)
    log.warning(
        "a pinhole from the field of view, not a calibration: the lens's distortion is "
        "ignored (a few pixels at the image's edges for a typical CCTV lens, see "
        "docs/capture-lens.md); calibrate with a chessboard where you can"
    )
    return LensCalibration(camera, {"method": "hfov", "hfov_deg": hfov_deg})
