"""Stage nerf: pose models, and the field trained end to end on a tiny analytic capture."""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest
import torch

from nerfoot.cli import main
from nerfoot.geometry import mask_iou
from nerfoot.geometry.transforms import make_transform, rot_z
from tests.trainer.nerf_scene import Scene, make_scene
from trainer.nerf import load_field, load_refined_poses, render_view
from trainer.nerf.config import NerfSettings
from trainer.nerf.field import RadianceField
from trainer.nerf.plane import Poses, fit_plane, rotation_errors_deg
from trainer.nerf.pose_model import PlanePoses, SE3Poses, make_pose_model
from trainer.nerf.store import save_result
from trainer.nerf.train import Trainer, TrainResult, _batch_loss, split_views, train_field
from trainer.nerf.training_views import RayPool, Views

TINY = {
    "density_res": 32,
    "feature_res": 16,
    "iterations": 150,
    "batch_rays": 512,
    "holdout_every": 6,
    "eval_frames": 1,
    "test_pose_iterations": 10,
    "hull_views": 12,
    "checkpoint_every": 20,
    "prune_every": 50,
}


@pytest.fixture(scope="module", autouse=True)
def one_thread() -> None:
    # On a shared, oversubscribed CI machine two OpenMP threads wait on each other ~10x
    # longer than one thread computes (measured); the field's code is the same either way.
    torch.set_num_threads(1)


@pytest.fixture(scope="module")
def scene() -> Scene:
    return make_scene(frames=18, width=64, height=48)


@pytest.fixture(scope="module")
def trained(scene: Scene) -> TrainResult:
    return train_field(scene.views, NerfSettings.model_validate({**TINY, "refine": "se3"}))


def test_plane_fit_recovers_a_spin(scene: Scene) -> None:
    T_cf, yaws = fit_plane(scene.truth_poses)
    np.testing.assert_allclose(T_cf, scene.truth_poses[0], atol=1e-9)
    rebuilt = np.stack([T_cf @ make_transform(rot_z(y), np.zeros(3)) for y in yaws])
    np.testing.assert_allclose(rebuilt, scene.truth_poses, atol=1e-9)


def test_pose_models_start_at_the_given_poses(scene: Scene) -> None:
    for model in (SE3Poses(scene.truth_poses), PlanePoses(scene.truth_poses)):
        errors = rotation_errors_deg(model.poses(), scene.truth_poses, align=False)
        assert errors.max() < 0.05  # float32 poses
        np.testing.assert_allclose(model.poses()[:, :3, 3], scene.truth_poses[:, :3, 3], atol=1e-5)


def test_plane_model_shares_camera_and_axis(scene: Scene) -> None:
    trained = PlanePoses(scene.truth_poses[::2])
    held = PlanePoses(scene.truth_poses[1::2])
    held.share_from(trained)
    assert not held.camera_delta.requires_grad and held.yaw.requires_grad
    errors = rotation_errors_deg(held.poses(), scene.truth_poses[1::2], align=False)
    assert errors.max() < 0.05


def test_plane_model_holds_the_anchor_views_heading(scene: Scene) -> None:
    # A field and its poses may turn together about the spin axis without changing a
    # render; the anchor view (the facing frame) fixes that turn, so forward stays put.
    model = PlanePoses(scene.truth_poses, anchor=3)
    with torch.no_grad():
        model.yaw += 0.05
    errors = rotation_errors_deg(model.poses(), scene.truth_poses, align=False)
    assert errors[3] < 0.05 and np.delete(errors, 3).min() > 2.0
    free = SE3Poses(scene.truth_poses, anchor=3)
    with torch.no_grad():
        free.delta[:, 2] += 0.05
    errors = rotation_errors_deg(free.poses(), scene.truth_poses, align=False)
    assert errors[3] < 0.05 and np.delete(errors, 3).min() > 2.0


def test_plane_model_heading_waves_turn_with_the_heading_and_hold_the_anchor(
    scene: Scene,
) -> None:
    # A once-a-turn heading error is one parameter pair for every frame; the anchor view
    # keeps its heading, so forward stays put.
    model = PlanePoses(scene.truth_poses, anchor=3, harmonics=2)
    np.testing.assert_allclose(model.poses(), scene.truth_poses, atol=1e-5)
    turned = np.unwrap(model.yaw0.numpy())
    with torch.no_grad():
        model.spin_waves[2] = 0.02  # sin(yaw), once a turn
    change = (model.spin() - model.yaw0).detach().numpy()
    np.testing.assert_allclose(change, 0.02 * (np.sin(turned) - np.sin(turned[3])), atol=1e-6)
    with torch.no_grad():
        model.spin_waves[:] = 0.0
        model.spin_waves[0] = 0.01  # a spin-rate error: linear in the heading
    change = (model.spin() - model.yaw0).detach().numpy()
    np.testing.assert_allclose(
        np.diff(change) / np.diff(turned), change[0] / (turned[0] - turned[3]), rtol=1e-3
    )
    with torch.no_grad():
        model.spin_waves[:] = 0.0
        model.spin_waves[2] = 0.02
    errors = rotation_errors_deg(model.poses(), scene.truth_poses, align=False)
    assert errors[3] < 0.05 and errors.max() > 1.0
    with pytest.raises(ValueError, match="plane pose refinement"):
        make_pose_model("se3", scene.truth_poses, harmonics=2)


def test_plane_tilt_correction_turns_the_camera_about_the_axis(scene: Scene) -> None:
    # A tilt of the shared camera turns it about the floor origin on the spin axis, so the
    # robot's origin stays where every camera sees it (a turn about the camera centre
    # would move it across the image).
    model = PlanePoses(scene.truth_poses)
    with torch.no_grad():
        model.camera_delta[:2] = torch.tensor([0.03, -0.02])
    np.testing.assert_allclose(model.poses()[:, :3, 3], scene.truth_poses[:, :3, 3], atol=1e-5)
    errors = rotation_errors_deg(model.poses(), scene.truth_poses, align=False)
    assert errors.min() > 1.0


def test_plane_model_keeps_the_floor_normal_along_held_directions(scene: Scene) -> None:
    # The scene's lines know the floor normal along `p` (camera frame): however the
    # turn moves, the normal keeps its component there and the robot does not wobble.
    up = scene.truth_poses[0][:3, 2]
    p = np.cross(up, [1.0, 0.0, 0.0])
    p /= np.linalg.norm(p)
    turn = torch.tensor([0.03, -0.02])
    normals = {}
    for held in ([], [p], [p, np.cross(up, p)]):
        model = PlanePoses(scene.truth_poses, held=held)
        with torch.no_grad():
            model.camera_delta[:2] = turn
            model.axis_delta[:2] = turn
        normals[len(held)] = model.poses()[:, :3, 2]
        assert np.ptp(normals[len(held)], axis=0).max() < 1e-5 or not held  # no wobble
    assert abs(float(normals[0][0] @ p)) > 0.01  # free: the turn moves it along p
    assert abs(float(normals[1][0] @ p)) < 1e-4
    assert float(np.linalg.norm(normals[1][0] - up)) > 0.01  # the other direction is free
    np.testing.assert_allclose(normals[2][0], up, atol=1e-5)
    with pytest.raises(ValueError, match="plane pose refinement"):
        make_pose_model("se3", scene.truth_poses, held=[p])


def test_holdout_split_is_every_kth() -> None:
    train, held = split_views(24, 6)
    assert held.tolist() == [3, 9, 15, 21]
    assert len(train) + len(held) == 24


@pytest.mark.slow
def test_field_trains_renders_and_saves(trained: TrainResult, scene: Scene, tmp_path: Path) -> None:
    m = trained.metrics
    assert m["psnr_box"] > 18.0 and m["ssim_box"] > 0.45, m  # 64x48 pixels, 150 steps
    assert m["psnr_frame"] > m["psnr_box"]
    assert set(trained.poses) == set(scene.views.frames)
    save_result(tmp_path, trained, NerfSettings.model_validate({**TINY, "refine": "se3"}))
    fld = load_field(tmp_path)
    assert not any(p.requires_grad for p in fld.parameters())
    frame = trained.heldout[0]
    rgb, alpha = render_view(fld, scene.views.camera, scene.truth_poses[frame])
    assert rgb.shape == (48, 64, 3) and alpha.shape == (48, 64)
    assert rgb.dtype == np.float32 and rgb.min() >= 0.0 and rgb.max() <= 1.0
    assert mask_iou(alpha > 0.5, scene.views.masks[frame]) > 0.8
    refined = load_refined_poses(tmp_path)
    assert (
        rotation_errors_deg(
            np.stack([refined[f] for f in sorted(refined)]), scene.truth_poses
        ).max()
        < 2.0
    )
    assert (tmp_path / "metrics.json").exists()
    assert list(tmp_path.glob("heldout_*.png"))


@pytest.mark.slow
def test_training_resumes_from_its_checkpoint(scene: Scene, tmp_path: Path) -> None:
    settings = NerfSettings.model_validate({**TINY, "iterations": 20, "refine": "plane"})
    ckpt = tmp_path / "checkpoint.pt"
    first = Trainer(scene.views, settings, torch.device("cpu"))
    first.fit(ckpt)
    assert ckpt.exists()
    second = Trainer(scene.views, settings, torch.device("cpu"))
    assert second.load_checkpoint(ckpt) and second.iteration == 20
    for a, b in zip(first.field.parameters(), second.field.parameters(), strict=True):
        assert torch.equal(a, b)
    other = NerfSettings.model_validate({**TINY, "iterations": 21, "refine": "plane"})
    assert not Trainer(scene.views, other, torch.device("cpu")).load_checkpoint(ckpt)


@pytest.mark.slow
def test_a_probe_reads_the_field_at_its_marks_and_resumes(scene: Scene, tmp_path: Path) -> None:
    settings = NerfSettings.model_validate({**TINY, "iterations": 20, "refine": "plane"})
    seen: list[int] = []

    def probe(fld: RadianceField) -> float:
        seen.append(trainer.iteration)
        return float(fld.density.sum())

    ckpt = tmp_path / "checkpoint.pt"
    trainer = Trainer(scene.views, settings, torch.device("cpu"), probe=(probe, (0.5, 1.0)))
    trainer.fit(ckpt)
    assert seen == [10, 20] and sorted(trainer.readings) == [0.5, 1.0]
    assert trainer.readings[1.0] == pytest.approx(float(trainer.field.density.detach().sum()))
    resumed = Trainer(scene.views, settings, torch.device("cpu"), probe=(probe, (0.5, 1.0)))
    assert resumed.load_checkpoint(ckpt) and resumed.readings == trainer.readings


@pytest.mark.slow
def test_render_cli(trained: TrainResult, scene: Scene, tmp_path: Path) -> None:
    save_result(tmp_path / "work" / "field", trained, NerfSettings.model_validate(TINY))
    cams = [
        {
            "name": "front",
            "K": scene.views.camera.K.tolist(),
            "width": 64,
            "height": 48,
            "T_cam_robot": scene.truth_poses[0].tolist(),
        }
    ]
    (tmp_path / "cams.json").write_text(json.dumps(cams))
    args = ["render", str(tmp_path / "work"), "--poses", str(tmp_path / "cams.json")]
    assert main([*args, "--out", str(tmp_path / "img")]) == 0
    assert (tmp_path / "img" / "front.png").exists()
    assert (tmp_path / "img" / "front_alpha.png").exists()
    cams[0]["K"] = [[1, 0], [0, 1]]
    (tmp_path / "cams.json").write_text(json.dumps(cams))
    assert main([*args, "--out", str(tmp_path / "img2")]) == 2
    assert not (tmp_path / "img2").exists()


def test_spin_axis_is_found_and_the_frame_moved_onto_it(scene: Scene) -> None:
    from trainer.nerf.plane import rescale_robot_frame, spin_axis

    off = np.array([0.08, -0.03])
    # a frame whose origin is off-axis
    shifted = rescale_robot_frame(scene.truth_poses, [*-off, 0.0])
    np.testing.assert_allclose(spin_axis(shifted), off, atol=1e-9)
    back = rescale_robot_frame(shifted, [*spin_axis(shifted), 0.0])
    np.testing.assert_allclose(back, scene.truth_poses, atol=1e-9)


@pytest.mark.parametrize("channels", [1, 12])
def test_grid_sampling_split_over_threads_matches_one_piece(channels: int) -> None:
    from torch.nn import functional

    from trainer.nerf.field import SPLIT_MIN_POINTS, sample_grid

    gen = torch.Generator().manual_seed(3)
    grid = torch.randn(1, channels, 5, 6, 7, generator=gen, requires_grad=True)
    coords = (torch.rand(2 * SPLIT_MIN_POINTS + 5, 3, generator=gen) * 2 - 1).requires_grad_()
    weights = torch.randn(channels, len(coords), generator=gen)
    one = functional.grid_sample(grid, coords.view(1, 1, 1, -1, 3), align_corners=True)
    g_grid, g_coords = torch.autograd.grad((one.view(channels, -1) * weights).sum(), [grid, coords])
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        split = sample_grid(grid, coords)
        s_grid, s_coords = torch.autograd.grad((split * weights).sum(), [grid, coords])
    finally:
        torch.set_num_threads(threads)
    torch.testing.assert_close(split, one.view(channels, -1))
    torch.testing.assert_close(s_grid, g_grid, rtol=1e-5, atol=1e-4)  # summed in another order
    torch.testing.assert_close(s_coords, g_coords)


def test_the_ring_just_outside_each_mask_is_flagged_among_the_rays(scene: Scene) -> None:
    from trainer.nerf.training_views import ray_pool

    views = scene.views.subset(np.arange(2))
    full = ray_pool(views, torch.device("cpu"))
    banded = ray_pool(views, torch.device("cpu"), band_px=1)
    mask = views.masks[0]
    padded = np.pad(mask, 1)
    near = np.zeros_like(mask)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            near |= padded[1 + dy : 1 + dy + mask.shape[0], 1 + dx : 1 + dx + mask.shape[1]]
    ring = set(np.flatnonzero(near & ~mask).tolist())
    assert ring and not bool(full.ring.any())
    assert torch.equal(banded.pixel, full.pixel) and torch.equal(banded.inside, full.inside)
    assert set(banded.pixel[(banded.view == 0) & banded.ring].tolist()) == ring


@dataclass
class MissedEdge:
    """Rays of views whose masks miss the robot's edge by a pixel, and where that edge is."""

    pool: RayPool
    dirs: torch.Tensor
    poses: Poses
    edge: torch.Tensor
    """indices of ring rays that are robot, where the trained field is opaque"""
    core: torch.Tensor
    """indices of as many robot rays inside the masks, where the field is opaque"""
    colour: torch.Tensor
    """the field's render of every ray"""


def trained_views(trained: TrainResult, scene: Scene, count: int) -> Views:
    """The scene's first `count` views at the trained field's refined poses."""
    views = scene.views.subset(np.arange(count))
    views.poses = np.stack([trained.poses[f] for f in views.frames])
    return views


def missed_edge(trained: TrainResult, scene: Scene) -> MissedEdge:
    # Eroded by a pixel, the masks miss the robot's edge: it is now the ring outside them.
    import cv2

    from trainer.nerf.render import render_rays
    from trainer.nerf.training_views import camera_dirs, pool_rays, ray_pool

    views = trained_views(trained, scene, len(scene.views.frames))
    full_masks = views.masks
    kernel = np.ones((3, 3), np.uint8)
    views.masks = np.stack([cv2.erode(m.astype(np.uint8), kernel) > 0 for m in full_masks])
    pool = ray_pool(views, torch.device("cpu"), band_px=1)
    dirs = camera_dirs(views.camera)
    R, t = make_pose_model("off", views.poses)()
    with torch.no_grad():
        seen = render_rays(trained.field, pool_rays(R, t, pool, dirs, torch.arange(len(pool.view))))
    missed = full_masks.reshape(len(views.frames), -1)[pool.view.numpy(), pool.pixel.numpy()]
    solid = seen.opacity > 0.9
    edge = torch.nonzero(pool.ring & torch.as_tensor(missed) & solid)[:, 0]
    core = torch.nonzero((pool.inside > 0.5) & solid)[: len(edge), 0]
    assert len(edge) > 30
    return MissedEdge(pool, dirs, views.poses, edge, core, seen.rgb)


def test_a_ring_pixel_may_hold_matter_of_its_colour_but_not_of_another(
    trained: TrainResult, scene: Scene
) -> None:
    # As background rays the missed edge would carve the robot away; as ring rays it costs
    # nothing where the field's matter has its colour, and costs where it does not.
    m = missed_edge(trained, scene)
    idx = torch.cat([m.edge, m.core])  # a batch holds robot rays too
    own = m.pool.rgb.clone()
    own[idx] = m.colour[idx]
    floor = own.clone()
    floor[m.edge] = 1.0 - m.colour[m.edge]
    settings = NerfSettings.model_validate({**TINY, "mask_band_px": 1})
    poses = make_pose_model("off", m.poses)

    def loss(pool: RayPool) -> float:
        torch.manual_seed(0)  # the march's jitter
        gen = torch.Generator().manual_seed(0)
        with torch.no_grad():
            value, _ = _batch_loss(
                trained.field, poses, pool, m.dirs, idx, settings=settings, gen=gen
            )
        return float(value)

    as_ring = loss(replace(m.pool, rgb=own))
    as_background = loss(replace(m.pool, rgb=own, ring=torch.zeros_like(m.pool.ring)))
    off_colour = loss(replace(m.pool, rgb=floor))
    assert as_ring < 0.1 * as_background and as_ring < 0.1 * off_colour, (
        as_ring,
        as_background,
        off_colour,
    )


def test_the_untrusted_ring_is_a_pixel_round_a_small_robot_only() -> None:
    from trainer.masks.thin_parts import SMALL_ROBOT_PX
    from trainer.nerf.training_views import edge_ring_px

    def robots(size: int) -> np.ndarray:
        masks = np.zeros((5, 240, 320), bool)
        masks[:4, 20 : 20 + size // 2, 30 : 30 + size] = True
        return masks

    assert edge_ring_px(robots(int(SMALL_ROBOT_PX) - 30)) == 1
    assert edge_ring_px(robots(int(SMALL_ROBOT_PX) + 30)) == 0
    assert edge_ring_px(np.zeros((3, 24, 32), bool)) == 0
    assert edge_ring_px(robots(int(SMALL_ROBOT_PX) - 30), 2) == 2
    assert edge_ring_px(robots(int(SMALL_ROBOT_PX) - 30), 0) == 0


def test_without_a_ring_the_loss_is_the_labelled_one(trained: TrainResult, scene: Scene) -> None:
    # Far from a small robot's edge nothing changes: colour over a random background on
    # robot rays, the mask term on every ray.
    from trainer.nerf.render import render_rays
    from trainer.nerf.training_views import camera_dirs, pool_rays, ray_pool

    views = trained_views(trained, scene, 4)
    pool = ray_pool(views, torch.device("cpu"))
    dirs = camera_dirs(views.camera)
    poses = make_pose_model("off", views.poses)
    idx = torch.randint(len(pool.view), (2048,), generator=torch.Generator().manual_seed(1))
    settings = NerfSettings.model_validate({**TINY, "mask_band_px": 0})
    torch.manual_seed(0)
    with torch.no_grad():
        loss, mse = _batch_loss(
            trained.field,
            poses,
            pool,
            dirs,
            idx,
            settings=settings,
            gen=torch.Generator().manual_seed(0),
        )
        torch.manual_seed(0)
        R, t = poses()
        robot = pool.inside[idx] > 0.5
        out = render_rays(
            trained.field, pool_rays(R, t, pool, dirs, idx), jitter=True, colour=robot
        )
        bg = torch.rand(int(robot.sum()), 3, generator=torch.Generator().manual_seed(0))
        pred = out.rgb[robot] + (1.0 - out.opacity[robot])[:, None] * bg
        want_mse = (pred - pool.rgb[idx][robot]).pow(2).mean()
        want = want_mse + settings.mask_weight * (out.opacity - pool.inside[idx]).pow(2).mean()
        want = want + settings.sparsity * out.sample_alpha.mean()
    torch.testing.assert_close(mse, want_mse)
    torch.testing.assert_close(loss, want)


def test_a_ring_width_below_auto_is_refused() -> None:
    with pytest.raises(ValueError, match="mask_band_px"):
        NerfSettings.model_validate({"mask_band_px": -2})
