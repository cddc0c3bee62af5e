"""Silhouette coherence: how well the silhouettes agree with each other under a spin model.

For each view, rays through points of its silhouette's contour must meet the visual hull
of the *other* views (Hernández, Schmitt and Cipolla, "Silhouette coherence for camera
calibration under circular motion", PAMI 2007). A ray's score is the largest, along the
ray, of the smallest signed distance (pixels, positive inside) of its points over the
other views' silhouettes; a negative score means the other views carve away what this
view sees. The penalty sums the squared shortfalls below a small tolerance.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from nerfoot.geometry import apply
from trainer.poses.silhouettes import Silhouettes, pixel_rays_robot, ray_cylinder_span
from trainer.poses.spin import SpinModel

Array = npt.NDArray[np.float64]


@dataclass
class Coherence:
    """Contour rays of a set of views and the penalty of a spin model on them."""

    sil: Silhouettes
    views: list[int]
    radius: float
    """Robot region: a vertical cylinder of this radius about the axis (model units)."""
    top: float
    """Robot region: from the floor up to this height."""
    samples: int = 32
    contour: int = 28
    tol: float = 0.5
    scale_px: float = 1.0
    top_samples: int = 4
    _pix: dict[int, Array] = field(default_factory=dict, init=False)

    def pixels(self, frame: int) -> Array:
        """Contour pixels of `frame` (cached)."""
        if frame not in self._pix:
            self._pix[frame] = self.sil.contour_pixels(frame, self.contour)
        return self._pix[frame]

    def ray_points(self, model: SpinModel, frame: int) -> Array:
        """(C, K, 3) robot-frame samples along the contour rays of `frame`, in the region."""
        uv = self.pixels(frame)
        origin, dirs = pixel_rays_robot(model, self.sil.camera, frame, uv)
        t0, t1 = ray_cylinder_span(origin, dirs, self.radius)
        # Rays go down: clip to the slab 0 <= z <= top as well.
        dz = np.where(np.abs(dirs[:, 2]) < 1e-9, -1e-9, dirs[:, 2])
        tz_top = (self.top - origin[2]) / dz
        tz_floor = (0.0 - origin[2]) / dz
        lo = np.maximum(t0, np.minimum(tz_top, tz_floor))
        hi = np.minimum(t1, np.maximum(tz_top, tz_floor))
        hi = np.maximum(hi, lo)
        steps = np.linspace(0.0, 1.0, self.samples)
        ts = lo[:, None] + (hi - lo)[:, None] * steps[None, :]
        out: Array = origin + ts[..., None] * dirs[:, None, :]
        return out

    def depth_in(self, model: SpinModel, frame: int, points: Array) -> npt.NDArray[np.float32]:
        """Signed distance of robot-frame points (..., 3) in `frame`'s silhouette."""
        flat = points.reshape(-1, 3)
        uv = self.sil.camera.project(apply(model.T_cam_robot(frame), flat))
        return self.sil.sample(frame, uv).reshape(points.shape[:-1])

    def shortfall(self, scores: npt.NDArray[np.float32]) -> float:
        """Robust (Cauchy) sum of the shortfalls of ray scores below `-tol`, in pixels.

        Robust because a mask error in one view (a missed wheel edge) must not outweigh
        the many rays that agree.
        """
        s = np.minimum(scores + self.tol, 0.0) / self.scale_px
        return float(np.sum(np.log1p(s * s)))

    def all_rays(self, model: SpinModel) -> tuple[Array, npt.NDArray[np.int64]]:
        """Samples of every view's contour rays (R, K, 3) and the view each ray belongs to."""
        pts, owner = [], []
        for i, v in enumerate(self.views):
            p = self.ray_points(model, v)
            pts.append(p)
            owner.append(np.full(len(p), i))
        return np.concatenate(pts), np.concatenate(owner)

    def depth_table(self, model: SpinModel, points: Array) -> npt.NDArray[np.float32]:
        """(V, R, K) signed distances of ray samples in every view."""
        return np.stack([self.depth_in(model, v, points) for v in self.views])

    def penalty(self, model: SpinModel) -> float:
        """Total coherence penalty of the views (lower is better, 0 is fully coherent)."""
        points, owner = self.all_rays(model)
        table = self.depth_table(model, points)
        table[owner, np.arange(len(owner))] = np.inf
        return self.shortfall(table.min(axis=0).max(axis=1)) / max(1, len(owner))

    def frame_penalties(
        self,
        model: SpinModel,
        frame: int,
        candidates: Sequence[float],
        *,
        table: npt.NDArray[np.float32],
        owner: npt.NDArray[np.int64],
        points: Array,
    ) -> Array:
        """Penalty of each candidate heading of `frame`, the other views held fixed.

        Two terms: this frame's contour rays against the hull of the views, and the views'
        contour rays against the hull including this frame.
        """
        own_view = self.views.index(frame) if frame in self.views else -1
        others = [i for i in range(len(self.views)) if i != own_view]
        masked = table.copy()
        masked[owner, np.arange(len(owner))] = np.inf
        if own_view >= 0:
            masked[own_view] = np.inf
        base = masked.min(axis=0)
        keep = owner != own_view
        # Only the few best samples of a ray can carry its score: keep those (speed).
        best = np.argsort(-base[keep], axis=1)[:, : self.top_samples]
        rows = np.arange(best.shape[0])[:, None]
        base_top = base[keep][rows, best]
        points_top = points[keep][rows, best]
        out = []
        for theta in candidates:
            trial = SpinModel(model.up, model.axis_floor, {**model.angles, frame: float(theta)})
            own = self.ray_points(trial, frame)
            d_own = np.min([self.depth_in(trial, self.views[i], own) for i in others], axis=0)
            d_views = np.minimum(base_top, self.depth_in(trial, frame, points_top))
            out.append(self.shortfall(d_own.max(axis=1)) + self.shortfall(d_views.max(axis=1)))
        return np.asarray(out)
