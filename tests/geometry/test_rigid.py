"""Rigid 2D fits (RANSAC, then least squares without scale) and Pose2D's algebra."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nerfoot.geometry import Pose2D
from nerfoot.geometry.rigid import fit_rigid, kabsch_2d

pytestmark = pytest.mark.gateway

TRUTH = Pose2D(0.81, -0.4, math.radians(29.9))


def _close(a: Pose2D, b: Pose2D, metres: float = 1e-9, radians: float = 1e-9) -> bool:
    turn = math.atan2(math.sin(a.yaw - b.yaw), math.cos(a.yaw - b.yaw))
    return math.hypot(a.x - b.x, a.y - b.y) <= metres and abs(turn) <= radians


def test_compose_and_inverse_are_the_matrices_product_and_inverse() -> None:
    other = Pose2D(-1.2, 0.3, 2.9)
    both = TRUTH.compose(other)
    assert np.allclose(both.matrix(), TRUTH.matrix() @ other.matrix())
    assert np.allclose(TRUTH.inverse().matrix(), np.linalg.inv(TRUTH.matrix()))
    assert _close(TRUTH.compose(TRUTH.inverse()), Pose2D(0.0, 0.0, 0.0))
    assert -math.pi < both.yaw <= math.pi


def test_kabsch_recovers_a_rigid_transform_exactly() -> None:
    a = np.random.default_rng(0).uniform(-2, 2, (30, 2))
    assert _close(kabsch_2d(a, TRUTH.apply(a)), TRUTH)


def test_ransac_drops_outliers_and_the_fit_keeps_scale_one() -> None:
    rng = np.random.default_rng(1)
    a = rng.uniform(-1.5, 1.5, (200, 2))
    b = TRUTH.apply(a) + rng.normal(0.0, 0.01, a.shape)
    wrong = rng.choice(len(a), 40, replace=False)
    b[wrong] += rng.uniform(0.3, 1.0, (40, 2))  # wrong matches, tens of centimetres off
    fit = fit_rigid(a, b, threshold_m=0.05)
    assert _close(fit.transform, TRUTH, metres=0.005, radians=math.radians(0.3))
    assert not fit.inliers[wrong].any()
    assert fit.inlier_count >= 150
    assert 0.008 < fit.rms_m < 0.02 and fit.max_m < 0.05
    assert fit.spread_m > 1.0
    again = fit_rigid(a, b, threshold_m=0.05)  # the same inputs, the same outputs
    assert again.transform == fit.transform and np.array_equal(again.inliers, fit.inliers)


def test_a_scaled_frame_is_fitted_rigidly_with_its_scale_in_the_residuals() -> None:
    a = np.random.default_rng(2).uniform(-1.0, 1.0, (50, 2))
    b = TRUTH.apply(a * 1.02)  # one floor frame 2 % too large (a calibration's scale error)
    fit = fit_rigid(a, b, threshold_m=0.1)
    assert _close(fit.transform, TRUTH, metres=0.01, radians=1e-6)
    assert fit.rms_m > 0.005  # the scale shows, it is not absorbed


def test_too_few_points_are_refused() -> None:
    with pytest.raises(ValueError, match="needs 3"):
        fit_rigid(np.zeros((2, 2)), np.zeros((2, 2)), 0.05)
