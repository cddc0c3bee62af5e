"""`nerfoot experiment reach`, static half: the floor each controller's safety check admits
(the paper's Fig. 1 as a number), judged by the true robot's collision shapes.

Over a grid of floor poses in one camera's view (cell centres every `cell_m`, `headings`
headings each, the camera's floor frame), each controller's check is the gateway
planner's own, on the camera's `DrivableFloor` built by `edge_runtime.robot_planners.build_floor`
from the world's drivable mask drawn over the camera image (as a site's config gives it):
- `footprint`: the bundle's footprint polygon inside the drivable region (exact, shapely)
  and its boundary samples clear of forbidden floor by the planner's margin (the stop
  candidate of a robot at rest: `SweepChecker` on the pose repeated);
- `box`: the paper's baseline, the bundle footprint's prism (bundle height) boxed in the
  bundle's camera image inside the drivable image mask (`BoxChecker`);
- `oracle`: the robot's true footprint (`nerfoot.sim.contact.collision_footprint`) through
  the footprint rule, on the floor built through the true camera: what a perfect
  footprint and calibration would admit in this room (its `unsafe_admitted` is the
  judge's own check: 0 unless the floor or the contact model is wrong).
A pose's admitted floor is its cell's area over `headings`; `admissible_floor_m2` sums them.
The grid is in the true floor frame (the floor the robot stands on); the bundle's
controllers check each pose as the daemon sees the robot standing there: through the image
into the bundle's floor frame (`through_the_image`). An admitted pose is `unsafe_admitted`
where the true robot (URDF collision shapes, at the grid pose mapped to the world by the
simulator's true floor frame) touches a wall or furniture.
With `loop` settings, the closed-loop half (`nerfoot.site.reach_loop`) drives both
controllers to goals near walls through the full daemon path and fills each controller's
`goals`, `goals_reached`, `collisions` and `min_clearance_m`; without, they are null.
"""

from __future__ import annotations

import html
import logging
import math
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import matplotlib
import numpy as np
import numpy.typing as npt
import shapely
from matplotlib import pyplot as plt
from pydantic import BaseModel, ConfigDict, Field
from shapely.geometry import Polygon

from edge_runtime.config import CameraConfig, FloorConfig, PlannerConfig
from edge_runtime.planner import DrivableFloor
from edge_runtime.planner.boxcheck import BoxChecker
from edge_runtime.planner.sweepcheck import SweepChecker
from edge_runtime.robot_planners import planner_params, seen_floor
from nerfoot import atomic
from nerfoot.errors import InputError
from nerfoot.formats.bundle import Bundle, BundleCamera, load_bundle
from nerfoot.geometry import (
    Footprint,
    Pose2D,
    invert,
    make_transform,
    rot_x,
)
from nerfoot.geometry.types import Mat4
from nerfoot.sim.config import WorldConfig, load_world_config
from nerfoot.sim.contact import RoomContact, collision_footprint, collision_overhang_m
from nerfoot.sim.robots import robot_model
from nerfoot.sim.world import SimWorld
from nerfoot.site.frames import through_the_image, true_calibration
from nerfoot.site.grid import PoseGrid, pose_grid
from nerfoot.site.loop import RouteResult
from nerfoot.site.reach_loop import ClosedLoopResult, LoopSettings, run_closed_loop

log = logging.getLogger(__name__)
matplotlib.use("Agg")

F64 = npt.NDArray[np.float64]
CONTROLLERS = ("footprint", "box")
"""The two controllers compared, in the order they are reported."""
_CHUNK = 8192  # poses per check call: bounds the checks' working arrays to tens of MB
CLOSED_LOOP_KEYS = ("goals", "goals_reached", "collisions", "min_clearance_m")
"""SPEC's closed-loop keys of each controller: null unless the closed-loop half ran."""


class ReachSettings(BaseModel):
    """The static grid of floor poses."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    cell_m: float = Field(default=0.05, gt=0, description="grid spacing of cell centres, metres")
    headings: int = Field(default=16, ge=1, description="headings per cell, evenly spaced")


def floor_mask(world: SimWorld, camera: str, folder: Path) -> Path:
    """The world's drivable mask over the camera image, written as a PNG in `folder` (once
    per camera: every calibration's floor is built from the same image)."""
    path = folder / f"floor-{camera}.png"
    cv2.imwrite(str(path), world.drivable_mask(camera))
    return path


def site_floor(world: SimWorld, camera: str, calib: BundleCamera, mask: Path) -> DrivableFloor:
    """The camera's DrivableFloor as the daemon checks it, from a site config whose
    `floor.mask` is `mask` (the PNG `floor_mask` writes) in the image frame, with room for
    the calibration's pose error (`edge_runtime.robot_planners.seen_floor`)."""
    config = CameraConfig(
        source=f"sim:{camera}",
        kind="sim",
        calibration=calib.name,
        floor=FloorConfig(mask=mask, mask_frame="image"),
        robots=["robot"],
        fps=world.config.camera(camera).fps,
    )
    return seen_floor(config, calib)


def _repeated(poses: F64) -> F64:
    """Poses (N, 3) as a robot at rest's stop candidate: (N, 2, 3), the pose twice."""
    return np.repeat(poses[:, None, :], 2, axis=1)


def footprint_admits(
    footprint: Footprint, floor: DrivableFloor, poses: F64, margin_m: float
) -> npt.NDArray[np.bool_]:
    """The planner's footprint check of a robot at rest at each pose (N, 3)."""
    checker = SweepChecker(footprint, floor.resolution)
    px, py = footprint.points[:, 0], footprint.points[:, 1]
    ok = np.zeros(len(poses), dtype=bool)
    for start in range(0, len(poses), _CHUNK):
        chunk = poses[start : start + _CHUNK]
        still = np.zeros((len(chunk), 1))
        safe = checker.check(floor, _repeated(chunk), still, margin_m).safe
        q = chunk[safe]
        c, s = np.cos(q[:, 2:]), np.sin(q[:, 2:])
        x = px[None] * c - py[None] * s + q[:, :1]
        y = px[None] * s + py[None] * c + q[:, 1:2]
        safe[safe] = shapely.contains(floor.region, shapely.polygons(np.stack([x, y], axis=-1)))
        ok[start : start + len(chunk)] = safe
    return ok


def box_admits(
    footprint: Footprint, height_m: float, calib: BundleCamera, floor: DrivableFloor, poses: F64
) -> npt.NDArray[np.bool_]:
    """The planner's box check (the paper's baseline) of a robot at rest at each pose."""
    checker = BoxChecker(footprint, height_m, calib.camera, calib.T_cam_floor)
    drivable = floor.image_mask(calib.camera, calib.T_cam_floor)
    chunks = [
        checker.check(_repeated(poses[start : start + _CHUNK]), drivable, floor.pose_error_px).safe
        for start in range(0, len(poses), _CHUNK)
    ]
    return np.concatenate(chunks) if chunks else np.zeros(0, dtype=bool)


def _to_world(T_world_floor: Mat4, poses: F64) -> F64:
    x = T_world_floor[0, 0] * poses[:, 0] + T_world_floor[0, 1] * poses[:, 1] + T_world_floor[0, 3]
    y = T_world_floor[1, 0] * poses[:, 0] + T_world_floor[1, 1] * poses[:, 1] + T_world_floor[1, 3]
    yaw = poses[:, 2] + math.atan2(T_world_floor[1, 0], T_world_floor[0, 0])
    return np.column_stack([x, y, yaw])


def camera_pair(
    bundle: Bundle, config: WorldConfig, camera: str | None, calibration: str | None
) -> tuple[str, str]:
    """(world camera, bundle calibration) to run on. By default the world's first camera
    whose name the bundle has; a trained bundle names its camera after its capture folder,
    so a bundle with one camera pairs with `camera` (or the world's first) by itself."""
    if camera is not None:
        config.camera(camera)
    if calibration is not None:
        bundle.camera(calibration)
        return camera or config.cameras[0].name, calibration
    if camera is not None and camera in bundle.cameras:
        return camera, camera
    if camera is None:
        for spec in config.cameras:
            if spec.name in bundle.cameras:
                return spec.name, spec.name
    if len(bundle.cameras) == 1:
        return camera or config.cameras[0].name, next(iter(bundle.cameras))
    raise InputError(
        f"which of its cameras ({', '.join(sorted(bundle.cameras))}) is the world's "
        f"{camera or config.cameras[0].name!r}? give --calibration",
        path=bundle.root,
        field="cameras",
    )


@dataclass(frozen=True)
class ReachResult:
    """The static grid's verdicts: admitted and colliding, per pose."""

    grid: PoseGrid
    admitted: dict[str, npt.NDArray[np.bool_]]
    """per controller (`footprint`, `box`, `oracle`): (N,) admitted."""
    collides: npt.NDArray[np.bool_]
    """(N,) the true robot touches a wall or furniture at the grid pose (checked where
    anything admits)."""
    floor: DrivableFloor
    """The camera's drivable floor the checks ran on (bundle floor frame)."""
    summary: dict[str, Any]
    loop: ClosedLoopResult | None = None
    """The closed-loop drives, where they ran."""


def run_reach(
    bundle_dir: Path,
    robot: str,
    *,
    world_path: Path | None = None,
    seed: int = 0,
    camera: str | None = None,
    calibration: str | None = None,
    settings: ReachSettings | None = None,
    planner: PlannerConfig | None = None,
    loop: LoopSettings | None = None,
    on_static: Callable[[dict[str, Any]], None] | None = None,
    on_live: Callable[[str, str], None] | None = None,
) -> ReachResult:
    """The reach experiment in world camera `camera`, through the bundle's camera
    `calibration` (`camera_pair` picks both by default): each controller's admitted floor
    and unsafe poses, the planner's margin from `planner` (a site config's section), and
    with `loop` the closed-loop drives on the same margin. `on_static(summary)` is called
    once the static half is done, `on_live` as each controller starts driving
    (`run_closed_loop`)."""
    settings = settings or ReachSettings()
    bundle = load_bundle(bundle_dir, precisions=(), verify_models=False)
    config = load_world_config(world_path)
    model = robot_model(robot)
    name, calib_name = camera_pair(bundle, config, camera, calibration)
    calib = bundle.camera(calib_name)
    with SimWorld(config, seed=seed) as world, tempfile.TemporaryDirectory() as tmp:
        mask = floor_mask(world, name, Path(tmp))
        floor = site_floor(world, name, calib, mask)
        # the oracle: the true footprint, seen as well as the bundle sees the robot
        true_calib = replace(true_calibration(world, name), pose_error_px=calib.pose_error_px)
        true_floor = site_floor(world, name, true_calib, mask)
        T_world_floor = world.T_world_floor(name)
        region = world.view_region(name).intersection(Polygon(config.room.corners_m))
    T = invert(T_world_floor)
    m = [T[0, 0], T[0, 1], T[1, 0], T[1, 1], T[0, 3], T[1, 3]]
    grid = pose_grid(
        shapely.affinity.affine_transform(region, m), settings.cell_m, settings.headings
    )
    margin = planner_params(planner or PlannerConfig(), config.camera(name).fps).margin_m
    true_footprint = collision_footprint(model)
    height = bundle.spec.robot.height_m
    judged = _Judged(bundle, calib, floor, true_footprint, true_floor, margin, true_calib)
    admitted = _admissions(judged, grid.poses, through_the_image(grid.poses, true_calib, calib))
    with RoomContact(config, model) as contact:
        collides = _touching(
            contact,
            _to_world(T_world_floor, grid.poses),
            np.logical_or.reduce(list(admitted.values())),
        )
    summary = _summary(grid, admitted, collides)
    summary.update(
        robot=model.name,
        robot_height_m=model.height_m,
        bundle=str(bundle_dir),
        bundle_height_m=height,
        world=config.name,
        camera=name,
        calibration=calib_name,
        seed=seed,
        planner_margin_m=margin,
    )
    log.info(
        "reach %s in %s/%s: gain %.1f %%, oracle %.1f %%",
        model.name,
        config.name,
        name,
        summary["gain_pct"],
        summary["oracle_gain_pct"],
    )
    if on_static is not None:
        on_static(summary)
    closed = None
    if loop is not None:
        closed = _drive(
            judged,
            bundle_dir,
            robot,
            summary,
            world_path=world_path,
            settings=loop,
            on_live=on_live,
        )
    return ReachResult(grid, admitted, collides, floor, summary, closed)


@dataclass(frozen=True)
class _Judged:
    """What the closed loop's starts and goals are checked on: the bundle's camera and
    floor, the true footprint on the truth's floor, the planner's margin."""

    bundle: Bundle
    calib: BundleCamera
    floor: DrivableFloor
    true_footprint: Footprint
    true_floor: DrivableFloor
    margin_m: float
    true_calib: BundleCamera


def _admissions(judged: _Judged, poses: F64, seen: F64) -> dict[str, npt.NDArray[np.bool_]]:
    """Which grid `poses` each controller admits, and the oracle: the bundle's footprint
    and its box at the poses as the bundle sees them (`seen`, through the image), the true
    footprint on the truth's floor at the true ones."""
    bundle, calib, floor, margin = judged.bundle, judged.calib, judged.floor, judged.margin_m
    height = bundle.spec.robot.height_m
    return {
        "footprint": footprint_admits(bundle.footprint, floor, seen, margin),
        "box": box_admits(bundle.footprint, height, calib, floor, seen),
        "oracle": footprint_admits(judged.true_footprint, judged.true_floor, poses, margin),
    }


def _drive(
    judged: _Judged,
    bundle_dir: Path,
    robot: str,
    summary: dict[str, Any],
    *,
    world_path: Path | None,
    settings: LoopSettings,
    on_live: Callable[[str, str], None] | None,
) -> ClosedLoopResult:
    """The closed-loop half in the static half's camera pair and seed (from its `summary`,
    where the drives' figures are added): starts both controllers admit, goals the true
    robot may stand at."""
    margin = judged.margin_m
    closed = run_closed_loop(
        bundle_dir,
        robot,
        camera=summary["camera"],
        calibration=summary["calibration"],
        controllers=CONTROLLERS,
        world_path=world_path,
        seed=summary["seed"],
        margin_m=margin,
        settings=settings,
        on_live=on_live,
        start_ok=lambda pose: _admitted_by_both(
            judged.bundle, judged.calib, judged.floor, pose, margin
        ),
        goal_ok=lambda pose: bool(
            footprint_admits(judged.true_footprint, judged.true_floor, _one(pose), margin)[0]
        ),
        wall_ok=lambda pose: bool(
            footprint_admits(
                judged.bundle.footprint,
                judged.floor,
                through_the_image(_one(pose), judged.true_calib, judged.calib),
                margin,
            )[0]
        ),
    )
    for c in CONTROLLERS:
        drove = closed.summary["controllers"][c]
        summary["controllers"][c].update({k: drove[k] for k in CLOSED_LOOP_KEYS})
    summary["closed_loop"] = closed.summary
    return closed


MEASURED_MARGIN_M = 0.04
"""The planner margin of the measured reach runs and of `make demo`: the smallest at which
the Husky's exact visual footprint (what a perfect trainer learns) admits no pose where its
URDF collision box touches anything in cam1, and so does its trained bundle (0.02 m: 15
of 71 000 poses, 0.03 m: 1). Chosen on the Husky, kept for every other robot and camera
(docs/reach.md). The gateway config's default stays 2 cm."""


def urdf_planner(robot: str) -> PlannerConfig:
    """The gateway's planner section with the margin a site judged by this robot's URDF
    collision shapes needs: the default margin plus how far those shapes reach past the
    robot's visible outline (`collision_overhang_m`), which no camera sees."""
    return PlannerConfig(margin_m=PlannerConfig().margin_m + collision_overhang_m(robot))


def _one(pose: Pose2D) -> F64:
    return np.array([[pose.x, pose.y, pose.yaw]])


def _admitted_by_both(
    bundle: Bundle, calib: BundleCamera, floor: DrivableFloor, pose: Pose2D, margin: float
) -> bool:
    """Whether both controllers admit the bundle's robot at rest at `pose` (floor frame)."""
    q = _one(pose)
    fp = footprint_admits(bundle.footprint, floor, q, margin)
    box = box_admits(bundle.footprint, bundle.spec.robot.height_m, calib, floor, q)
    return bool(fp[0] and box[0])


def _touching(
    contact: RoomContact, world_poses: F64, where: npt.NDArray[np.bool_]
) -> npt.NDArray[np.bool_]:
    """(N,) whether the true robot touches anything at each world pose (checked `where`)."""
    out = np.zeros(len(world_poses), dtype=bool)
    for i in np.nonzero(where)[0]:
        out[i] = contact.touches(Pose2D(*map(float, world_poses[i])))
    return out


def _summary(
    grid: PoseGrid, admitted: dict[str, npt.NDArray[np.bool_]], collides: npt.NDArray[np.bool_]
) -> dict[str, Any]:
    def entry(ok: npt.NDArray[np.bool_]) -> dict[str, Any]:
        return {
            "admissible_floor_m2": float(ok.sum()) * grid.pose_area_m2,
            "admitted_poses": int(ok.sum()),
            "unsafe_admitted": int((ok & collides).sum()),
        }

    controllers = {
        k: {**entry(admitted[k]), **dict.fromkeys(CLOSED_LOOP_KEYS)} for k in CONTROLLERS
    }
    oracle = entry(admitted["oracle"])
    box = controllers["box"]["admissible_floor_m2"]
    return {
        "controllers": controllers,
        "oracle": oracle,
        "gain_pct": _gain(controllers["footprint"]["admissible_floor_m2"], box),
        "oracle_gain_pct": _gain(oracle["admissible_floor_m2"], box),
        "grid": {
            "cell_m": grid.cell_m,
            "headings": grid.headings,
            "cells": len(grid.poses) // grid.headings,
            "poses": len(grid.poses),
            "area_m2": float(len(grid.poses)) * grid.pose_area_m2,
        },
        "closed_loop": None,
    }


def _gain(value: float, box: float) -> float | None:
    return 100.0 * (value - box) / box if box > 0.0 else None


def reach_table(summary: dict[str, Any]) -> str:
    """The Markdown table of a reach summary: admitted floor, unsafe poses, gain over box."""
    rows = [
        "| controller | admissible floor (m²) | admitted poses | unsafe admitted | gain over box |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    box = summary["controllers"]["box"]["admissible_floor_m2"]
    entries = [
        *((k, summary["controllers"][k]) for k in CONTROLLERS),
        ("oracle", summary["oracle"]),
    ]
    for name, c in entries:
        gain = _gain(c["admissible_floor_m2"], box)
        shown = "-" if name == "box" or gain is None else f"{gain:+.1f} %"
        rows.append(
            f"| {name} | {c['admissible_floor_m2']:.2f} | {c['admitted_poses']} "
            f"| {c['unsafe_admitted']} | {shown} |"
        )
    s = summary
    if s.get("closed_loop"):
        rows += [
            "",
            "| controller | goals reached | collisions | min clearance (m) |",
            "| --- | ---: | ---: | ---: |",
        ]
        for name in CONTROLLERS:
            c = s["controllers"][name]
            clear = "-" if c["min_clearance_m"] is None else f"{c['min_clearance_m']:.3f}"
            rows.append(
                f"| {name} | {c['goals_reached']}/{c['goals']} | {c['collisions']} | {clear} |"
            )
        wall = s["closed_loop"]["wall_5cm"]
        if wall is not None:
            rows.append("")
            rows.append(
                "Goal 5 cm from a wall: "
                + ", ".join(f"{n} {wall[n]['outcome']}" for n in CONTROLLERS)
                + "."
            )
    rows.append("")
    rows.append(
        f"Robot {s['robot']} ({s['robot_height_m']:.2f} m tall), world {s['world']}, camera "
        f"{s['camera']}, seed {s['seed']}; {s['grid']['cells']} cells of "
        f"{s['grid']['cell_m'] * 100:.0f} cm x {s['grid']['headings']} headings "
        f"({s['grid']['area_m2']:.2f} m² in view); planner margin {s['planner_margin_m']} m."
    )
    return "\n".join(rows) + "\n"


def write_truth_bundle(
    root: Path,
    robot: str,
    world_path: Path | None = None,
    *,
    visual_footprint: bool = False,
    height_error_pct: float = 0.0,
    tilt_error_deg: float = 0.0,
    pose_error_px: float | None = 0.0,
    crop_size: int | None = None,
) -> Bundle:
    """A bundle of the simulator's truth, for the oracle-equals-footprint case: every camera
    of the world at its true `T_cam_floor`, the robot's true (collision) footprint and
    height, and the colour-threshold test model as its segmenter (no trained field; it finds
    robots painted red with a yellow front, `nerfoot.site.standin`).

    To measure what a bundle's errors cost: `visual_footprint` holds the visual silhouette
    (what a perfect trainer learns) instead; `height_error_pct` scales each camera's height
    over the floor and `tilt_error_deg` turns it about its x axis (a calibration error).
    `pose_error_px` is what the bundle says its cameras see the robot off by: 0 (the static
    judge sees it exactly where it stands) unless given; None leaves it unmeasured.
    `crop_size` gives it the same model as a crop model of that input (`model.roi`)."""
    from edge_runtime.synthetic.model import SIM_ROOM, make_synthetic_bundle  # noqa: PLC0415

    model = robot_model(robot)
    tilt = make_transform(rot_x(math.radians(tilt_error_deg)), (0.0, 0.0, 0.0))
    cameras = {}
    with SimWorld(load_world_config(world_path)) as world:
        for name, (cam, _) in world.cameras.items():
            T_floor_cam = invert(world.T_cam_floor(name))
            T_floor_cam[2, 3] *= 1.0 + height_error_pct / 100.0
            cameras[name] = (cam, tilt @ invert(T_floor_cam))
    footprint = model.footprint if visual_footprint else collision_footprint(model)
    errors = {
        "visual_footprint": visual_footprint,
        "height_error_pct": height_error_pct,
        "tilt_error_deg": tilt_error_deg,
    }
    return make_synthetic_bundle(
        root,
        cameras,
        footprint,
        metrics={"note": "simulator truth (colour-threshold model)", **errors},
        height_m=model.height_m,
        robot_name=model.name,
        threshold=SIM_ROOM,
        pose_error_px=pose_error_px,
        crop_size=crop_size,
    )


def _reach_map(result: ReachResult, controller: str) -> npt.NDArray[np.float64]:
    """Fraction of headings admitted per cell (NaN outside the camera's view)."""
    grid = result.grid
    counts = np.zeros(grid.shape)
    seen = np.zeros(grid.shape)
    rows, cols = grid.cells[:, 0], grid.cells[:, 1]
    np.add.at(counts, (rows, cols), result.admitted[controller])
    np.add.at(seen, (rows, cols), 1.0)
    with np.errstate(invalid="ignore"):
        out: npt.NDArray[np.float64] = np.where(seen > 0, counts / seen, np.nan)
    return out


def _draw_drives(ax: Any, drives: tuple[RouteResult, ...]) -> None:
    """Each drive's true trajectory (white), its goal: a green dot where reached, a red
    cross where not; a robot that touched anything gets a red ring at its goal."""
    for d in drives:
        if d.trajectory:
            xy = np.asarray(d.trajectory)[:, :2]
            ax.plot(xy[:, 0], xy[:, 1], color="white", linewidth=0.9, alpha=0.9)
        g = d.route.goal
        ax.plot(
            g.x, g.y, "o" if d.reached else "x", color="lime" if d.reached else "red", markersize=5
        )
        if d.collisions:
            ax.plot(g.x, g.y, "o", markersize=11, markerfacecolor="none", color="red")


def write_reach_report(result: ReachResult, out: Path) -> dict[str, Path]:
    """`table.md`, `results.json` and `reach.png` (the two reach maps side by side, the
    drivable floor outlined in white, unsafe admitted poses in red) in `out`, each written
    atomically."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "table": out / "table.md",
        "results": out / "results.json",
        "picture": out / "reach.png",
    }
    atomic.write_text(paths["table"], reach_table(result.summary))
    atomic.write_json(paths["results"], result.summary)
    grid = result.grid
    c = grid.cell_m
    extent = (
        grid.origin[0] - c / 2,
        grid.origin[0] + (grid.shape[1] - 0.5) * c,
        grid.origin[1] - c / 2,
        grid.origin[1] + (grid.shape[0] - 0.5) * c,
    )
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.5), sharey=True)
    for ax, name in zip(axes, CONTROLLERS, strict=True):
        image = ax.imshow(
            _reach_map(result, name),
            origin="lower",
            extent=extent,
            cmap="viridis",
            vmin=0.0,
            vmax=1.0,
            interpolation="nearest",
        )
        for poly in result.floor.region.geoms:
            for ring in (poly.exterior, *poly.interiors):
                xy = np.asarray(ring.coords)
                ax.plot(xy[:, 0], xy[:, 1], color="white", linewidth=0.8)
        unsafe = result.admitted[name] & result.collides
        if unsafe.any():
            xy = grid.poses[unsafe, :2]
            ax.plot(xy[:, 0], xy[:, 1], "r.", markersize=3, label="unsafe admitted")
            ax.legend(loc="upper right")
        entry = result.summary["controllers"][name]
        title = f"{name}: {entry['admissible_floor_m2']:.2f} m² admitted"
        if result.loop is not None:
            _draw_drives(ax, result.loop.drives[name])
            title += f", {entry['goals_reached']}/{entry['goals']} goals reached"
        ax.set_title(title)
        ax.set_xlabel(f"x (m), {result.summary['camera']} floor frame")
        ax.set_aspect("equal")
    axes[0].set_ylabel("y (m)")
    fig.colorbar(image, ax=axes, shrink=0.8, label="fraction of headings admitted")
    s = result.summary
    fig.suptitle(
        f"{s['robot']} in {s['world']}: footprint {s['gain_pct']:+.1f} % over box "
        f"(oracle {s['oracle_gain_pct']:+.1f} %)"
    )
    with atomic.atomic_path(paths["picture"], suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return paths


def _html_rows(summary: dict[str, Any]) -> str:
    """The reach summary as an HTML table (controllers and oracle by row)."""
    head = ["", "admissible floor (m²)", "unsafe admitted", "goals reached", "collisions"]
    rows = ["<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"]
    for name in (*CONTROLLERS, "oracle"):
        c = summary["oracle"] if name == "oracle" else summary["controllers"][name]
        goals = "-" if c.get("goals") is None else f"{c['goals_reached']}/{c['goals']}"
        collisions = "-" if c.get("collisions") is None else str(c["collisions"])
        cells = [
            name,
            f"{c['admissible_floor_m2']:.2f}",
            str(c["unsafe_admitted"]),
            goals,
            collisions,
        ]
        rows.append("<tr>" + "".join(f"<td>{html.escape(v)}</td>" for v in cells) + "</tr>")
    return "<table>" + "".join(rows) + "</table>"


def add_to_training_report(result: ReachResult, picture: Path, bundle_dir: Path) -> Path | None:
    """Put the reach table and maps into the bundle's training report (`report/`), one
    section per camera (a re-run replaces it); None where the bundle has no report."""
    from trainer.bundle.report import add_section  # noqa: PLC0415

    report = bundle_dir / "report"
    if not (report / "index.html").is_file():
        return None
    s = result.summary
    name = f"reach-{s['camera']}.png"
    gains = (
        f"<p>Footprint over box: {s['gain_pct']:+.1f} % admissible floor (oracle "
        f"{s['oracle_gain_pct']:+.1f} %); robot {html.escape(s['robot'])}, world "
        f"{html.escape(s['world'])}, planner margin {s['planner_margin_m']} m.</p>"
    )
    body = gains + _html_rows(s) + f"<img src='{name}' alt='reach maps'>"
    title = f"Reach in {s['camera']}: footprint and box controllers (experiment reach)"
    add_section(report, f"reach-{s['camera']}", title, body, {name: picture})
    return report / "index.html"
