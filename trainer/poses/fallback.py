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


def initial_geometry(camera: Camera, union: npt.NDArray[np.bool_], height: float) -> SpinModel:
    """Tilt and axis floor point from the union's floor ellipse (roll 0, no headings)."""
    u0, v0, a, b = floor_ellipse(union)
    elevation = float(np.arcsin(np.clip(b / a, np.sin(np.deg2rad(5)), np.sin(np.deg2rad(85)))))
    ray = camera.unproject(np.array([[u0, v0]]))[0]
    ray /= np.linalg.norm(ray)
    tilts = np.deg2rad(np.linspace(0.0, 89.0, 891))
    # Elevation of the ray below the horizon for each tilt: ray . (0, cos t, sin t).
    below = ray[1] * np.cos(tilts) + ray[2] * np.sin(tilts)
    tilt = float(tilts[np.argmin(np.abs(below - np.sin(elevation)))])
    up = np.array([0.0, -np.cos(tilt), -np.sin(tilt)])
    t = -height / float(ray @ up)
    log.info(
        "fallback start: elevation %.1f deg, tilt %.1f deg, axis at %.2f (model units)",
        np.degrees(elevation),
        np.degrees(tilt),
        t,
    )
    return SpinModel(up=up, axis_floor=t * ray, angles={})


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
    base = initial_geometry(sil.camera, np.asarray(masks.any(axis=0)), height)
    views = list(views)
    coh = coherence_for(replace(base, angles=dict.fromkeys(range(n), 0.0)), sil, views)
    hypotheses = []
    for period in period_candidates(masks):
        for direction in (1.0, -1.0):
            angles = {f: direction * 2.0 * np.pi * f / period for f in range(n)}
            trial = replace(base, angles=angles)
            pen = coh.penalty(trial)
            log.info(
                "fallback: %.1f frames per turn, direction %+.0f: penalty %.4f",
                period,
                direction,
                pen,
            )
            hypotheses.append((pen, period, direction, trial))
    hypotheses.sort(key=lambda h: h[0])
    # Fit the most coherent hypotheses (a wrong start can rank a right one second, unless
    # the first is clearly ahead).
    close = [h for h in hypotheses[:2] if h[0] < 1.5 * hypotheses[0][0]]
    fitted = [(coh.penalty(m := fit_geometry(h[3], coh, iters)), m) for h in close]
    model = min(fitted, key=lambda f: f[0])[1]
    for half_range, steps in ((np.deg2rad(24.0), 17), (np.deg2rad(6.0), 9)):
        found = search_headings(
            model,
            coh,
            views,
            half_range=half_range,
            steps=steps,
            track=lambda fs: progress.track(fs, len(fs), "fallback headings"),
        )
        model = replace(model, angles=smooth_headings(found, n, 7))
        model = fit_geometry(model, coh, iters)
    return model
