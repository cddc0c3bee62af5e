"""Photometric refinement of the spin model: a short radiance-field training with the
spin-constrained ("plane") pose optimiser.

Silhouettes leave the tilt and the heading biased by a pixel of mask error on the
outline (docs/poses.md); the robot's colours inside the outline see through that. The
photometric model is stage nerf's field (coarser, trained for a fixed time): it is the
consistency measure that sees every pixel of every frame, and its plane optimiser moves
exactly the spin model's parameters (one heading per frame, the shared axis, camera
height and tilt), with the facing frame's heading held.

Where the scene's lines hold the tilt in both directions, the field trains with no
untrusted ring outside a far robot's masks (`NerfSettings.mask_band_px`): the ring is
there for the tilt, and let the field grow into the dark contact shadow under the
wheels, its contact a grid row (1.9 cm) low on three far captures and the axis 1.9-3.2
cm near (docs/lab/2026-12-24-poses-sessions.md, "the tilt from the scene's lines"). Stage
nerf keeps its ring: it holds the far robot's bumpers in the footprint.

The field's floor contact (`trainer.nerf.floor`), the median of its readings over the
last third of training (`CONTACT_READINGS`), then becomes the floor, and the scale
follows from `camera_height_m` above it: the silhouettes' floor sits on the wheels'
tangent points, 1-1.5 cm above the contact, which put the axis 1.5-1.6 cm too far on
cam1. It is used only where it agrees with the silhouettes' floor (z = 0 here) within
`trainer.nerf.floor.FLOOR_AGREEMENT_PX` image rows of height at the robot: a field
trained too briefly still holds haze under the wheels. Where an image row spans more height
than a grid row (a far camera), the contact is lifted by half the difference
(`trainer.nerf.floor.image_blur_lift`): the image blurs the field's bottom.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.formats.capture import Capture
from trainer.nerf.config import NerfSettings
from trainer.nerf.field import RadianceField
from trainer.nerf.floor import contact_and_bound, contact_height, image_blur_lift, stand_on_floor
from trainer.nerf.plane import Poses, fit_plane, yaw_of
from trainer.nerf.store import set_threads
from trainer.nerf.train import Track, recentre, train_field
from trainer.nerf.training_views import Views
from trainer.poses.spin import SpinModel

log = logging.getLogger(__name__)

CONTACT_READINGS = (0.7, 0.8, 0.9)
"""Shares of training at which the field's floor contact is also read; the floor is the
median of these readings and the last. On cam1 a field's contact jumps by half a grid row
or more between readings a tenth of training apart, so one reading is a noisy measure of
where the field stands (26 captures at 1000 steps: the axis over 1 cm on 1 against 2;
docs/lab/2026-12-24-poses-sessions.md, "the contact read four times")."""


def _contact_reading(fld: RadianceField) -> float:
    """The field's `contact_height` while it trains; NaN (no reading) before it holds an
    opaque voxel."""
    try:
        return contact_height(fld)
    except ValueError:
        return float("nan")


@dataclass
class PhotometricResult:
    """The refined spin model, whether its floor is the field's contact, and figures."""

    model: SpinModel
    field_floor: bool
    figures: dict[str, Any]


def spin_model_of(poses: Poses, frames: list[int]) -> SpinModel:
    """The spin model of poses (N, 4, 4) that follow one (robot frame on the axis, z = 0 on
    the floor): the shared camera-over-floor pose and one heading per frame."""
    T_cf, yaws = fit_plane(poses)
    base = SpinModel(up=T_cf[:3, 2].copy(), axis_floor=T_cf[:3, 3].copy())
    # fit_plane's floor frame is frame 0's robot frame; the model's has x towards the camera.
    offset = yaw_of(base.R_cam_floor().T @ T_cf[:3, :3])
    angles = {f: float(y + offset) for f, y in zip(frames, yaws, strict=True)}
    return replace(base, angles=angles)


def refine_photometric(
    capture: Capture,
    model: SpinModel,
    frames_bgr: npt.NDArray[np.uint8],
    masks: npt.NDArray[np.bool_],
    settings: NerfSettings,
    *,
    held_tilt: npt.ArrayLike = (),
    track: Track | None = None,
) -> PhotometricResult:
    """The spin model after a field training from `model` with the field's `settings`.
    `model` must stand on the silhouettes' floor (stage poses' anchor). Its floor normal is
    kept along the camera-frame directions `held_tilt` (where the scene's lines know it).

    Raises ValueError when the masks and poses carve an empty visual hull, or the field
    has no opaque voxel to stand on."""
    frames = sorted(model.angles)
    rgb = np.stack([cv2.cvtColor(frames_bgr[f], cv2.COLOR_BGR2RGB) for f in frames])
    poses = np.stack([model.T_cam_robot(f) for f in frames])
    views = Views(capture.camera, frames, rgb, masks[frames], poses)
    pinned = np.asarray(held_tilt, dtype=np.float64).reshape(-1, 3)
    held = tuple((float(x), float(y), float(z)) for x, y, z in pinned)
    nerf = settings.model_copy(update={"held_tilt": held})
    if len(held) == 2 and nerf.mask_band_px < 0:
        nerf = nerf.model_copy(update={"mask_band_px": 0})
    set_threads()
    result = train_field(
        views,
        nerf,
        track=track,
        anchor_frame=capture.facing_camera_frame,
        probe=(_contact_reading, CONTACT_READINGS),
    )
    trained = [f for f in frames if f not in set(result.heldout)]
    recentre(result, trained)
    z_last, agreement = contact_and_bound(result.field, poses, capture.camera.fy)
    readings = [*result.readings.values(), z_last]
    z_contact = float(np.nanmedian(readings))
    z_contact += image_blur_lift(result.field, poses, capture.camera.fy)
    field_floor = abs(z_contact) <= agreement
    stack = np.stack([result.poses[f] for f in frames])
    if field_floor:
        reference = np.stack([result.poses[f] for f in trained])
        stack, _ = stand_on_floor(
            result.field, stack, reference, capture.camera_height_m, z_contact=z_contact
        )
    m = result.metrics
    log.info(
        "photometric refinement: %d steps in %.0f s; the field touches %.4f m from the "
        "silhouettes' floor (%s: the bound is %.3f m)",
        m["iterations"],
        m["train_seconds"],
        z_contact,
        "used" if field_floor else "not used",
        agreement,
    )
    figures = {
        "photometric_iterations": m["iterations"],
        "photometric_seconds": m["train_seconds"],
        "photometric_axis_shift_m": m["axis_shift_m"],
        "photometric_contact_m": round(z_contact, 5),
        "photometric_contact_readings_m": [
            round(z, 5) if np.isfinite(z) else None for z in readings
        ],
        "photometric_mask_band_px": m["mask_band_px"],
    }
    return PhotometricResult(spin_model_of(stack, frames), field_floor, figures)
