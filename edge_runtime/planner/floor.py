"""The drivable floor of one camera: exact polygons in its floor frame plus a clearance grid.

The grid holds, per cell, a lower bound of the distance (metres) from ANY point of the cell
to the forbidden floor (negative where the cell may touch it), so a point lookup is a sound
test: `clearance_at(p) > d` proves that the disc of radius d around p is drivable.
How the bound is built (docs/planner.md):
- cells whose centre is inside the region are filled (`rasterize`), then every cell holding
  a boundary sample (rings densified at r/8) is cleared, so every boundary point lies within
  r/16 + r/sqrt(2) of a cleared cell centre;
- `cv2.distanceTransform` (exact L2) gives each cell centre its distance to the nearest
  cleared centre; subtracting sqrt(2) r + r/16 (point to its cell centre, boundary point to
  a cleared centre) makes it a lower bound of the distance to the forbidden floor, and <= 0
  anywhere off the floor;
- within `_EXACT_BAND_M` of the boundary, where tightness matters, free cells get the exact
  distance of their centre to the boundary (shapely, via an STRtree of its segments) minus
  r/sqrt(2) instead, which halves the bound's slack there.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, TypeAlias

import cv2
import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from nerfoot.geometry import Camera, floor_metres_per_pixel, floor_to_image, image_to_floor
from nerfoot.geometry.polygon import rasterize
from nerfoot.geometry.types import Mat4, Points2

log = logging.getLogger(__name__)

_BOUNDARY_STEP = 1.0 / 8.0  # spacing of boundary samples (in cells) when clearing boundary cells
_PAD_CELLS = 3  # forbidden cells around the region, so off-grid lookups read forbidden floor
_NEAR_M = 0.05  # floor points closer than this in front of a camera are not drawn in its image
_EXACT_BAND_M = 0.12  # within this of the boundary, cells get exact distances (shapely)
_ALLOWANCE_ROWS = 32  # grid rows whose pose-error allowance is computed together

PolygonLike: TypeAlias = BaseGeometry | Sequence[Sequence[float]] | npt.NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class DrivableFloor:
    """Where the robot may be: `region` (exact, floor frame) and its clearance grid."""

    region: MultiPolygon
    resolution: float
    origin: tuple[float, float]
    """Floor (x, y) of the centre of grid cell (row 0, column 0)."""
    clearance: npt.NDArray[np.float32]
    """(rows, cols) lower bound of the distance to forbidden floor from any point of the cell."""
    source_mask: tuple[Camera, Mat4, npt.NDArray[np.uint8]] | None = None
    pose_error_px: float = 0.0
    """The pose error (image pixels) `allowance` was made for (`allowing`)."""
    allowance: npt.NDArray[np.float32] | None = None
    """(rows, cols) metres of pose error of a robot whose origin is in the cell, or None"""
    _image_masks: dict[tuple[Any, ...], npt.NDArray[np.uint8]] = field(
        default_factory=dict, repr=False
    )

    @classmethod
    def from_polygons(
        cls, polygons: Iterable[PolygonLike], resolution: float = 0.01
    ) -> DrivableFloor:
        """From drivable polygons in the floor frame: shapely geometries (holes allowed) or
        `[[x, y], ...]` outlines; overlapping polygons are merged."""
        region = _as_region(polygons)
        return cls._build(region, resolution)

    @classmethod
    def from_floor_mask(
        cls,
        mask: npt.NDArray[Any],
        origin: tuple[float, float],
        mask_resolution: float,
        resolution: float = 0.01,
    ) -> DrivableFloor:
        """From a mask image laid on the floor: pixel (0, 0) centre at floor `origin`, image
        columns along floor x, rows along floor y, `mask_resolution` metres per pixel."""
        rings = _mask_rings(mask)
        polys = [
            [
                [
                    (origin[0] + u * mask_resolution, origin[1] + v * mask_resolution)
                    for u, v in ring
                ]
                for ring in outline
            ]
            for outline in rings
        ]
        return cls._build(_rings_region(polys), resolution)

    @classmethod
    def from_image_mask(
        cls,
        mask: npt.NDArray[Any],
        camera: Camera,
        T_cam_floor: Mat4,
        resolution: float = 0.01,
        max_range_m: float = 15.0,
    ) -> DrivableFloor:
        """From a drivable mask in the camera image (nonzero = drivable), mapped to the floor
        through the camera (lens distortion included); pixels above the horizon or whose floor
        point is farther than `max_range_m` from the camera's foot are not drivable."""
        m = np.asarray(mask)
        if m.shape != (camera.height, camera.width):
            raise ValueError(f"mask is {m.shape[::-1]}, camera is {camera.width}x{camera.height}")
        binary = np.where(m > 0, 255, 0).astype(np.uint8)
        vv, uu = np.mgrid[0 : camera.height, 0 : camera.width]
        uv = np.stack([uu.ravel(), vv.ravel()], axis=1).astype(np.float64)
        xy = image_to_floor(camera, T_cam_floor, uv)
        foot = np.linalg.inv(T_cam_floor)[:2, 3]
        with np.errstate(invalid="ignore"):
            near = np.linalg.norm(xy - foot, axis=1) <= max_range_m
        binary[~near.reshape(binary.shape)] = 0
        rings = _mask_rings(binary)
        polys = []
        for outline in rings:
            polys.append(
                [image_to_floor(camera, T_cam_floor, np.asarray(r, float)) for r in outline]
            )
        floor = cls._build(_rings_region(polys), resolution, (camera, T_cam_floor, binary))
        return floor

    @classmethod
    def _build(
        cls,
        region: MultiPolygon,
        resolution: float,
        source: tuple[Camera, Mat4, npt.NDArray[np.uint8]] | None = None,
    ) -> DrivableFloor:
        if not resolution > 0.0:
            raise ValueError("resolution must be positive")
        if region.is_empty:
            raise ValueError("the drivable floor is empty")
        r = float(resolution)
        x0, y0, x1, y1 = region.bounds
        ox, oy = x0 - _PAD_CELLS * r, y0 - _PAD_CELLS * r
        cols = math.ceil((x1 - ox) / r) + _PAD_CELLS + 1
        rows = math.ceil((y1 - oy) / r) + _PAD_CELLS + 1
        if rows * cols > 60_000_000:
            raise ValueError(f"floor grid {cols}x{rows} at {r} m is too large; coarsen resolution")
        free = np.zeros((rows, cols), np.uint8)
        for poly in region.geoms:
            outer = rasterize(_to_grid(poly.exterior.coords, ox, oy, r), cols, rows)
            for hole in poly.interiors:
                outer[rasterize(_to_grid(hole.coords, ox, oy, r), cols, rows) > 0] = 0
            free |= outer
        boundary = _densify_rings(region, r * _BOUNDARY_STEP)
        ij = np.rint(_to_grid(boundary, ox, oy, r)).astype(np.intp)
        free[np.clip(ij[:, 1], 0, rows - 1), np.clip(ij[:, 0], 0, cols - 1)] = 0
        dist: npt.NDArray[np.float32] = cv2.distanceTransform(
            free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE
        ).astype(np.float32)
        bound = math.sqrt(2.0) * r + 0.5 * r * _BOUNDARY_STEP
        clearance = (dist * np.float32(r) - np.float32(bound)).astype(np.float32)
        _tighten_near_boundary(clearance, dist, region, (ox, oy), r)
        shapely.prepare(region)  # `contains` runs on every plan
        log.debug("floor grid %dx%d at %.3f m, area %.2f m^2", cols, rows, r, region.area)
        return cls(
            region=region, resolution=r, origin=(ox, oy), clearance=clearance, source_mask=source
        )

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of the grid."""
        rows, cols = self.clearance.shape
        return int(rows), int(cols)

    def clearance_at(self, xy: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Lower bound (metres) of the distance from each floor point (N, 2) to forbidden floor."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return self.lookup(p[:, 0], p[:, 1]).astype(np.float64)

    def lookup(
        self, x: npt.NDArray[np.float64], y: npt.NDArray[np.float64]
    ) -> npt.NDArray[np.float32]:
        """`clearance_at` on coordinate arrays of any shape."""
        inv = 1.0 / self.resolution
        return self.lookup_grid((x - self.origin[0]) * inv + 1j * ((y - self.origin[1]) * inv))

    def lookup_grid(self, z: npt.NDArray[np.complex128]) -> npt.NDArray[np.float32]:
        """Clearance at grid coordinates `col + 1j * row` (the planner's inner loop).

        Off-grid points read a border cell, which is forbidden (the grid has a forbidden pad).
        """
        out: npt.NDArray[np.float32] = self._flat[self._cells(z)]
        return out

    def _cells(self, z: npt.NDArray[np.complex128]) -> npt.NDArray[np.intp]:
        """Flat indices of the cells holding grid coordinates `z`, clipped to the grid."""
        rows, cols = self.clearance.shape
        j = z.real + 0.5
        np.clip(j, 0.0, cols - 1, out=j)
        i = z.imag + 0.5
        np.clip(i, 0.0, rows - 1, out=i)
        flat = i.astype(np.intp)
        flat *= cols
        flat += j.astype(np.intp)
        return flat

    @property
    def _flat(self) -> npt.NDArray[np.float32]:
        return self.clearance.reshape(-1)

    def allowing(self, camera: Camera, T_cam_floor: Mat4, pose_error_px: float) -> DrivableFloor:
        """This floor for a robot that `camera` may see up to `pose_error_px` image pixels
        from where it stands: `allowance` holds, per cell, the floor those pixels span there
        (`floor_metres_per_pixel`), and the check keeps that much more clearance for a
        robot whose origin is in the cell (`allowance_grid`), so a pose it admits is on the
        floor wherever within that error the robot truly is. Infinite where the camera
        does not see the floor."""
        if not pose_error_px > 0.0:
            return self
        rows, cols = self.shape
        r = self.resolution
        allowance = np.empty((rows, cols), np.float32)
        xs = self.origin[0] + r * np.arange(cols)
        # a band of rows at a time: a whole room's grid at once held tens of megabytes of
        # temporaries, which a long-running daemon keeps as RSS
        for top in range(0, rows, _ALLOWANCE_ROWS):
            ys = self.origin[1] + r * np.arange(top, min(rows, top + _ALLOWANCE_ROWS))
            band = np.column_stack([np.tile(xs, len(ys)), np.repeat(ys, cols)])
            metres = floor_metres_per_pixel(camera, T_cam_floor, band).reshape(len(ys), cols)
            allowance[top : top + len(ys)] = np.where(
                np.isfinite(metres), pose_error_px * metres, np.inf
            )
        log.debug("floor allows %.2f px of pose error", pose_error_px)
        return replace(self, pose_error_px=pose_error_px, allowance=allowance)

    def allowance_grid(self, z: npt.NDArray[np.complex128]) -> npt.NDArray[np.float32]:
        """The pose-error allowance (metres) of robot origins at grid coordinates `z`
        (`col + 1j * row`, as `lookup_grid`); 0 everywhere without one."""
        if self.allowance is None:
            return np.zeros(z.shape, np.float32)
        out: npt.NDArray[np.float32] = self.allowance.reshape(-1)[self._cells(z)]
        return out

    def contains(self, polygon_xy: Points2) -> bool:
        """Whether the polygon (N, 2), floor frame, lies inside the drivable region (exact)."""
        return bool(self.region.contains(Polygon(polygon_xy)))

    def image_mask(self, camera: Camera, T_cam_floor: Mat4) -> npt.NDArray[np.uint8]:
        """The drivable region as seen in the camera image (255 = drivable floor); the mask it
        came from when built from this camera's image mask. Cached per camera."""
        if self.source_mask is not None:
            cam, T, mask = self.source_mask
            if cam == camera and np.array_equal(T, T_cam_floor):
                return mask
        key = (camera, np.asarray(T_cam_floor, dtype=np.float64).tobytes())
        cached = self._image_masks.get(key)
        if cached is None:
            cached = _draw_in_image(self.region, camera, T_cam_floor, self.resolution)
            self._image_masks[key] = cached
        return cached


def _tighten_near_boundary(
    clearance: npt.NDArray[np.float32],
    dist: npt.NDArray[np.float32],
    region: MultiPolygon,
    origin: tuple[float, float],
    r: float,
) -> None:
    """Exact centre-to-boundary distances (minus the half cell diagonal) near the boundary."""
    ii, jj = np.nonzero((dist > 0) & (dist * r <= _EXACT_BAND_M))
    if ii.size == 0:
        return
    xs, ys = origin[0] + jj * r, origin[1] + ii * r
    rings = [poly.exterior for poly in region.geoms] + [
        h for p in region.geoms for h in p.interiors
    ]
    segments = np.concatenate(
        [np.stack([c[:-1], c[1:]], axis=1) for c in (np.asarray(ring.coords) for ring in rings)]
    )
    tree = shapely.STRtree(shapely.linestrings(segments))
    _, d = tree.query_nearest(shapely.points(xs, ys), return_distance=True, all_matches=False)
    inside = shapely.contains_xy(region, xs, ys)
    exact = (np.where(inside, d, -d) - r / math.sqrt(2.0)).astype(np.float32)
    clearance[ii, jj] = np.maximum(clearance[ii, jj], exact)


def _as_region(polygons: Iterable[PolygonLike]) -> MultiPolygon:
    parts: list[BaseGeometry] = []
    for i, p in enumerate(polygons):
        geom = p if isinstance(p, BaseGeometry) else Polygon(np.asarray(p, dtype=np.float64))
        if not isinstance(geom, Polygon | MultiPolygon):
            raise ValueError(f"polygon {i} is a {geom.geom_type}, not a polygon")
        if not geom.is_valid:
            raise ValueError(f"polygon {i} is invalid: {shapely.is_valid_reason(geom)}")
        parts.append(geom)
    return _polygonal(shapely.union_all(parts))


def _polygonal(geom: BaseGeometry) -> MultiPolygon:
    if isinstance(geom, Polygon):
        return MultiPolygon([geom])
    if isinstance(geom, MultiPolygon):
        return geom
    polys = [g for g in getattr(geom, "geoms", []) if isinstance(g, Polygon) and g.area > 0]
    return MultiPolygon(polys)


def _mask_rings(mask: npt.NDArray[Any]) -> list[list[npt.NDArray[np.float64]]]:
    """Outlines of a binary mask as [exterior, *holes] pixel-centre rings (OpenCV contours)."""
    binary = (np.asarray(mask) > 0).astype(np.uint8)
    contours, hierarchy = cv2.findContours(binary, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if hierarchy is None:
        return []
    out: list[list[npt.NDArray[np.float64]]] = []
    h = hierarchy[0]
    for i, c in enumerate(contours):
        if h[i][3] >= 0 or len(c) < 3:
            continue
        rings = [c.reshape(-1, 2).astype(np.float64)]
        child = h[i][2]
        while child >= 0:
            if len(contours[child]) >= 3:
                rings.append(contours[child].reshape(-1, 2).astype(np.float64))
            child = h[child][0]
        out.append(rings)
    return out


def _rings_region(outlines: Sequence[Sequence[npt.ArrayLike]]) -> MultiPolygon:
    polys: list[BaseGeometry] = []
    for rings in outlines:
        ext = np.asarray(rings[0], dtype=np.float64)
        if len(ext) < 3 or not np.all(np.isfinite(ext)):
            continue
        shell = shapely.make_valid(Polygon(ext))
        for hole in rings[1:]:
            h = np.asarray(hole, dtype=np.float64)
            if len(h) >= 3 and np.all(np.isfinite(h)):
                shell = shell.difference(shapely.make_valid(Polygon(h)))
        polys.append(shell)
    if not polys:
        raise ValueError("the mask has no drivable area")
    return _polygonal(shapely.union_all(polys))


def _to_grid(xy: Any, ox: float, oy: float, r: float) -> npt.NDArray[np.float64]:
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    out: npt.NDArray[np.float64] = (p - np.array([ox, oy])) / r
    return out


def _densify_rings(region: MultiPolygon, step: float) -> Points2:
    pts = []
    for poly in region.geoms:
        for ring in (poly.exterior, *poly.interiors):
            pts.append(np.asarray(shapely.segmentize(ring, step).coords, dtype=np.float64))
    return np.concatenate(pts, axis=0)


def _front_halfplane(T_cam_floor: Mat4, extent: float) -> Polygon:
    """The floor points at least `_NEAR_M` in front of the camera, as a large polygon."""
    r3, t3 = np.asarray(T_cam_floor)[2, :2], float(np.asarray(T_cam_floor)[2, 3])
    n = float(np.linalg.norm(r3))
    if n < 1e-9:  # optical axis parallel to the floor normal... the camera looks straight down
        return Polygon([(-extent, -extent), (extent, -extent), (extent, extent), (-extent, extent)])
    d = r3 / n
    base = d * (_NEAR_M - t3) / n  # closest floor point on the line z_cam = _NEAR_M
    side = np.array([-d[1], d[0]])
    corners = [
        base - side * extent,
        base + side * extent,
        base + side * extent + d * extent,
        base - side * extent + d * extent,
    ]
    return Polygon([tuple(c) for c in corners])


def _draw_in_image(
    region: MultiPolygon, camera: Camera, T_cam_floor: Mat4, step: float
) -> npt.NDArray[np.uint8]:
    x0, y0, x1, y1 = region.bounds
    extent = 4.0 * (abs(x0) + abs(x1) + abs(y0) + abs(y1) + 1.0)
    visible = _polygonal(region.intersection(_front_halfplane(T_cam_floor, extent)))
    mask = np.zeros((camera.height, camera.width), np.uint8)
    for poly in visible.geoms:
        ext = np.asarray(shapely.segmentize(poly.exterior, step).coords)
        outer = rasterize(floor_to_image(camera, T_cam_floor, ext), camera.width, camera.height)
        for hole in poly.interiors:
            h = np.asarray(shapely.segmentize(hole, step).coords)
            outer[
                rasterize(floor_to_image(camera, T_cam_floor, h), camera.width, camera.height) > 0
            ] = 0
        mask |= outer
    return mask
