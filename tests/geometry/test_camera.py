"""The camera model and floor projection agree with OpenCV's own functions."""

import cv2
import numpy as np
import pytest

from nerfoot.geometry import Camera, floor_homography, floor_to_image, image_to_floor, look_at
from nerfoot.geometry.transforms import apply, invert, matrix_to_rotvec, rotvec_to_matrix

pytestmark = pytest.mark.gateway


def random_camera(rng: np.random.Generator, distorted: bool) -> Camera:
    w, h = int(rng.integers(320, 1280)), int(rng.integers(240, 960))
    f = float(rng.uniform(0.8, 1.4) * w)
    # CCTV-like lenses: barrel distortion that stays one-to-one over the image
    dist = (
        (
            rng.uniform(-0.25, 0.05),
            rng.uniform(-0.02, 0.02),
            rng.uniform(-2e-3, 2e-3),
            rng.uniform(-2e-3, 2e-3),
            rng.uniform(-2e-3, 2e-3),
        )
        if distorted
        else (0.0,) * 5
    )
    return Camera(
        w,
        h,
        f,
        f * rng.uniform(0.95, 1.05),
        w / 2 + rng.uniform(-20, 20),
        h / 2 + rng.uniform(-20, 20),
        tuple(float(d) for d in dist),  # type: ignore[arg-type]
        "opencv" if distorted else "pinhole",
    )


def random_pose(rng: np.random.Generator) -> np.ndarray:
    eye = rng.uniform([-4, -4, 1.5], [4, 4, 4])
    return look_at(eye, rng.uniform([-0.5, -0.5, 0], [0.5, 0.5, 0.3]))


def image_pixels(rng: np.random.Generator, cam: Camera, n: int) -> np.ndarray:
    """Distorted pixels of ideal rays that land inside the image."""
    ideal = cam.pixels_to_normalized(rng.uniform([0, 0], [cam.width, cam.height], size=(n, 2)))
    return cam.normalized_to_pixels(cam.distort(ideal))


@pytest.mark.parametrize("seed", range(20))
@pytest.mark.parametrize("distorted", [False, True])
def test_project_matches_cv2(seed: int, distorted: bool) -> None:
    rng = np.random.default_rng(seed)
    cam = random_camera(rng, distorted)
    T = random_pose(rng)
    pts = rng.uniform([-1, -1, 0], [1, 1, 0.8], size=(200, 3))
    ours = cam.project_from(T, pts)
    rvec = matrix_to_rotvec(T[:3, :3])
    ref, _ = cv2.projectPoints(pts, rvec, T[:3, 3], cam.K, np.array(cam.dist))
    np.testing.assert_allclose(ours, ref.reshape(-1, 2), atol=1e-6)


@pytest.mark.parametrize("seed", range(20))
def test_undistort_matches_cv2(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    cam = random_camera(rng, distorted=True)
    uv = image_pixels(rng, cam, 300)
    ours = cam.undistort_pixels(uv)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-15)
    ref = cv2.undistortPoints(
        uv.reshape(-1, 1, 2), cam.K, np.array(cam.dist), P=cam.K, criteria=criteria
    )
    ref = ref.reshape(-1, 2)
    # compare where OpenCV's iteration converged (its result re-distorts onto the input)
    ref_back = cam.normalized_to_pixels(cam.distort(cam.pixels_to_normalized(ref)))
    converged = np.all(np.abs(ref_back - uv) < 1e-9, axis=1)
    assert converged.mean() > 0.8
    np.testing.assert_allclose(ours[converged], ref[converged], atol=1e-6)
    ours_back = cam.normalized_to_pixels(cam.distort(cam.pixels_to_normalized(ours)))
    np.testing.assert_allclose(ours_back, uv, atol=1e-9)


@pytest.mark.parametrize("seed", range(10))
def test_unproject_inverts_project(seed: int) -> None:
    rng = np.random.default_rng(200 + seed)
    cam = random_camera(rng, distorted=True)
    uv = image_pixels(rng, cam, 100)
    rays = cam.unproject(uv)
    np.testing.assert_allclose(cam.project(rays * 3.0), uv, atol=1e-6)


@pytest.mark.parametrize("seed", range(10))
def test_homography_matches_find_homography(seed: int) -> None:
    rng = np.random.default_rng(300 + seed)
    cam = random_camera(rng, distorted=False)
    T = random_pose(rng)
    xy = rng.uniform(-1.5, 1.5, size=(50, 2))
    uv = floor_to_image(cam, T, xy)
    H_ref, _ = cv2.findHomography(xy, uv, 0)
    H = floor_homography(cam.K, T)

    def mapped(M: np.ndarray) -> np.ndarray:
        uvh = np.c_[xy, np.ones(len(xy))] @ M.T
        return uvh[:, :2] / uvh[:, 2:]

    np.testing.assert_allclose(mapped(H), uv, atol=1e-6)  # exact by construction
    np.testing.assert_allclose(mapped(H), mapped(H_ref), atol=1e-4)  # OpenCV's is a fit
    np.testing.assert_allclose(H, H_ref / H_ref[2, 2], rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("seed", range(10))
def test_floor_round_trip_with_distortion(seed: int) -> None:
    rng = np.random.default_rng(400 + seed)
    cam = random_camera(rng, distorted=True)
    T = random_pose(rng)
    xy = rng.uniform(-1.0, 1.0, size=(100, 2))
    back = image_to_floor(cam, T, floor_to_image(cam, T, xy))
    np.testing.assert_allclose(back, xy, atol=1e-7)


def test_transforms_round_trip() -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        w = rng.normal(size=3)
        R = rotvec_to_matrix(w)
        ref, _ = cv2.Rodrigues(w)
        np.testing.assert_allclose(R, ref, atol=1e-12)
        np.testing.assert_allclose(rotvec_to_matrix(matrix_to_rotvec(R)), R, atol=1e-9)
    T = random_pose(rng)
    p = rng.normal(size=(10, 3))
    np.testing.assert_allclose(apply(invert(T), apply(T, p)), p, atol=1e-12)


def test_look_at_points_camera_at_target() -> None:
    T = look_at([3.0, 1.0, 2.5], [0.0, 0.0, 0.2])
    p = apply(T, np.array([[0.0, 0.0, 0.2]]))
    np.testing.assert_allclose(p[0, :2], 0.0, atol=1e-12)
    assert p[0, 2] > 0
    # image "down" points to the floor: the floor origin is below the image centre row
    cam = Camera(640, 480, 500, 500, 320, 240)
    assert cam.project_from(T, [[0.0, 0.0, 0.0]])[0, 1] > 240
