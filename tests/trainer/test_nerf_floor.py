"""The field stood on the floor: a robot floating above z = 0 is brought down to it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from nerfoot.geometry import Camera, Footprint, Pose2D, look_at
from nerfoot.geometry.polygon import footprint_mask
from nerfoot.geometry.transforms import invert, make_transform, rot_z
from trainer.nerf import render_view
from trainer.nerf.config import NerfSettings
from trainer.nerf.field import RadianceField
from trainer.nerf.floor import (
    BLUR_LIFT,
    SUBROWS,
    contact_height,
    height_per_row,
    image_blur_lift,
    mean_camera_height,
    stand_on_floor,
)
from trainer.nerf.hull import grid_points
from trainer.nerf.store import new_field

CAMERA = Camera.from_K(np.array([[320.0, 0, 160], [0, 320.0, 120], [0, 0, 1]]), 320, 240)
HEIGHT = 2.0
LIFT = 0.12
"""How far above z = 0 the block's bottom floats, as a too-low floor estimate leaves it."""
BLOCK = (-0.3, -0.2, LIFT, 0.3, 0.2, LIFT + 0.3)


def _floating_block(sheet: bool = False, tall: float = BLOCK[5] - LIFT) -> RadianceField:
    fld = new_field(
        torch.tensor([-0.5, -0.5, -0.05]),
        torch.tensor([0.5, 0.5, 0.6]),
        NerfSettings.model_validate({"density_res": 48, "feature_res": 8}),
    )
    centres = grid_points(
        fld.box_min.numpy().astype(np.float64),
        fld.box_max.numpy().astype(np.float64),
        tuple(fld.density.shape[2:]),
    )
    lo, hi = np.array(BLOCK[:3]), np.array([*BLOCK[3:5], LIFT + tall])
    inside = np.all((centres >= lo) & (centres <= hi), axis=-1)
    if sheet:
        # One voxel row at the bottom of the box, 1/8 of the block's cross-section: the
        # kind of sheet a field can leave under a robot's shadow.
        bottom = centres[..., 2] <= float(centres[0, 0, 0, 2]) + 1e-6
        patch = (np.abs(centres[..., 0]) <= 0.1) & (np.abs(centres[..., 1]) <= 0.075)
        inside |= bottom & patch
    with torch.no_grad():
        fld.density[0, 0] = torch.where(torch.as_tensor(inside), 8.0, -12.0)
    return fld


def _voxelised_extent(fld: RadianceField) -> tuple[float, float, float, float]:
    centres = grid_points(
        fld.box_min.numpy().astype(np.float64),
        fld.box_max.numpy().astype(np.float64),
        tuple(fld.density.shape[2:]),
    )
    solid = centres[fld.density[0, 0].detach().numpy() > 0]
    half = 0.5 * fld.voxel.numpy()
    lo, hi = solid.min(axis=0) - half, solid.max(axis=0) + half
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def _poses() -> np.ndarray:
    T_cf = look_at([2.2, 0.0, HEIGHT], [0.0, 0.0, 0.2])
    return np.stack([T_cf @ make_transform(rot_z(a), np.zeros(3)) for a in np.linspace(0, 6, 8)])


def test_contact_height_is_the_block_bottom() -> None:
    fld = _floating_block()
    assert contact_height(fld) == pytest.approx(LIFT, abs=float(fld.hull_cell[2]))


def test_a_one_row_sheet_under_the_robot_is_not_its_contact() -> None:
    fld = _floating_block(sheet=True)
    assert contact_height(fld) == pytest.approx(LIFT, abs=float(fld.hull_cell[2]))


def test_a_body_thinner_than_the_run_still_has_its_contact() -> None:
    fld = _floating_block(tall=0.012)  # one hull row: no run of KNEE_ROWS rows
    assert contact_height(fld) == pytest.approx(LIFT, abs=float(fld.hull_cell[2]))


def test_the_contact_is_found_between_the_grid_rows() -> None:
    # A field whose solid bottom crosses 0.6 of the way from one voxel row to the next:
    # the rows' centres alone put the contact at the next row, 0.4 of a row high.
    fld = _floating_block()
    centres = grid_points(
        fld.box_min.numpy().astype(np.float64),
        fld.box_max.numpy().astype(np.float64),
        tuple(fld.density.shape[2:]),
    )
    row = float(fld.hull_cell[2])
    bottom = float(centres[8, 0, 0, 2]) + 0.6 * row
    under_block = (np.abs(centres[..., 0]) <= 0.3) & (np.abs(centres[..., 1]) <= 0.2)
    # Opacity 1/2 over one voxel length is a raw density of 0: linear in z, it crosses there.
    ramp = np.clip(2.0 * (centres[..., 2] - bottom) / row, -12.0, 8.0)
    with torch.no_grad():
        fld.density[0, 0] = torch.as_tensor(np.where(under_block, ramp, -12.0))
    assert 0.0 <= contact_height(fld) - bottom <= row / SUBROWS + 1e-6


def test_a_coarse_image_lifts_the_contact_by_half_its_excess_row() -> None:
    fld, poses = _floating_block(), _poses()
    row = float(fld.hull_cell[2])
    fine_focal = 1.5 * height_per_row(poses, 1.0) / row  # image rows 2/3 of a grid row
    assert image_blur_lift(fld, poses, fine_focal) == 0.0
    coarse_focal = 0.5 * height_per_row(poses, 1.0) / row  # image rows twice a grid row
    assert image_blur_lift(fld, poses, coarse_focal) == pytest.approx(BLUR_LIFT * row)


@pytest.mark.slow
def test_floating_robot_is_stood_on_the_floor_with_images_and_heights_kept() -> None:
    fld = _floating_block()
    poses = _poses()
    before = [render_view(fld, CAMERA, T)[1] for T in poses[:2]]
    moved, figures = stand_on_floor(fld, poses, poses)
    assert contact_height(fld) == pytest.approx(0.0, abs=float(fld.hull_cell[2]))
    assert figures["floor_scale"] == pytest.approx(HEIGHT / (HEIGHT - LIFT), abs=0.02)
    assert mean_camera_height(moved) == pytest.approx(HEIGHT, abs=1e-9)
    radius = np.hypot(*invert(moved[0])[:2, 3]) / np.hypot(*invert(poses[0])[:2, 3])
    assert radius == pytest.approx(figures["floor_scale"], abs=1e-4)
    for T, alpha in zip(moved[:2], before, strict=True):
        assert np.abs(render_view(fld, CAMERA, T)[1] - alpha).mean() < 0.01


def test_the_capture_camera_height_sets_the_scale() -> None:
    fld = _floating_block()
    moved, _ = stand_on_floor(fld, _poses(), _poses(), camera_height=2.3)
    assert mean_camera_height(moved) == pytest.approx(2.3, abs=1e-9)
    assert contact_height(fld) == pytest.approx(0.0, abs=float(fld.hull_cell[2]))


@pytest.mark.slow
def test_after_standing_the_footprint_mask_lies_under_the_silhouette() -> None:
    # The regression: labels drawn on z = 0 under a floating field land below the robot.
    fld = _floating_block()
    poses = _poses()
    # The block as the grid holds it: its voxel centres, out to the surface half a voxel on.
    x0, y0, x1, y1 = _voxelised_extent(fld)
    outline = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])

    def inside_share(scale: float, T_cam_floor: np.ndarray) -> float:
        silhouette = render_view(fld, CAMERA, T_cam_floor)[1] > 0.5
        label = footprint_mask(Footprint(outline * scale), Pose2D(0, 0, 0), CAMERA, T_cam_floor)
        assert label.sum() > 500
        return float((label.astype(bool) & silhouette).sum() / (label > 0).sum())

    assert inside_share(1.0, poses[0]) < 0.8
    moved, figures = stand_on_floor(fld, poses, poses)
    assert inside_share(figures["floor_scale"], moved[0]) > 0.97
