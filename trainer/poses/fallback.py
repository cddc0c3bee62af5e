"""The feature-free circular-motion estimate, for robots SfM cannot register.

From the silhouettes alone:
- the union of all silhouettes is the image of the robot's swept solid of revolution;
  the lower edge of that union is (close to) the image of a circle on the floor about the
  axis, an ellipse whose centre is the axis' floor point and whose axis ratio gives the
  camera's elevation, hence the tilt (roll starts at 0);
- the silhouettes repeat as the robot turns, so their self-similarity gives the period
  (a half turn for robots that look alike front and back, so both are tried, in both
  directions), hence a constant spin rate;
- silhouette coherence picks the best of those hypotheses, fits the geometry, and
  searches each view's heading (the spin rate is not constant).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import replace

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.geometry import Camera
from trainer.pipeline.stage import Progress
from trainer.poses.refine import coherence_for, fit_geometry, search_headings, smooth_headings
from trainer.poses.silhouettes import Silhouettes
from trainer.poses.spin import SpinModel

log = logging.getLogger(__name__)


def floor_ellipse(union: npt.NDArray[np.bool_]) -> tuple[float, float, float, float]:
    """(u0, v0, a, b): the lower half-ellipse fitted to the union's lower edge."""
    cols = np.flatnonzero(union.any(axis=0))
    u_min, u_max = float(cols[0]), float(cols[-1])
    u0, a = (u_min + u_max) / 2.0, max((u_max - u_min) / 2.0, 1.0)
    rows = union.shape[0] - 1 - np.argmax(union[::-1, :], axis=0)
    central = cols[np.abs(cols - u0) < 0.7 * a]
    x = (central - u0) / a
    s = np.sqrt(np.clip(1.0 - x * x, 0.0, 1.0))
    A = np.column_stack([np.ones_like(s), s])
    (v0, b), *_ = np.linalg.lstsq(A, rows[central].astype(np.float64), rcond=None)
    return u0, float(v0), a, float(max(b, 0.05 * a))


def foot_ray(camera: Camera, union: npt.NDArray[np.bool_]) -> npt.NDArray[np.float64]:
    """Unit ray (camera frame) towards the centre of the union's floor ellipse."""
    u0, v0, _, _ = floor_ellipse(union)
    ray = camera.unproject(np.array([[u0, v0]]))[0]
    out: npt.NDArray[np.float64] = ray / np.linalg.norm(ray)
    return out


def geometry_at_tilt(ray: npt.NDArray[np.float64], tilt: float, height: float) -> SpinModel:
    """Camera pitched down by `tilt` (roll 0), the axis foot on the floor along `ray`."""
    up = np.array([0.0, -np.cos(tilt), -np.sin(tilt)])
    below = float(-(ray @ up))
    t = height / max(below, 1e-3)
    return SpinModel(up=up, axis_floor=t * ray, angles={})


def initial_tilts(camera: Camera, union: npt.NDArray[np.bool_]) -> list[float]:
    """Tilts to try: a grid, plus the one the floor ellipse's axis ratio suggests.

    The ellipse alone is a poor guess where the robot's widest part is above the floor
    (its outline is then not the floor circle's), so coherence picks among the grid.
    """
    _, _, a, b = floor_ellipse(union)
    elevation = float(np.arcsin(np.clip(b / a, np.sin(np.deg2rad(5)), np.sin(np.deg2rad(85)))))
    ray = foot_ray(camera, union)
    grid = np.deg2rad(np.linspace(0.0, 89.0, 891))
    below = ray[1] * np.cos(grid) + ray[2] * np.sin(grid)
    guess = float(grid[np.argmin(np.abs(below - np.sin(elevation)))])
    log.info(
        "fallback: floor ellipse suggests elevation %.1f deg, tilt %.1f deg",
        np.degrees(elevation),
        np.degrees(guess),
    )
    # Only tilts that put the axis foot below the horizon (the floor is seen).
    tilts = [
        t
        for t in np.deg2rad(np.arange(6.0, 84.0, 4.0))
        if ray[1] * np.cos(t) + ray[2] * np.sin(t) > 0.02
    ]
    return [guess, *tilts]


def period_candidates(masks: npt.NDArray[np.bool_]) -> list[float]:
    """Frames per full turn worth trying: the silhouettes' repeat lag, twice it, all frames."""
    n = len(masks)
    union = masks.any(axis=0)
    ys, xs = np.nonzero(union)
    crop = masks[:, ys.min() : ys.max() + 1, xs.min() : xs.max() + 1].astype(np.float32)
    desc = np.stack([cv2.resize(m, (24, 24), interpolation=cv2.INTER_AREA).ravel() for m in crop])
    lags = np.arange(max(3, n // 10), n - max(3, n // 15))
    if len(lags) == 0:
        return [float(n)]
    dist = np.array([np.mean(np.linalg.norm(desc[k:] - desc[:-k], axis=1)) for k in lags])
    k1 = float(lags[int(np.argmin(dist))])
    out: list[float] = []
    for p in (k1, 2.0 * k1, float(n)):
        if all(abs(p - q) > 0.1 * q for q in out):
            out.append(p)
    return out


def circular_motion(
    masks: npt.NDArray[np.bool_],
    sil: Silhouettes,
    views: Sequence[int],
    *,
    height: float,
    progress: Progress,
    iters: int = 40,
) -> SpinModel:
    """A spin model (camera height `height`) from silhouettes alone."""
    n = len(masks)
    union = np.asarray(masks.any(axis=0))
    ray = foot_ray(sil.camera, union)
    views = list(views)
    periods = period_candidates(masks)
    coh = coherence_for(
        replace(
            geometry_at_tilt(ray, np.deg2rad(30.0), height), angles=dict.fromkeys(range(n), 0.0)
        ),
        sil,
        views,
    )
    hypotheses = []
    for tilt in initial_tilts(sil.camera, union):
        base = geometry_at_tilt(ray, tilt, height)
        for period in periods:
            for direction in (1.0, -1.0):
                angles = {f: direction * 2.0 * np.pi * f / period for f in range(n)}
                trial = replace(base, angles=angles)
                hypotheses.append((coh.penalty(trial), period, direction, tilt, trial))
    hypotheses.sort(key=lambda h: h[0])
    pen, period, direction, tilt, _ = hypotheses[0]
    log.info(
        "fallback: best start %.1f frames per turn, direction %+.0f, tilt %.0f deg: penalty %.4f",
        period,
        direction,
        np.degrees(tilt),
        pen,
    )
    # Fit the most coherent hypotheses (a wrong start can rank a right one second, unless
    # the first is clearly ahead).
    close = [h for h in hypotheses[:2] if h[0] < 1.5 * hypotheses[0][0]]
    model = min((fit_geometry(h[4], coh, iters) for h in close), key=lambda fit: fit[0])[1]
    for half_range, steps in ((np.deg2rad(24.0), 17), (np.deg2rad(6.0), 9)):
        found = search_headings(
            model,
            coh,
            views,
            half_range=half_range,
            steps=steps,
            progress=progress,
            label="fallback headings",
        )
        model = replace(model, angles=smooth_headings(found, n, 7))
        _, model = fit_geometry(model, coh, iters)
    return model
