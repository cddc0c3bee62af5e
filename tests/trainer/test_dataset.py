"""Stage dataset's compositor with the pybullet stand-in renderer: labels, plate, store."""

import cv2
import numpy as np
import pytest

from nerfoot.geometry import Camera, Pose2D, heading_in_camera, look_at
from nerfoot.geometry.polygon import footprint_mask
from nerfoot.geometry.window import prism_corners
from trainer.dataset import augment
from trainer.dataset.backgrounds import TextureBank, background_plate, procedural_scene
from trainer.dataset.build import DatasetSettings, build_dataset
from trainer.dataset.compose import Augment, Scene, capture_sample, compose, render_at
from trainer.dataset.pybullet_renderer import PybulletRenderer
from trainer.dataset.renderer import render_cropped
from trainer.dataset.sampling import robot_transform
from trainer.dataset.store import DatasetWriter, load_dataset

CAMERA = Camera(320, 240, 228.5, 228.5, 159.5, 119.5)
T_CAM_FLOOR = look_at([-4.0, 0.5, 2.6], [0.0, 0.0, 0.0])


def _scene(renderer: PybulletRenderer) -> Scene:
    return Scene(CAMERA, T_CAM_FLOOR, renderer.footprint, renderer.height_m)


@pytest.fixture(scope="module")
def renderer() -> PybulletRenderer:
    r = PybulletRenderer()
    yield r
    r.close()


def test_cropped_render_equals_full_render(renderer: PybulletRenderer) -> None:
    T = T_CAM_FLOOR @ robot_transform(Pose2D(0.3, -0.2, 0.7))
    _, full = renderer(CAMERA, T)
    _, crop = render_cropped(
        renderer, CAMERA, T, prism_corners(renderer.footprint, renderer.height_m)
    )
    assert full.sum() > 500
    np.testing.assert_array_equal(full, crop)


def test_sample_is_labelled_with_the_projected_footprint_and_heading(
    renderer: PybulletRenderer,
) -> None:
    rng = np.random.default_rng(0)
    pose = Pose2D(0.5, 0.4, 2.0)
    bank = TextureBank(rng, count=3, size=64)
    bg = procedural_scene(rng, bank, CAMERA, T_CAM_FLOOR)
    scene = _scene(renderer)
    rendered = render_at(renderer, scene, pose)
    s = compose(rng, rendered, scene, pose, background=bg, aug=Augment(), bank=bank)
    expected = footprint_mask(renderer.footprint, pose, CAMERA, T_CAM_FLOOR)
    np.testing.assert_array_equal(s.mask, expected)
    assert s.image.shape == (240, 320, 3) and s.image.dtype == np.uint8
    assert s.heading == pytest.approx(heading_in_camera(T_CAM_FLOOR, 2.0))
    # the robot's pixels are where the footprint is (the body stands on it)
    _, alpha = renderer(CAMERA, T_CAM_FLOOR @ robot_transform(pose))
    assert (alpha[s.mask > 0] > 0).mean() > 0.5


def test_a_person_in_front_hides_the_robot_not_its_label(renderer: PybulletRenderer) -> None:
    pose = Pose2D(0.5, 0.4, 2.0)
    scene = _scene(renderer)
    rendered = render_at(renderer, scene, pose)
    expected = footprint_mask(renderer.footprint, pose, CAMERA, T_CAM_FLOOR)
    rng = np.random.default_rng(0)
    bank = TextureBank(rng, count=3, size=64)
    bg = procedural_scene(rng, bank, CAMERA, T_CAM_FLOOR)
    always = Augment(person=1.0)
    s = compose(rng, rendered, scene, pose, background=bg, aug=always, bank=bank)
    np.testing.assert_array_equal(s.mask, expected)  # the whole footprint, hidden or not
    box = (100, 80, 160, 130)
    hidden = []
    for seed in range(12):
        blank = np.full((240, 320, 3), -1.0, np.float32)  # no texture is negative
        out = augment.occlude_by_person(np.random.default_rng(seed), bank, blank, box, 0.4)
        hidden.append(float(np.mean(out[80:130, 100:160, 0] >= 0)))
    assert min(hidden) < 0.2 and max(hidden) > 0.8  # from little of the robot to all of it


def test_capture_frame_variant_labels_from_the_pose(renderer: PybulletRenderer) -> None:
    big = CAMERA.resized(640, 480)
    T = T_CAM_FLOOR @ robot_transform(Pose2D(0.0, 0.0, 1.0))  # the frame's T_cam_robot
    rgb, _ = renderer(big, T)
    s = capture_sample((rgb * 255).astype(np.uint8), big, T, renderer.footprint, (320, 240))
    np.testing.assert_array_equal(
        s.mask, footprint_mask(renderer.footprint, Pose2D(0, 0, 0), CAMERA, T)
    )
    assert s.heading == pytest.approx(heading_in_camera(T_CAM_FLOOR, 1.0))


def test_background_plate_removes_the_robot_and_its_shadow() -> None:
    rng = np.random.default_rng(1)
    scene = np.full((60, 80, 3), 120, np.uint8) + rng.integers(0, 10, (60, 80, 3), dtype=np.uint8)
    frames = []
    for i in range(9):  # the robot spins in place: a bar turning about (40, 30)
        img, mask = scene.copy(), np.zeros((60, 80), np.uint8)
        box = cv2.boxPoints(((40.0, 30.0), (20.0, 8.0), 20.0 * i)).astype(np.int32)
        cv2.fillPoly(mask, [box], 255)
        img[33:38, 44:52] = 10  # its shadow, in every frame, beside it
        img[mask > 0] = 255
        frames.append((img, mask))
    plate = background_plate(frames, 80, 60)
    assert plate.min() > 60 and plate.max() < 200  # neither robot nor shadow left
    far = np.ones((60, 80), bool)
    far[10:50, 15:65] = False
    assert np.abs(plate[far].astype(int) - scene[far].astype(int)).max() <= 1


def test_dataset_roundtrip(tmp_path, renderer: PybulletRenderer) -> None:
    writer = DatasetWriter(tmp_path, 320, 240)
    T = T_CAM_FLOOR @ robot_transform(Pose2D(0.0, 0.0, 0.3))
    rgb, _ = renderer(CAMERA, T)
    frame = capture_sample((rgb * 255).astype(np.uint8), CAMERA, T, renderer.footprint, (320, 240))
    metrics = build_dataset(
        writer,
        renderer,
        _scene(renderer),
        plate=None,
        capture=[frame],
        capture_val=[frame],  # held out: the bundle's threshold is set on such frames
        settings=DatasetSettings(count=3, copies=2, val_fraction=0.5, generalise=0.5),
    )
    writer.finish({})
    assert metrics["synthetic"] == 6 and metrics["views"] == 3
    assert metrics["capture_frames"] == 1 and metrics["capture_frames_val"] == 1
    data = load_dataset(tmp_path, 96, 64)
    assert data.images.shape == (8, 64, 96, 3) and data.masks.shape == (8, 64, 96)
    synthetic = data.source == "synthetic"
    assert (data.split[synthetic] == "val").sum() == 4  # both copies of the 2 held-out views
    assert sorted(data.split[~synthetic]) == ["train", "val"]
    assert all(m.max() > 0 for m in data.masks)  # every image shows a footprint
