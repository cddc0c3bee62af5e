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
_BRANCH = 2
_TOP_GROUP = 64


@dataclass(frozen=True)
class _Level:
    children: F64  # (parents, branching, 3): centre x, y (robot frame), radius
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
        samples = footprint.densified(spacing)
        self.spacing = float(spacing)
        self.radius = float(np.max(np.linalg.norm(footprint.points, axis=1)))
        self.levels = _build_levels(samples)
        self.n_samples = len(samples)

    def check(
        self,
        floor: DrivableFloor,
        poses: F64,
        motion: F64,
        margin: float,
    ) -> CheckResult:
        """Check candidates' poses (N, K+1, 3), `motion` (N, K) being each sub-step's largest
        footprint-point displacement, keeping `margin` metres of extra clearance."""
        n, k1, _ = poses.shape
        step_gap = np.zeros((n, k1))
        step_gap[:, :-1] = motion
        step_gap[:, 1:] = np.maximum(step_gap[:, 1:], motion)
        # one row per pose: x, y, cos, sin, geometric gap (gathered once per level)
        table = np.empty((n * k1, 5))
        table[:, 0] = poses[..., 0].ravel()
        table[:, 1] = poses[..., 1].ravel()
        table[:, 2] = np.cos(poses[..., 2]).ravel()
        table[:, 3] = np.sin(poses[..., 2]).ravel()
        table[:, 4] = (0.5 * (self.spacing + step_gap)).ravel()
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
            rows = table[pidx]
            node = level.children[parent]  # (M, b, 3)
            cx, cy = node[..., 0], node[..., 1]
            ca, sa = rows[:, 2:3], rows[:, 3:4]
            d = floor.lookup(cx * ca - cy * sa + rows[:, 0:1], cx * sa + cy * ca + rows[:, 1:2])
            lookups += d.size
            geo = rows[:, 4:5]
            bound = d - node[..., 2] - geo
            ok = bound > margin
            cand = cand_of[pidx]
            np.minimum.at(clearance, np.broadcast_to(cand[:, None], ok.shape)[ok], bound[ok])
            if level.is_sample:
                bad = d <= geo + margin
                alive[cand[bad.any(axis=1)]] = False
                split = ~(ok | bad) & alive[cand][:, None]
            else:
                split = ~ok
            r, c = np.nonzero(split)
            pidx = pidx[r]
            parent = parent[r] * level.children.shape[1] + c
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
    levels = [_Level(np.array([[[root[0], root[1], root_radius]]]), False)]
    group, parents = top, 1
    while group >= 1:
        chunks = padded.reshape(-1, group, 2)
        centres = chunks[:, group // 2]
        radii = np.max(np.linalg.norm(chunks - centres[:, None, :], axis=2), axis=1)
        table = np.column_stack([centres, radii])
        levels.append(_Level(table.reshape(parents, -1, 3), True))
        group, parents = group // _BRANCH, len(table)
    return levels
