"""The floor normal from the static scene's straight lines (vanishing points).

The robot's silhouettes and colours pin the camera's tilt to 0.15-0.4 degrees on a far
camera, and with `camera_height_m` every 0.1 degree towards the robot moves the spin
axis 1.25 cm along the view (docs/lab/2026-12-24-poses-sessions.md). The rest of the picture
holds a much stronger cue: a building is full of lines that are either vertical (wall
corners, table legs, door frames) or lie on and parallel to the floor (tile and plank
seams, wall bases). A family of parallel 3D lines meets in one vanishing point; a
vertical family's is the floor normal itself, a horizontal family's is perpendicular to
it. This is the classic calibration of fixed cameras from vanishing points (Caprile and
Torre 1990), applied to the one angle the spin cannot see well.

OpenCV's line segment detector (LSD) finds the segments on the undistorted background;
what is written here is the rest, for which no maintained library exists: each segment
refitted to its sub-pixel edge points, RANSAC over the segments' interpretation planes
for the vanishing directions, each one's covariance from its inliers, and their fusion
with the spin model's normal as a prior. A family is
used only when it is within `CLASSIFY_DEG` of vertical or of horizontal by that prior,
and one that disagrees with the others beyond `MAX_RESIDUAL_SIGMA` is dropped, so a
sloping line family (a ramp, stairs) cannot pull the floor.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.geometry import Camera

log = logging.getLogger(__name__)

Array = npt.NDArray[np.float64]

MIN_SEGMENT_PX = 20.0
"""Shorter segments are mostly texture; their direction is too noisy to help."""
INLIER_SINE = float(np.sin(np.deg2rad(0.5)))
"""A segment supports a vanishing direction when its interpretation plane passes within
this angle (sine) of it."""
MAX_FAMILIES = 6
"""Vanishing directions searched, strongest first."""
MIN_FAMILY_SEGMENTS = 6
"""A direction needs this many supporting segments... (a far camera's vertical family can
be two cabinet edges and four or five table legs: 7 segments on one of 26 captures)"""
MIN_FAMILY_LENGTH_PX = 250.0
"""...and this much segment length in total."""
RANSAC_PAIRS = 2000
"""Segment pairs tried per vanishing direction."""
CLASSIFY_DEG = 5.0
"""A family within this of the prior's vertical is vertical, within this of its horizontal
plane horizontal; anything else (a ramp, a slanted shelf) is left out. Measured on six
simulated captures the unused families lay 7-27 degrees from either."""
MIN_HORIZONTAL_SHARE = 0.5
"""A horizontal family with less than this share of the strongest one's segment length is
left out. On wood floors the second family is the planks' short end seams mixed with the
grain's bands: 4-10 standard deviations off horizontal on three of six captures, where
the long seams' family never was more than 1.7 (docs/poses.md)."""
MIN_SIGMA_DEG = 0.02
"""Floor on a family's direction uncertainty: lens model and rendering errors."""
PIN_SIGMA_DEG = 0.15
"""The lines pin the normal along a direction when they alone know it this well there
(0.04-0.07 deg along the long seams' direction on the simulated captures)."""
MAX_RESIDUAL_SIGMA = 4.0
"""A family whose constraint misses the fused normal by more than this many of its own
standard deviations is an outlier and is dropped (one at a time, worst first)."""
EXCLUDE_DILATE_PX = 15
"""Margin around the robot's swept region in which no segment is used."""
EDGE_REACH_PX = 2.0
"""How far to each side of an LSD segment its edge is looked for..."""
EDGE_STEP_PX = 0.25
"""...in steps of this, before the peak is interpolated."""
EDGE_END_PX = 2.0
"""Edge samples this close to a segment's ends are left out: corners bend the gradient."""
EDGE_MIN_SAMPLES = 5
"""A segment with fewer edge samples than this keeps LSD's fit."""
EDGE_WEAK = 0.3
"""Edge samples weaker than this share of the segment's median gradient are left out."""
EDGE_CLIP_SIGMA = 3.0
"""Edge samples further than this many robust deviations from the fitted line are left
out (a crossing seam, a knot in the grain), and the line refitted."""


@dataclass(frozen=True)
class LineFamily:
    """One vanishing direction (unit, camera frame), its support and how it was used."""

    direction: Array
    segments: int
    length_px: float
    sigma_deg: float
    kind: str
    """"vertical", "horizontal", "unused" or "outlier"."""


@dataclass(frozen=True)
class SceneFloor:
    """The fused floor normal (unit, camera frame, pointing up) and what it came from."""

    up: Array
    sigma_deg: float
    """Standard deviation of the fused normal along its weakest direction."""
    pinned: Array
    """(k, 3), k <= 2: the directions (unit, perpendicular to `up`) along which the lines
    alone pin the normal within `PIN_SIGMA_DEG`: one for a single floor family, two with a
    vertical family or two floor families. The images decide the rest."""
    families: list[LineFamily]

    def figures(self) -> dict[str, Any]:
        """Summary figures for the stage's metrics."""
        used = [f for f in self.families if f.kind in ("vertical", "horizontal")]
        return {
            "scene_line_families": len(used),
            "scene_line_segments": sum(f.segments for f in used),
            "scene_floor_sigma_deg": round(self.sigma_deg, 4),
            "scene_floor_pinned": len(self.pinned),
        }


def background_image(
    grey: npt.NDArray[np.uint8], masks: npt.NDArray[np.bool_], step: int = 3
) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.bool_]]:
    """The scene without the robot (the median of every `step`-th grey frame) and the
    region the robot sweeps (the union of its masks, grown), where no line is trusted."""
    median = np.median(grey[::step], axis=0).astype(np.uint8)
    kernel = np.ones((2 * EXCLUDE_DILATE_PX + 1,) * 2, np.uint8)
    swept = np.asarray(cv2.dilate(np.asarray(masks.any(axis=0), np.uint8), kernel)) > 0
    return median, swept


def detect_segments(
    grey: npt.NDArray[np.uint8], excluded: npt.NDArray[np.bool_], camera: Camera
) -> tuple[Array, Array]:
    """Line segments of the undistorted image away from `excluded` and the image border:
    their interpretation-plane normals (N, 3; unit) and lengths in pixels (N,)."""
    K = camera.K
    dist = np.asarray(camera.dist, dtype=np.float64)
    flat = np.asarray(cv2.undistort(grey, K, dist), dtype=np.uint8)
    valid = np.asarray(cv2.undistort(np.full_like(grey, 255), K, dist)) == 255
    blocked = np.asarray(cv2.undistort(excluded.astype(np.uint8) * 255, K, dist)) > 0
    blocked |= cv2.erode(valid.astype(np.uint8), np.ones((7, 7), np.uint8)) == 0
    found = cv2.createLineSegmentDetector().detect(flat)[0]
    if found is None:
        return np.zeros((0, 3)), np.zeros(0)
    segs = np.asarray(found, dtype=np.float64).reshape(-1, 4)
    length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    t = np.linspace(0.0, 1.0, 9)
    samples = segs[:, None, :2] + t[None, :, None] * (segs[:, None, 2:] - segs[:, None, :2])
    px = np.clip(samples.round().astype(int), 0, [grey.shape[1] - 1, grey.shape[0] - 1])
    clear = ~blocked[px[..., 1], px[..., 0]].any(axis=1)
    keep = clear & (length >= MIN_SEGMENT_PX)
    segs = refine_segments(flat, segs[keep])
    length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    Kinv = np.linalg.inv(K)
    ones = np.ones((len(segs), 1))
    a = np.hstack([segs[:, :2], ones]) @ Kinv.T
    b = np.hstack([segs[:, 2:], ones]) @ Kinv.T
    normals: Array = np.cross(a, b)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return normals, length


def refine_segments(grey: npt.NDArray[np.uint8], segs: Array) -> Array:
    """The segments (N, 4: x0, y0, x1, y1) refitted to the sub-pixel edge points along them.

    LSD fits a rectangle to a region of aligned gradients, and its segments' directions
    carry that region's noise: on 26 simulated captures its floor and vertical families
    were 0.05-0.1 deg off, and OpenCV's own refinement (`LSD_REFINE_ADV`) changed nothing.
    Here each segment's edge is found across it on every pixel along it (the gradient's
    peak, interpolated), and a line fitted to those points by weighted total least squares,
    clipping outliers. That halved the far camera's along-view error of the fused normal
    (docs/lab/2026-12-24-poses-sessions.md, "the lines refitted on their edges").
    """
    gx = np.asarray(cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3), dtype=np.float32)
    gy = np.asarray(cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3), dtype=np.float32)
    out = segs.copy()
    for k, seg in enumerate(segs):
        found = _edge_points(gx, gy, seg[:2], seg[2:])
        fitted = None if found is None else _fit_line(*found)
        if fitted is None:
            continue
        centre, direction = fitted
        direction = direction if direction @ (seg[2:] - seg[:2]) > 0 else -direction
        out[k, :2] = centre + ((seg[:2] - centre) @ direction) * direction
        out[k, 2:] = centre + ((seg[2:] - centre) @ direction) * direction
    return out


def _edge_points(
    gx: npt.NDArray[np.float32], gy: npt.NDArray[np.float32], a: Array, b: Array
) -> tuple[Array, Array] | None:
    """The edge's sub-pixel points along the segment a-b (one per pixel, (M, 2)) and their
    gradient strengths (M,): the peak of the gradient across the segment, interpolated
    by a parabola; None when too few are found."""
    length = float(np.linalg.norm(b - a))
    along = (b - a) / length
    across = np.array([-along[1], along[0]])
    t = np.arange(EDGE_END_PX, length - EDGE_END_PX + 1e-9, 1.0)
    if len(t) < EDGE_MIN_SAMPLES:
        return None
    offsets = np.arange(-EDGE_REACH_PX, EDGE_REACH_PX + EDGE_STEP_PX / 2, EDGE_STEP_PX)
    at = (a + t[:, None, None] * along + offsets[None, :, None] * across).astype(np.float32)
    # One channel at a time: OpenCV's two-channel float remap interpolates more coarsely.
    profile = np.asarray(cv2.remap(gx, at[..., 0], at[..., 1], cv2.INTER_LINEAR)) * across[0]
    profile += np.asarray(cv2.remap(gy, at[..., 0], at[..., 1], cv2.INTER_LINEAR)) * across[1]
    profile *= np.sign(profile.sum()) or 1.0
    found = np.argmax(profile, axis=1)
    peak = np.clip(found, 1, len(offsets) - 2)
    rows = np.arange(len(t))
    left, mid, right = (profile[rows, peak + d] for d in (-1, 0, 1))
    curve = left - 2.0 * mid + right
    shift = np.divide(0.5 * (left - right), curve, out=np.zeros_like(curve), where=curve < 0)
    good = (found == peak) & (mid > EDGE_WEAK * np.median(mid)) & (mid > 0)
    if good.sum() < EDGE_MIN_SAMPLES:
        return None
    cross = offsets[peak] + np.clip(shift, -0.5, 0.5) * EDGE_STEP_PX
    points = a + t[good, None] * along + cross[good, None] * across
    return points, mid[good].astype(np.float64)


def _fit_line(points: Array, weight: Array) -> tuple[Array, Array] | None:
    """Weighted total-least-squares line (a point on it, its unit direction) through
    `points` (N, 2), refitted without outliers; None when too few points are left."""
    for _ in range(3):
        centre = (points * weight[:, None]).sum(axis=0) / weight.sum()
        spread = ((points - centre) * weight[:, None]).T @ (points - centre)
        vectors = np.linalg.eigh(spread)[1]
        residual = (points - centre) @ vectors[:, 0]
        sigma = 1.4826 * float(np.median(np.abs(residual))) + 1e-3
        inlier = np.abs(residual) < EDGE_CLIP_SIGMA * sigma
        if inlier.all():
            break
        if inlier.sum() < EDGE_MIN_SAMPLES:
            return None
        points, weight = points[inlier], weight[inlier]
    return centre, vectors[:, 1]


def _best_direction(
    normals: Array, length: Array, rng: np.random.Generator
) -> tuple[Array, npt.NDArray[np.bool_]]:
    """RANSAC: the direction most segment length points at, refined on its inliers."""
    n = len(normals)
    i, j = rng.integers(0, n, size=(2, RANSAC_PAIRS))
    cand = np.cross(normals[i], normals[j])
    norm = np.linalg.norm(cand, axis=1)
    cand = cand[norm > 1e-9] / norm[norm > 1e-9, None]
    support = (np.abs(normals @ cand.T) < INLIER_SINE) * length[:, None]
    d = cand[int(np.argmax(support.sum(axis=0)))]
    for _ in range(5):
        inliers = np.abs(normals @ d) < INLIER_SINE
        w = length[inliers] ** 2
        M = (normals[inliers] * w[:, None]).T @ normals[inliers]
        d = np.linalg.eigh(M)[1][:, 0]
    return d, np.abs(normals @ d) < INLIER_SINE


def _covariance(d: Array, normals: Array, length: Array) -> Array:
    """Gauss-Newton covariance (3x3, in the plane perpendicular to `d`) of a direction fitted
    to segments whose residual noise falls with their length."""
    w = length**2
    r = normals @ d
    M = (normals * w[:, None]).T @ normals
    scale = float((w * r**2).sum()) / max(len(r) - 2, 1)
    P = np.eye(3) - np.outer(d, d)
    cov: Array = scale * np.linalg.pinv(P @ M @ P, rcond=1e-12)
    floor = float(np.deg2rad(MIN_SIGMA_DEG)) ** 2
    out: Array = cov + floor * P
    return out


Family = tuple[Array, Array, int, float]
"""A vanishing direction, its covariance (3x3), its segments and their length (px)."""


def line_families(normals: Array, length: Array, seed: int = 0) -> list[Family]:
    """The strongest vanishing directions: (direction, covariance, segments, length)."""
    rng = np.random.default_rng(seed)
    free = np.ones(len(normals), dtype=bool)
    out = []
    for _ in range(MAX_FAMILIES):
        idx = np.flatnonzero(free)
        if len(idx) < MIN_FAMILY_SEGMENTS:
            break
        d, inl = _best_direction(normals[idx], length[idx], rng)
        members = idx[inl]
        total = float(length[members].sum())
        if len(members) < MIN_FAMILY_SEGMENTS or total < MIN_FAMILY_LENGTH_PX:
            break
        out.append((d, _covariance(d, normals[members], length[members]), len(members), total))
        free[members] = False
    return out


def _information(kind: str, d: Array, cov: Array, up: Array) -> Array:
    """The quadratic form (3x3) a family adds on the unit normal."""
    if kind == "vertical":
        inv: Array = np.asarray(np.linalg.pinv(cov, rcond=1e-12), dtype=np.float64)
        return inv
    along: Array = np.outer(d, d) / float(up @ cov @ up)
    return along


def fuse_floor(
    families: list[Family], prior_up: Array, prior_sigma_deg: float
) -> SceneFloor | None:
    """The floor normal that best agrees with the vertical and horizontal families and the
    prior; None when no family is either."""
    prior = prior_up / np.linalg.norm(prior_up)
    kinds = []
    for d, _, _, _ in families:
        angle = min(angle_deg(d, prior), angle_deg(-d, prior))
        if angle < CLASSIFY_DEG:
            kinds.append("vertical")
        elif abs(90.0 - angle) < CLASSIFY_DEG:
            kinds.append("horizontal")
        else:
            kinds.append("unused")
    horizontal = [families[k][3] for k, kind in enumerate(kinds) if kind == "horizontal"]
    for k, kind in enumerate(kinds):
        if kind == "horizontal" and families[k][3] < MIN_HORIZONTAL_SHARE * max(horizontal):
            kinds[k] = "unused"
    prior_info = (np.eye(3) - np.outer(prior, prior)) / np.deg2rad(prior_sigma_deg) ** 2
    while True:
        used = [k for k, kind in enumerate(kinds) if kind in ("vertical", "horizontal")]
        if not used:
            return None
        lines = sum(
            (_information(kinds[k], families[k][0], families[k][1], prior) for k in used),
            np.zeros((3, 3)),
        )
        values, vectors = np.linalg.eigh(prior_info + lines)
        up = vectors[:, 0] if vectors[:, 0] @ prior > 0 else -vectors[:, 0]
        residuals = {}
        for k in used:
            d = families[k][0] if families[k][0] @ up > 0 else -families[k][0]
            err = up - d if kinds[k] == "vertical" else np.outer(d, d) @ up
            info = _information(kinds[k], d, families[k][1], up)
            residuals[k] = float(np.sqrt(max(err @ info @ err, 0.0)))
        worst = max(residuals, key=lambda k: residuals[k])
        if residuals[worst] <= MAX_RESIDUAL_SIGMA:
            break
        kinds[worst] = "outlier"
    sigma = float(np.degrees(1.0 / np.sqrt(max(values[1] - values[0], 1e-30))))
    across = np.eye(3) - np.outer(up, up)
    strength, directions = np.linalg.eigh(across @ lines @ across)
    pin = strength > np.deg2rad(PIN_SIGMA_DEG) ** -2
    out = [
        LineFamily(d, segments, round(length, 1), _sigma_deg(cov), kind)
        for (d, cov, segments, length), kind in zip(families, kinds, strict=True)
    ]
    return SceneFloor(up=up, sigma_deg=sigma, pinned=directions[:, pin].T, families=out)


def scene_floor(
    grey: npt.NDArray[np.uint8],
    masks: npt.NDArray[np.bool_],
    camera: Camera,
    prior_up: Array,
    prior_sigma_deg: float,
) -> SceneFloor | None:
    """The floor normal from the scene's lines around the robot in the grey frames (N, H, W),
    fused with `prior_up` (the spin model's); None when the scene shows no vertical or
    floor-parallel line family."""
    background, swept = background_image(grey, masks)
    normals, length = detect_segments(background, swept, camera)
    found = fuse_floor(line_families(normals, length), prior_up, prior_sigma_deg)
    if found is not None:
        log.info(
            "scene lines: %d segments, families %s; floor normal %.3f deg from the prior",
            len(normals),
            ", ".join(f"{f.kind} ({f.segments}, {f.sigma_deg:.3f} deg)" for f in found.families),
            angle_deg(found.up, prior_up),
        )
    return found


def angle_deg(a: Array, b: Array) -> float:
    """Angle between two directions, degrees."""
    cos = float(a @ b) / float(np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def _sigma_deg(cov: Array) -> float:
    """The RMS angular standard deviation (degrees) of a direction's covariance."""
    return float(np.degrees(np.sqrt(np.trace(cov) / 2.0)))
