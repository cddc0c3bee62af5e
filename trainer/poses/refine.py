"""Joint refinement of the spin model on all frames by silhouette coherence.

The geometry (camera tilt and roll, the axis position on the floor) is fitted by
Powell's method on the coherence penalty of a set of views, the camera height held at
its anchored value; each frame's heading is then searched on a grid about its current
value against the hull of the views, and the headings are smoothed in time (the spin
rate varies smoothly); both run twice (`REFINE_ROUNDS`). The floor is re-anchored after
each geometry fit. Each geometry fit
also starts from 1 and 2 degrees more and less tilt along the tilt-depth valley (the axis
foot on its image ray) and keeps the most coherent: from its single start Powell's method
stopped 1.3 degrees and 6 cm short of a more coherent geometry on cam1 seed 0.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import minimize
from scipy.signal import savgol_filter

from nerfoot.geometry import rot_z
from trainer.pipeline.stage import Progress
from trainer.pipeline.threads import thread_map
from trainer.poses.anchor import robot_radius
from trainer.poses.coherence import Coherence
from trainer.poses.silhouettes import Silhouettes
from trainer.poses.spin import SpinModel

log = logging.getLogger(__name__)

Array = npt.NDArray[np.float64]


def geometry_params(model: SpinModel) -> Array:
    """(tilt, roll, forward, side): camera pitch and roll, axis floor point on the floor.

    forward/side are the axis point's offsets from the floor point under the camera, along
    the optical axis' horizontal direction and to its left.
    """
    up = model.up
    tilt = float(np.arcsin(np.clip(-up[2], -1.0, 1.0)))
    roll = float(np.arctan2(up[0], -up[1]))
    e_fwd, e_side = _floor_basis(up)
    rel = model.axis_floor + model.camera_height * up
    return np.array([tilt, roll, rel @ e_fwd, rel @ e_side])


def model_from_params(params: Array, height: float, angles: dict[int, float]) -> SpinModel:
    """The spin model of `geometry_params` values at camera height `height`."""
    tilt, roll, fwd, side = (float(x) for x in params)
    up = rot_z(roll) @ np.array([0.0, -np.cos(tilt), -np.sin(tilt)])
    e_fwd, e_side = _floor_basis(up)
    axis_floor = -height * up + fwd * e_fwd + side * e_side
    return SpinModel(up=up, axis_floor=axis_floor, angles=angles)


def _floor_basis(up: Array) -> tuple[Array, Array]:
    z = np.array([0.0, 0.0, 1.0])
    fwd = z - (z @ up) * up
    fwd /= np.linalg.norm(fwd)
    return fwd, np.cross(up, fwd)


def coherence_for(model: SpinModel, sil: Silhouettes, views: list[int]) -> Coherence:
    """A coherence measure over `views` with the robot region sized from the silhouettes."""
    radius = robot_radius(model, sil, views)
    return Coherence(sil, views, radius=radius, top=min(0.9 * model.camera_height, 2 * radius))


def fit_geometry(model: SpinModel, coh: Coherence, iters: int) -> tuple[float, SpinModel]:
    """Powell's method on (tilt, roll, axis position), camera height and headings fixed:
    the fitted model and its coherence penalty."""
    height = model.camera_height
    x0 = geometry_params(model)
    scale = np.array([np.deg2rad(1.0), np.deg2rad(1.0), 0.02 * height, 0.02 * height])

    def cost(z: Array) -> float:
        return coh.penalty(model_from_params(x0 + z * scale, height, model.angles))

    res = minimize(cost, np.zeros(4), method="Powell", options={"maxfev": iters, "xtol": 0.05})
    log.debug("geometry fit: penalty %.4f in %d evaluations", res.fun, res.nfev)
    return float(res.fun), model_from_params(x0 + res.x * scale, height, model.angles)


VALLEY_STARTS_DEG = (-2.0, -1.0, 1.0, 2.0)
"""Extra starts of each geometry fit: camera tilt changes along the tilt-depth valley."""


def along_valley(model: SpinModel, dtilt: float) -> SpinModel:
    """The camera tilted by `dtilt` more, the axis foot kept on its image ray and the height.

    Silhouette coherence is weakest along this direction (more tilt and a nearer axis
    explain the silhouettes almost as well), and Powell's method from a single start
    stays in the first dip it finds there.
    """
    tilt, roll, _, _ = geometry_params(model)
    up = rot_z(roll) @ np.array([0.0, -np.cos(tilt + dtilt), -np.sin(tilt + dtilt)])
    return with_up(model, up)


def with_up(model: SpinModel, up: Array) -> SpinModel:
    """The model with the floor normal `up`, the axis foot kept on its image ray and the
    camera height kept: the images pin that ray far better than the depth along it."""
    ray = model.axis_floor / np.linalg.norm(model.axis_floor)
    depth = model.camera_height / max(float(-(ray @ up)), 1e-3)
    return SpinModel(up=up, axis_floor=depth * ray, angles=model.angles)


def fit_geometry_starts(model: SpinModel, coh: Coherence, iters: int) -> SpinModel:
    """`fit_geometry` from the model and from starts along the tilt-depth valley; the best.

    The fits are independent: they run in threads."""
    starts = [model] + [along_valley(model, float(np.deg2rad(d))) for d in VALLEY_STARTS_DEG]
    fits = thread_map(lambda m: fit_geometry(m, coh, iters), starts)
    return min(fits, key=lambda fit: fit[0])[1]


def search_headings(
    model: SpinModel,
    coh: Coherence,
    frames: Sequence[int],
    *,
    half_range: float,
    steps: int,
    progress: Progress,
    label: str,
) -> dict[int, float]:
    """Best heading of each frame on a grid of `steps` within +-`half_range` of its own.

    Each frame is searched against the same table of the views: the frames run in threads."""
    points, owner = coh.all_rays(model)
    table = coh.depth_table(model, points)
    grid = np.linspace(-half_range, half_range, steps)

    def best(f: int) -> float:
        cand = (model.angles[f] + grid).tolist()
        pen = coh.frame_penalties(model, f, cand, table=table, owner=owner, points=points)
        k = int(np.argmin(pen))
        heading = float(cand[k])
        if 0 < k < steps - 1:
            a, b, c = pen[k - 1], pen[k], pen[k + 1]
            denom = a - 2 * b + c
            if denom > 1e-12:
                heading += float(0.5 * (a - c) / denom) * (grid[1] - grid[0])
        return heading

    found = progress.track(thread_map(best, frames), len(frames), label)
    return dict(zip(frames, found, strict=True))


def smooth_headings(angles: dict[int, float], n: int, window: int) -> dict[int, float]:
    """Headings for all `n` frames: measured ones smoothed in time, others interpolated."""
    known = sorted(angles)
    a = np.unwrap([angles[f] for f in known])
    if len(known) == n and n > window:
        a = savgol_filter(a, window, 2)
    full = np.interp(np.arange(n), known, a)
    return dict(enumerate(full.tolist()))


REFINE_ROUNDS = 2
"""Rounds of geometry fit, then heading search. Headings searched under the first round's
geometry keep a once-per-turn wave that made up for its axis; searched again under the
second's, the photometric step's spin RMS on cam1 seeds 3 and 16 fell from 0.66-0.73 to
0.42-0.46 deg (docs/lab/2026-12-24-poses-sessions.md, "A second round of geometry fit")."""


def refine(
    model: SpinModel,
    sil: Silhouettes,
    views: list[int],
    *,
    iters: int,
    progress: Progress,
    anchor: Callable[[SpinModel], SpinModel] | None = None,
) -> tuple[SpinModel, dict[str, Any]]:
    """Rounds of geometry fit (re-anchored) and heading search on every frame; figures."""
    n = len(sil.masks)
    coh = coherence_for(model, sil, views)
    before = coh.penalty(model)
    for _ in range(REFINE_ROUNDS):
        model = fit_geometry_starts(model, coh, iters)
        if anchor is not None:
            model = anchor(model)
        for degrees, steps in ((3.0, 7), (1.0, 5)):
            found = search_headings(
                model,
                coh,
                list(range(n)),
                half_range=float(np.deg2rad(degrees)),
                steps=steps,
                progress=progress,
                label=f"headings +-{degrees:.0f} deg",
            )
            model = replace(model, angles=smooth_headings(found, n, 7))
    after = coh.penalty(model)
    log.info("refinement: coherence penalty %.4f -> %.4f", before, after)
    return model, {"coherence_before": round(before, 5), "coherence_after": round(after, 5)}
