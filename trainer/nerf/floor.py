"""Stand the trained field on the floor: the robot frame's z = 0 where the robot touches it.

Stage poses places the floor before any field exists, from silhouettes alone, and with
`camera_height_m` fixed a floor placed too low also shrinks the scene. The field fixes
both: its robot has a lowest solid layer, the wheels' contact. A field and its cameras
moved and scaled together are seen identically (the gauge the images cannot see), so the
robot frame's origin moves down the axis to that contact and every length is scaled so
the cameras stand `camera_height_m` above it, as the capture states.
"""

from __future__ import annotations

import logging

import numpy as np
import numpy.typing as npt
import torch

from nerfoot.geometry.transforms import invert
from trainer.nerf.field import RadianceField
from trainer.nerf.hull import grid_points
from trainer.nerf.plane import Poses, rescale_robot_frame

log = logging.getLogger(__name__)

OPAQUE = 0.5
"""A voxel whose own opacity exceeds this is solid."""
KNEE_FRACTION = 0.1
"""The contact is the lowest height holding at least this share of the fullest height's
solid voxels: a few wheel-bottom voxels per row still count, the thin fog a field leaves
in the unseen cone under the robot does not. Chosen on three stage-input fields of the
Husky whose true floor is known: errors -0.1, -0.5, +0.5 cm (5 %: -1.0, -0.5, -1.4 cm).
The lowest solid voxel of the largest connected body was up to 20 cm high: a round
wheel's bottom is seen by no camera above it and is often not joined to the body."""
KNEE_ROWS = 3
"""The contact must also start a run of this many grid rows that meet `KNEE_FRACTION`
(about 2.6 cm on the quick grid): the wheels give a rising run, a sheet of haze a single
row; one 6 cm under the wheels, taken for the contact, shrank the scene by 3.3 %
(docs/lab/2026-12-24-poses-sessions.md, "After stage nerf")."""
SUBROWS = 4
"""Heights sampled per row of the hull grid: its centre, then every quarter row up to the
next. The density grid is trilinear, so the field's solid surface crosses a row anywhere,
and at the centres alone the contact moved by a whole row (1.2 cm, 1-1.5 cm of axis)
between runs of one capture (replayed on 58 photometric fields: the axis over 1 cm on 1
against 5; docs/lab/2026-12-24-poses-sessions.md, "The contact on four heights a grid
row"). It is the grid refined, its own samples kept, not a tuned phase. On a far camera it
sits low (`BLUR_LIFT`)."""
FLOOR_AGREEMENT_PX = 5.0
"""A field's contact is the floor when within this many image rows of height (at the
robot's distance, `height_per_row`) of the silhouettes' floor. That floor sits on the
lowest mask row, so its error is in pixels: where the masks missed the wheels' bottom
rows it was 2.2-3.8 rows above the field's contact, and the field's was the floor;
elsewhere on 26 captures the two agreed within 1-1.5 rows
(docs/lab/2026-12-24-poses-sessions.md, "the floor's bound")."""


def height_per_row(poses: Poses, focal_px: float) -> float:
    """Metres of height on the spin axis that one image row spans (median over `poses`)."""
    centres = np.stack([invert(T)[:3, 3] for T in poses])
    across = np.maximum(np.hypot(centres[:, 0], centres[:, 1]), 1e-6)
    return float(np.median((centres**2).sum(axis=1) / (focal_px * across)))


def contact_and_bound(fld: RadianceField, poses: Poses, focal_px: float) -> tuple[float, float]:
    """The field's `contact_height` and the distance (m) from the poses' floor (z = 0)
    within which it is trusted: `FLOOR_AGREEMENT_PX` rows of `height_per_row`."""
    return contact_height(fld), FLOOR_AGREEMENT_PX * height_per_row(poses, focal_px)


BLUR_LIFT = 0.5
"""Where an image row at the robot spans more height than a row of the hull grid, the
field's bottom is blurred by the image, not the grid, and its knee lies low by about this
share of the difference (`image_blur_lift`): on 29 photometric fields of cam2 the contact
that zeroes the axis lay 0.4-0.6 of the difference above the knee, and the lift took
cam2's mean axis from 0.36-0.38 to 0.19-0.28 cm (docs/lab/2026-12-24-poses-sessions.md,
"lifted on a far camera")."""


def image_blur_lift(fld: RadianceField, poses: Poses, focal_px: float) -> float:
    """Metres to add to the field's `contact_height`: `BLUR_LIFT` of the height by which an
    image row at the robot (`height_per_row`) exceeds a row of the hull grid, else 0."""
    excess = height_per_row(poses, focal_px) - float(fld.hull_cell[2])
    return BLUR_LIFT * max(excess, 0.0)


MAX_SCALE_CHANGE = 0.25
"""A re-anchor that would scale the scene by more than this is refused (a broken field)."""


@torch.no_grad()
def solid_rows(fld: RadianceField) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Heights, rising, and how many hull voxels are solid at each: `SUBROWS` heights a
    row of the hull grid, from its centre up, each with the row's voxels moved to it."""
    box_min = fld.box_min.cpu().numpy().astype(np.float64)
    box_max = fld.box_max.cpu().numpy().astype(np.float64)
    occupancy = fld.occupancy.cpu().numpy()
    rows = np.linspace(box_min[2], box_max[2], occupancy.shape[0])
    centres = grid_points(box_min, box_max, occupancy.shape)[occupancy]
    row_of = np.nonzero(occupancy)[0]
    offsets = np.arange(SUBROWS) / SUBROWS * (rows[1] - rows[0])
    scale = float(fld.hull_cell.min()) / fld.unit_length
    counts = np.zeros((len(rows), SUBROWS), np.int64)
    for k, dz in enumerate(offsets):
        moved = centres + np.array([0.0, 0.0, dz])
        pts = torch.as_tensor(moved, dtype=torch.float32, device=fld.box_min.device)
        solid = (1.0 - torch.exp(-fld.optical_depth(pts) * scale)).cpu().numpy() > OPAQUE
        counts[:, k] = np.bincount(row_of[solid], minlength=len(rows))
    return (rows[:, None] + offsets[None, :]).ravel(), counts.ravel()


def contact_height(fld: RadianceField) -> float:
    """Height (robot frame, m) where the field's robot touches the floor: the lowest of
    `solid_rows`' heights that starts `KNEE_ROWS` rows of heights each with `KNEE_FRACTION`
    of the fullest one's solid voxels."""
    heights, counts = solid_rows(fld)
    if counts.max() == 0:
        raise ValueError("the field has no opaque voxel: cannot find the robot's floor contact")
    full = counts >= KNEE_FRACTION * counts.max()
    span = KNEE_ROWS * SUBROWS
    run = np.convolve(full.astype(np.int64), np.ones(span, np.int64))[span - 1 :]
    starts = np.flatnonzero(run == span)
    # A body under KNEE_ROWS rows tall has no run: its lowest full height, then.
    return float(heights[int(starts[0]) if len(starts) else int(np.argmax(full))])


def mean_camera_height(poses: Poses) -> float:
    """Mean height of the camera centres of `poses` (N, 4, 4) in the robot frame."""
    return float(np.mean([invert(T)[2, 3] for T in poses]))


def stand_on_floor(
    fld: RadianceField,
    poses: Poses,
    reference: Poses,
    camera_height: float | None = None,
    *,
    z_contact: float | None = None,
) -> tuple[Poses, dict[str, float]]:
    """Move and scale `fld` in place and return `poses` so the robot's contact is at z = 0
    and the cameras of `reference` (the training poses) stand `camera_height` above it on
    average (without one, at the height they had); with figures. `z_contact` is the
    field's `contact_height` where the caller has it already."""
    if z_contact is None:
        z_contact = contact_height(fld)
    height = mean_camera_height(reference)
    factor = (camera_height if camera_height is not None else height) / (height - z_contact)
    if not abs(factor - 1.0) <= MAX_SCALE_CHANGE:
        raise ValueError(
            f"the field's robot touches z = {z_contact:.3f} m with the cameras at {height:.3f} m:"
            " the field and the poses disagree, not re-anchoring"
        )
    origin = [0.0, 0.0, z_contact]
    fld.reframe(origin, factor)
    log.info(
        "floor: the field's robot touched z = %.4f m under cameras at %.3f m; origin moved "
        "onto the contact and lengths scaled by %.4f",
        z_contact,
        height,
        factor,
    )
    figures = {"floor_shift_m": round(-z_contact, 5), "floor_scale": round(factor, 5)}
    return rescale_robot_frame(poses, origin, factor), figures
