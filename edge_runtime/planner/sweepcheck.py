"""The exact footprint check: every candidate's swept footprint against the clearance grid.

Soundness (docs/planner.md has the argument in full): the footprint's boundary is sampled at
spacing s <= grid resolution; between two checked poses no footprint point moves more than
m (known per sub-step, since each sub-step is an arc of constant velocity). A sample whose
clearance bound exceeds s/2 + m/2 (+ margin) therefore proves that no boundary point within
s/2 of it, at any time within half a sub-step of that pose, touches forbidden floor. The
boundary never touching forbidden floor and the start footprint containing none (checked
exactly with shapely) mean no forbidden floor is ever inside the swept shape either.

Speed: samples are grouped in a tree of boundary chunks (a disc per chunk: its middle
sample and radius). A chunk whose centre clears its radius + gap is safe in one lookup; one
whose centre itself fails proves the candidate unsafe; only the rest are split. Poses far
from forbidden floor cost one lookup, and unsafe candidates drop out early.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from edge_runtime.planner.floor import DrivableFloor
from nerfoot.geometry import Footprint

F64 = npt.NDArray[np.float64]
_BRANCH = 4
_TOP_GROUP = 64


@dataclass(frozen=True)
class _Level:
    centres: npt.NDArray[np.complex128]  # (parents, branching): x + iy, robot frame
    radii: F64  # (parents, branching)
    is_sample: bool  # the centre is itself a boundary sample (its failure is final)


@dataclass(frozen=True)
class CheckResult:
    """Per candidate: safe, and a lower bound of its swept boundary's clearance (metres)."""

    safe: npt.NDArray[np.bool_]
    clearance: F64
    lookups: int


class SweepChecker:
    """Boundary samples of one footprint at one spacing, arranged for the hierarchical check."""

    def __init__(self, footprint: Footprint, spacing: float) -> None:
        self.spacing = float(spacing)
        self.levels = _build_levels(footprint.densified(spacing))

    def check(
        self,
        floor: DrivableFloor,
        poses: F64,
        motion: F64,
        margin: float,
    ) -> CheckResult:
        """Check candidates' poses (N, K+1, 3), `motion` (N, K) being each sub-step's largest
        footprint-point displacement, keeping `margin` metres of extra clearance, and the
        floor's pose-error allowance at each pose's origin (`DrivableFloor.allowing`)."""
        n, k1, _ = poses.shape
        step_gap = np.zeros((n, k1))
        step_gap[:, :-1] = motion
        step_gap[:, 1:] = np.maximum(step_gap[:, 1:], motion)
        # per pose, in grid units (complex numbers: a rotation and a shift is one multiply-add)
        inv = 1.0 / floor.resolution
        shift = ((poses[..., 0] - floor.origin[0]) + 1j * (poses[..., 1] - floor.origin[1])) * inv
        shift = shift.ravel()
        turn = np.exp(1j * poses[..., 2]).ravel()
        geo = (0.5 * (self.spacing + step_gap)).ravel()  # sampling gaps, metres
        thr = geo + margin
        if floor.allowance is not None:  # and room for where the robot may truly be
            thr += floor.allowance_grid(np.asarray(shift, np.complex128))
        cand_of = np.repeat(np.arange(n), k1)
        alive = np.ones(n, dtype=bool)
        clearance = np.full(n, np.inf)
        # entries: (pose, parent node); each is checked against all children of its parent
        pidx = np.arange(n * k1)
        parent = np.zeros(n * k1, dtype=np.intp)
        lookups = 0
        for level in self.levels:
            if pidx.size == 0:
                break
            centre = (level.centres * inv)[parent]  # (M, b) complex, grid units
            radius = level.radii[parent]
            d = floor.lookup_grid(centre * turn[pidx, None] + shift[pidx, None])
            lookups += d.size
            t = thr[pidx, None]
            excess = d - radius
            ok = excess > t
            cand = cand_of[pidx]
            np.minimum.at(
                clearance, cand, np.where(ok, excess - geo[pidx, None], np.inf).min(axis=1)
            )
            if level.is_sample:
                bad = d <= t
                alive[cand[bad.any(axis=1)]] = False
                split = ~(ok | bad) & alive[cand][:, None]
            else:
                split = ~ok
            r, c = np.nonzero(split)
            pidx = pidx[r]
            parent = parent[r] * level.centres.shape[1] + c
        clearance[~alive] = -np.inf
        return CheckResult(safe=alive, clearance=clearance, lookups=lookups)


def _build_levels(samples: F64) -> list[_Level]:
    """Root disc, then boundary chunks of 64, 32, ..., 2 samples, then the samples themselves;
    each level's nodes grouped by parent: `children` is (parents, branching, 3)."""
    m = len(samples)
    top = _TOP_GROUP if m > _TOP_GROUP else _BRANCH
    n_top = -(-m // top)
    padded = np.concatenate([samples, np.repeat(samples[-1:], n_top * top - m, axis=0)])
    lo, hi = samples.min(axis=0), samples.max(axis=0)
    root = 0.5 * (lo + hi)
    root_radius = float(np.max(np.linalg.norm(samples - root, axis=1)))
    levels = [_Level(np.array([[root[0] + 1j * root[1]]]), np.array([[root_radius]]), False)]
    group, parents = top, 1
    while group >= 1:
        chunks = padded.reshape(-1, group, 2)
        centres = chunks[:, group // 2]
        radii = np.max(np.linalg.norm(chunks - centres[:, None, :], axis=2), axis=1)
        z = (centres[:, 0] + 1j * centres[:, 1]).reshape(parents, -1)
        levels.append(_Level(z, radii.reshape(parents, -1), True))
        group, parents = group // _BRANCH, len(radii)
    return levels
