"""The robot's footprint from the field: opacity along vertical rays, thresholded, outlined.

Columns of the field are integrated from the top of the robot's box down to a few
centimetres above the floor (so the floor and shadows, which masks may include, never
count); gaps narrower than 2 cm between the opaque columns are closed, as in the truth
footprint, and their outer contour becomes a polygon in metres in the robot frame. The
polygon is simplified only outward and checked to contain every opaque cell, so it is
never smaller than what the field saw.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt
import shapely
import torch
from pydantic import Field
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.geometry.base import BaseGeometry

from nerfoot.geometry import Footprint
from nerfoot.geometry.polygon import FOOTPRINT_GAP_M, close_gaps
from trainer.nerf.field import RadianceField
from trainer.nerf.render import RayBatch, render_chunked
from trainer.pipeline.settings import Settings

log = logging.getLogger(__name__)


class FootprintSettings(Settings):
    """How the footprint is read off the field."""

    cell_m: float = Field(
        default=0.0025,
        description="Size of a column (a pixel of the downward view), metres.",
    )
    floor_clearance_m: float = Field(
        default=0.03,
        description=(
            "Density below this height is ignored: the floor and shadows that masks may include. "
            "Stage nerf stands the robot on z = 0 to about 1 cm; a shadow on the floor blurs up "
            "by a voxel (9 mm at the quick profile): 3 cm keeps both out. A robot's outline is "
            "set by its body and its wheels' widest part (a Husky tyre, radius 17.8 cm, reaches "
            "10 cm either side of its axle 3 cm up), so it does not depend on this height "
            "(measured on Husky fields: 1 to 5 cm give the same outline)."
        ),
    )
    threshold: float = Field(
        default=0.5,
        description="A column whose opacity exceeds this is robot.",
    )
    simplify_m: float = Field(
        default=0.003,
        description=(
            "Douglas-Peucker tolerance of the outline (its edges then move outward to cover)."
        ),
    )
    gap_m: float = Field(
        default=FOOTPRINT_GAP_M,
        description=(
            "Gaps narrower than this are closed, as in the truth footprint (a planning outline)."
        ),
    )


@dataclass
class FootprintResult:
    """The footprint and what it was read from."""

    footprint: Footprint
    height_m: float
    opacity: npt.NDArray[np.float32]
    """(rows, cols) column opacity; row 0 is the largest x, column 0 the largest y."""
    solid: npt.NDArray[np.bool_]
    """(rows, cols) the columns counted as robot: opaque, with gaps under `gap_m` closed."""
    colour: npt.NDArray[np.float32]
    """(rows, cols, 3) the downward view of the field, RGB in [0, 1]."""
    origin: tuple[float, float]
    """(x, y) of the centre of cell (row 0, col 0)."""
    cell_m: float

    def to_pixels(self, xy: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Robot-frame points (N, 2) to (col, row) pixel coordinates of the downward view."""
        x0, y0 = self.origin
        return np.stack([(y0 - xy[:, 1]) / self.cell_m, (x0 - xy[:, 0]) / self.cell_m], axis=1)


def _columns(
    fld: RadianceField, cell: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Column centres: x descending (rows), y descending (cols), over the field's box."""
    lo, hi = fld.box_min.cpu().numpy(), fld.box_max.cpu().numpy()
    xs = np.arange(hi[0], lo[0], -cell)
    ys = np.arange(hi[1], lo[1], -cell)
    return xs, ys


@torch.no_grad()
def column_opacity(
    fld: RadianceField, settings: FootprintSettings
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32], tuple[float, float]]:
    """Opacity of every vertical column above the clearance, and the top surface height."""
    xs, ys = _columns(fld, settings.cell_m)
    lo, hi = fld.box_min.cpu().numpy(), fld.box_max.cpu().numpy()
    dz = fld.voxel_length * 0.5
    zs = np.arange(hi[2], max(lo[2], settings.floor_clearance_m), -dz)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    plane = torch.as_tensor(np.stack([X.ravel(), Y.ravel()], axis=1), dtype=torch.float32)
    plane = plane.to(fld.box_min.device)
    depth = torch.zeros(plane.shape[0], device=plane.device)
    height = torch.zeros(plane.shape[0], device=plane.device)
    scale = dz / fld.unit_length
    for z in zs:
        pts = torch.cat([plane, torch.full_like(plane[:, :1], float(z))], dim=1)
        occ = fld.occupied(pts)
        tau = torch.zeros_like(depth)
        if bool(occ.any()):
            tau[occ] = fld.optical_depth(pts[occ]) * scale
        depth += tau
        reached = (height == 0) & (1.0 - torch.exp(-depth) > settings.threshold)
        height[reached] = float(z)
    opacity = (1.0 - torch.exp(-depth)).view(len(xs), len(ys)).cpu().numpy()
    return (
        opacity.astype(np.float32),
        height.view(len(xs), len(ys)).cpu().numpy(),
        (
            float(xs[0]),
            float(ys[0]),
        ),
    )


@torch.no_grad()
def downward_view(fld: RadianceField, cell: float) -> npt.NDArray[np.float32]:
    """The field seen straight from above (orthographic), RGB on black (rows, cols, 3)."""
    xs, ys = _columns(fld, cell)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    top = float(fld.box_max[2]) + 0.01
    origins = np.stack([X.ravel(), Y.ravel(), np.full(X.size, top)], axis=1)
    device = fld.box_min.device
    o = torch.as_tensor(origins, dtype=torch.float32, device=device)
    d = torch.tensor([0.0, 0.0, -1.0], device=device).expand_as(o)
    rgb, _ = render_chunked(fld, RayBatch(o, d))
    return rgb.clamp(0, 1).view(len(xs), len(ys), 3).cpu().numpy().astype(np.float32)


def outline(
    solid: npt.NDArray[np.bool_], origin: tuple[float, float], settings: FootprintSettings
) -> ShapelyPolygon:
    """The outer outline (metres) of the largest blob of a column mask, holes filled.

    Call it with the mask's gaps closed (`close_gaps`), as the truth footprint is. The
    polygon through the boundary cells' centres is grown by half a cell diagonal, so it
    covers every cell square, then simplified outward (`simplify_outward`), so it still
    covers every cell.
    """
    count, labels, stats, _ = cv2.connectedComponentsWithStats(
        solid.astype(np.uint8), connectivity=8
    )
    if count < 2:
        raise ValueError("the field has no opaque column above the floor: no footprint")
    blob = (labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))).astype(np.uint8)
    contours, _ = cv2.findContours(blob, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    ring = max(contours, key=cv2.contourArea).reshape(-1, 2).astype(np.float64)
    cell = settings.cell_m
    x0, y0 = origin
    xy = np.stack([x0 - ring[:, 1] * cell, y0 - ring[:, 0] * cell], axis=1)
    cells = _cell_union(blob, origin, cell)
    base = (
        ShapelyPolygon(xy).buffer(cell * np.sqrt(0.5), join_style="mitre")
        if len(xy) >= 3
        else cells
    )
    base = ShapelyPolygon(_largest(base.union(cells)).exterior)
    simple = simplify_outward(base, settings.simplify_m)
    if simple is None:
        log.warning("simplified footprint did not cover the field's columns; kept unsimplified")
        simple = base
    return ShapelyPolygon(simple.exterior)


def simplify_outward(poly: ShapelyPolygon, tol: float) -> ShapelyPolygon | None:
    """Douglas-Peucker at `tol`, then every kept edge moved outward just enough to cover the
    stretch of outline it replaced; None if the result does not cover `poly`.

    Hand-written: shapely's simplification cuts inward as often as outward, and growing the
    polygon by `tol` first (which covers it too) adds `tol` everywhere, where this adds
    only what each edge needs (nothing along straight runs).
    """
    ring = np.asarray(shapely.geometry.polygon.orient(poly, 1.0).exterior.coords)[:-1]
    index = {(float(x), float(y)): i for i, (x, y) in enumerate(ring)}
    kept_xy = np.asarray(poly.simplify(tol, preserve_topology=True).exterior.coords)[:-1]
    found = [index.get((float(x), float(y))) for x, y in kept_xy]
    kept = sorted(i for i in found if i is not None)
    if len(kept) < 3 or len(kept) < len(found):
        return None
    n, m = len(ring), len(kept)
    lines = []  # per kept edge: start point, unit direction, outward offset
    for k in range(m):
        i, j = kept[k], kept[(k + 1) % m]
        chain = ring[np.arange(i, j + 1 if j > i else j + n + 1) % n]
        a, b = chain[0], chain[-1]
        u = (b - a) / np.linalg.norm(b - a)
        normal = np.array([u[1], -u[0]])  # right of a counter-clockwise edge: outside
        lines.append((a, u, normal, max(0.0, float(((chain - a) @ normal).max()))))
    pts: list[npt.NDArray[np.float64]] = []
    for k in range(m):
        a1, u1, n1, d1 = lines[k - 1]
        a2, u2, n2, d2 = lines[k]
        v = ring[kept[k]]
        cross = u1[0] * u2[1] - u1[1] * u2[0]
        if abs(cross) > 1e-6:
            p1, p2 = a1 + d1 * n1, a2 + d2 * n2
            d = p2 - p1
            corner = p1 + (d[0] * u2[1] - d[1] * u2[0]) / cross * u1
            if np.linalg.norm(corner - v) <= max(d1, d2) + 2.0 * tol:
                pts.append(corner)
                continue
        pts.extend([v + d1 * n1, v + d2 * n2])  # (nearly) parallel or a spike: bevel
    out = ShapelyPolygon(np.asarray(pts))
    if not out.is_valid or not out.buffer(1e-9).covers(poly):
        return None
    return out


def _cell_union(
    blob: npt.NDArray[np.uint8], origin: tuple[float, float], cell: float
) -> BaseGeometry:
    """The union of the blob's boundary cells as squares (what the outline must cover)."""
    edge = blob - cv2.erode(blob, np.ones((3, 3), np.uint8))
    rows, cols = np.nonzero(edge)
    x0, y0 = origin
    xc, yc = x0 - rows * cell, y0 - cols * cell
    h = cell / 2
    boxes = shapely.box(xc - h, yc - h, xc + h, yc + h)
    return shapely.union_all(boxes)


def _largest(geom: BaseGeometry) -> ShapelyPolygon:
    """The largest polygon of a geometry (buffers of thin shapes can split)."""
    if isinstance(geom, ShapelyPolygon):
        return geom
    polys = [g for g in getattr(geom, "geoms", []) if isinstance(g, ShapelyPolygon)]
    if not polys:
        raise ValueError("footprint outline is empty")
    return max(polys, key=lambda p: p.area)


def extract_footprint(fld: RadianceField, settings: FootprintSettings) -> FootprintResult:
    """The footprint, the robot's height and the downward view of a trained field."""
    opacity, heights, origin = column_opacity(fld, settings)
    solid = close_gaps(opacity > settings.threshold, settings.gap_m / settings.cell_m)
    poly = outline(solid, origin, settings)
    footprint = Footprint(np.asarray(poly.exterior.coords)[:-1])
    # The robot's height: the highest top surface among the footprint's columns.
    height = float(heights[solid].max()) if solid.any() else 0.0
    colour = downward_view(fld, settings.cell_m)
    log.info(
        "footprint: %d vertices, %.4f m2, height %.3f m",
        len(footprint.points),
        footprint.area,
        height,
    )
    return FootprintResult(footprint, height, opacity, solid, colour, origin, settings.cell_m)
