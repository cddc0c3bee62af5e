"""`nerfoot bench planner`: how long planning takes, on fixed scenes that stress the check.

Scenes (a Husky-sized footprint, 1 cm grid): `open` (mid-room, nothing near), `wall` (a wall
0.6 m ahead), `clutter` (brushing past a pillar) and `corridor` (0.80 m wide for a 0.67 m
robot: every pose is within 7 cm of a wall, the check's worst case). They run in turn, so
CPU contention hits them alike; wall time and the thread's CPU time are both reported.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from shapely.geometry import box

from edge_runtime.planner.floor import DrivableFloor
from edge_runtime.planner.goals import Goal
from edge_runtime.planner.params import Limits, PlannerParams
from edge_runtime.planner.planner import Planner
from nerfoot.geometry import Camera, Footprint, Pose2D, look_at

HUSKY = Footprint(
    np.array(
        [
            [-0.40, -0.335],
            [0.50, -0.335],
            [0.59, -0.25],
            [0.59, 0.25],
            [0.50, 0.335],
            [-0.40, 0.335],
            [-0.45, 0.28],
            [-0.45, -0.28],
        ]
    )
)
"""A Husky-sized footprint (0.99 x 0.67 m, corners cut), spin axis behind the middle."""
HUSKY_HEIGHT_M = 0.4
LIMITS = Limits(v_max=0.8, w_max=1.5, a_max=1.0, alpha_max=3.0)
CAMERA = Camera(640, 480, 457.0, 457.0, 319.5, 239.5)
T_CAM_FLOOR = look_at([-3.0, -2.0, 2.6], [2.0, 0.0, 0.0])


@dataclass(frozen=True)
class Scene:
    """One benchmark situation: a floor, the robot's state and its goal."""

    name: str
    floor: DrivableFloor
    pose: Pose2D
    velocity: tuple[float, float]
    goal: Goal


def scenes(resolution: float = 0.01) -> list[Scene]:
    """The fixed benchmark scenes."""
    room = box(-1.0, -3.0, 7.0, 3.0)
    pillars = room.difference(
        shapely.union_all([box(2.0, 0.45, 2.4, 0.85), box(4.0, -1.5, 4.5, -1.0)])
    )
    corridor = shapely.union_all(
        [box(-2.0, -1.5, 0.0, 1.5), box(-0.01, -0.4, 6.01, 0.4), box(6.0, -1.5, 8.0, 1.5)]
    )
    open_floor = DrivableFloor.from_polygons([room], resolution)
    return [
        Scene("open", open_floor, Pose2D(2.0, 0.0, 0.3), (0.5, 0.2), Goal.pose(6.0, 2.0)),
        Scene("wall", open_floor, Pose2D(5.8, 0.5, 0.0), (0.4, 0.0), Goal.pose(9.0, 0.5)),
        Scene(
            "clutter",
            DrivableFloor.from_polygons([pillars], resolution),
            Pose2D(1.3, -0.15, 0.0),
            (0.5, 0.0),
            Goal.pose(6.0, 0.0),
        ),
        Scene(
            "corridor",
            DrivableFloor.from_polygons([corridor], resolution),
            Pose2D(2.0, 0.0, 0.0),
            (0.5, 0.0),
            Goal.pose(7.0, 0.0),
        ),
    ]


def run(
    params: PlannerParams, iterations: int = 200, resolution: float = 0.01, warmup: int = 5
) -> dict[str, Any]:
    """Time `Planner.plan` (all of it) and its trajectory check alone on every scene."""
    planner = Planner(
        HUSKY, params, camera=CAMERA, T_cam_floor=T_CAM_FLOOR, robot_height=HUSKY_HEIGHT_M
    )
    all_scenes = scenes(resolution)
    wall: dict[str, list[float]] = {s.name: [] for s in all_scenes}
    cpu: dict[str, list[float]] = {s.name: [] for s in all_scenes}
    last: dict[str, Any] = {}
    for i in range(warmup + iterations):
        for s in all_scenes:
            t0, c0 = time.perf_counter(), time.thread_time()
            res = planner.plan(s.pose, s.velocity, s.goal, s.floor, LIMITS)
            t1, c1 = time.perf_counter(), time.thread_time()
            if i >= warmup:
                wall[s.name].append(t1 - t0)
                cpu[s.name].append(c1 - c0)
            last[s.name] = res
    per_scene = {
        name: {
            **_stats(wall[name], "ms"),
            **_stats(cpu[name], "cpu_ms"),
            "safe": int(last[name].safe.sum()),
            "lookups": int(last[name].lookups),
            "command": last[name].command,
        }
        for name in wall
    }
    pooled_wall = [t for ts in wall.values() for t in ts]
    pooled_cpu = [t for ts in cpu.values() for t in ts]
    some = next(iter(last.values()))
    return {
        "mode": params.footprint,
        "candidates": int(some.velocities.shape[0]),
        "steps": params.steps,
        "poses_per_candidate": int(some.candidates.shape[1]),
        "resolution_m": resolution,
        "iterations": iterations,
        **_stats(pooled_wall, "ms"),
        **_stats(pooled_cpu, "cpu_ms"),
        "scenes": per_scene,
        "load_avg_1m": round(os.getloadavg()[0], 2),
        "cpu_count": os.cpu_count(),
        "note": "whole plan() call per sample (candidates, check, scoring), all scenes pooled; "
        "wall time is inflated when the CPU is shared, cpu_ms is this thread's CPU time",
    }


def _stats(samples: list[float], unit: str) -> dict[str, float]:
    a = np.asarray(samples) * 1e3
    return {
        f"p50_{unit}": round(float(np.median(a)), 3),
        f"p99_{unit}": round(float(np.percentile(a, 99)), 3),
    }
