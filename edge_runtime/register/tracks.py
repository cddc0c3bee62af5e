"""Registration from the robot itself: each overlap of two cameras fitted as a rigid 2D
transform to the robot's pose pairs (`pairs`), and every camera reached from the reference
through the overlap graph.

The chain to each camera is its path of least summed translation standard error (RMS
residual over the square root of the inliers: a well-seen, long overlap is a short edge),
Dijkstra over the graph of overlaps that passed; the paths form a spanning tree rooted at
the reference. The reference's site pose is the one given (another registration put it in
the site frame), else the site origin.
"""

from __future__ import annotations

import heapq
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from edge_runtime.register.pairs import PosePairs, pair_poses
from nerfoot.formats.site import Residuals, SiteCamera
from nerfoot.formats.tracks import TrackRecord
from nerfoot.geometry import Pose2D
from nerfoot.geometry.rigid import RigidFit, fit_rigid

log = logging.getLogger(__name__)

INLIER_M = 0.05
"""A pose pair is an inlier of an overlap's fit when the fit carries a's position to
within 5 cm of b's: about three times the spread of the gateway's pose fit on a robot
seen well (docs/site.md, Measured), far below the wrong matches RANSAC must drop (the
half-turn flips and the wrong components, tens of centimetres off)."""
MIN_PAIRS = 20
"""Fewest inlier pairs an overlap needs: two seconds of the robot in both views at 10 fps."""
MIN_SPREAD_M = 0.2
"""Least RMS distance of an overlap's inliers from their centroid: with the pose fit's
centimetre of noise and MIN_PAIRS pairs, a rotation error of about 0.6 degrees. A robot
standing still in the overlap fixes no heading."""


@dataclass(frozen=True)
class Overlap:
    """Two cameras' overlap: their pose pairs and the fit `T_b_a` (None: too few pairs, or
    the fit refused), and why it is not used, if it is not."""

    pairs: PosePairs
    fit: RigidFit | None
    refused: str | None

    @property
    def cameras(self) -> tuple[str, str]:
        """(a, b): the fit maps a's floor frame into b's."""
        return self.pairs.a, self.pairs.b

    def residuals(self) -> Residuals:
        """The fit's residuals, as the site file records them (a fitted overlap only),
        with the heading check: b's yaw against a's carried through the fit."""
        fit = self.fit
        assert fit is not None
        carried = self.pairs.poses_a[fit.inliers, 2] + fit.transform.yaw
        turn = self.pairs.poses_b[fit.inliers, 2] - carried
        wrapped = np.arctan2(np.sin(turn), np.cos(turn))
        return Residuals.of(fit, math.degrees(float(np.sqrt(np.mean(wrapped**2)))))

    def cost(self) -> float:
        """The edge's length in the chain: the fitted translation's standard error, m."""
        assert self.fit is not None
        return self.fit.rms_m / math.sqrt(self.fit.inlier_count)


def fit_overlap(pairs: PosePairs, threshold_m: float = INLIER_M) -> Overlap:
    """The rigid fit of one overlap's pose pairs, refused (with the reason) below
    `MIN_PAIRS` inliers or `MIN_SPREAD_M` of spread."""
    if len(pairs) < MIN_PAIRS:
        return Overlap(pairs, None, f"{len(pairs)} pose pairs, {MIN_PAIRS} needed")
    try:
        fit = fit_rigid(pairs.poses_a[:, :2], pairs.poses_b[:, :2], threshold_m)
    except ValueError as exc:
        return Overlap(pairs, None, str(exc))
    if fit.inlier_count < MIN_PAIRS:
        return Overlap(pairs, fit, f"{fit.inlier_count} inliers, {MIN_PAIRS} needed")
    if fit.spread_m < MIN_SPREAD_M:
        return Overlap(
            pairs, fit, f"the robot's poses spread {fit.spread_m:.2f} m, {MIN_SPREAD_M} needed"
        )
    return Overlap(pairs, fit, None)


def overlaps(
    records: Sequence[TrackRecord], cameras: Sequence[str], threshold_m: float = INLIER_M
) -> list[Overlap]:
    """Every pair of `cameras` the robot was seen by at the same time, fitted."""
    out = []
    for i, a in enumerate(cameras):
        for b in cameras[i + 1 :]:
            pairs = pair_poses(records, a, b)
            if len(pairs):
                out.append(fit_overlap(pairs, threshold_m))
    return out


def chain(
    found: Sequence[Overlap], reference: str, reference_pose: SiteCamera | None = None
) -> dict[str, SiteCamera]:
    """Each camera reachable from `reference` through the fitted overlaps, in the site
    frame (module docstring); the reference at `reference_pose` where given, else the
    site origin. A heap-based Dijkstra by hand: the gateway install has no graph library
    (networkx and scipy are not among its dependencies), and the graph is a handful of
    cameras."""
    edges: dict[str, list[tuple[str, Overlap]]] = {}
    for overlap in found:
        if overlap.refused is None:
            a, b = overlap.cameras
            edges.setdefault(a, []).append((b, overlap))
            edges.setdefault(b, []).append((a, overlap))
    placed = {reference: reference_pose or SiteCamera.of(Pose2D(0.0, 0.0, 0.0), "reference")}
    distance = {reference: 0.0}
    heap: list[tuple[float, int, str, str]] = []
    offered: list[Overlap] = []
    """heap entries' overlaps, by the entry's number (which also breaks ties in order)"""

    def offer(camera: str) -> None:
        for other, overlap in edges.get(camera, []):
            cost = distance[camera] + overlap.cost()
            if other not in placed and cost < distance.get(other, math.inf):
                distance[other] = cost
                heapq.heappush(heap, (cost, len(offered), other, camera))
                offered.append(overlap)

    offer(reference)
    while heap:
        _, number, camera, parent = heapq.heappop(heap)
        if camera in placed:
            continue
        overlap = offered[number]
        assert overlap.fit is not None
        T_b_a = overlap.fit.transform
        # T_parent_camera: the fit maps a's frame into b's, read from whichever end is the parent
        T_parent_camera = T_b_a if overlap.cameras == (camera, parent) else T_b_a.inverse()
        T_site = placed[parent].T_site_floor.compose(T_parent_camera)
        placed[camera] = SiteCamera.of(T_site, "tracks", via=parent, residuals=overlap.residuals())
        offer(camera)
    return placed
