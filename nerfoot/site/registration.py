"""`nerfoot site register` on the real path, judged by the simulator's truth: the robot
carried through two cameras' overlap in the simulated room, tracked from the rendered
frames by the gateway daemon (`EdgeDaemon` on the bundle, the world's cameras as `sim`
sources), its poses written by the daemon's own `track_log`, registered from that log
exactly as on a site (`edge_runtime.register.run.from_tracks` on the config file), and the
site file compared with the truth.

The robot follows a path of straight runs between random points of the overlap (the free
floor both cameras see, shrunk by the robot's reach so all of it is in both views), at
`SPEED_M_S`, turning in place at `TURN_RAD_S` between runs; its pose is set before each
render, as `SimSite` sets a driven robot's, so the commands the daemon sends are received
and do nothing. Everything from the rendered frames on (segmenter, pose fit, tracker,
the log, registration) is the gateway's.

With a handover drive, the path is driven again with the daemon reading the registered
site file, and the robot's site pose (`/status`'s `site_pose`: the controlling camera's
track through the site file) is followed against the truth: how far it jumps when control
hands over between the cameras.

The truth is carried through each camera's calibration (`nerfoot.site.frames`): points of
the overlap in each bundle floor frame, as the daemon sees them, and the rigid transform
between the two sets. For a bundle of the simulator's truth it is the world's
`T_world_floor` of each camera exactly.
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry import Point, Polygon

from drivers import Receiver, load_key
from edge_runtime.config import EdgeConfig, load_config
from edge_runtime.daemon import EdgeDaemon
from edge_runtime.daemon_thread import DaemonThread
from edge_runtime.register.run import Registration, from_markers, from_tracks
from edge_runtime.sources.noise import DEFAULT_SIGMA, ReadNoise
from nerfoot.errors import InputError
from nerfoot.formats.bundle import Bundle, load_bundle
from nerfoot.formats.markers import FORMAT as MARKERS_FORMAT
from nerfoot.formats.markers import MarkerLayout
from nerfoot.formats.tomlfile import write_toml
from nerfoot.formats.tracks import TrackRecord, read_track_log
from nerfoot.geometry import Pose2D, apply, invert
from nerfoot.geometry.rigid import kabsch_2d
from nerfoot.net import free_port
from nerfoot.sim.markers import draw_floor_markers
from nerfoot.sim.world import SimWorld, transform_pose
from nerfoot.site.config import SitePlan, site_config
from nerfoot.site.frames import carried, through_the_image, true_calibration
from nerfoot.site.loop import ROBOT

log = logging.getLogger(__name__)

SPEED_M_S = 0.3
"""The robot's speed along a run: a building robot near people, below the limits' 0.5."""
TURN_RAD_S = 1.0
_RUNS = 40
"""Runs a path is planned with (more than any drive uses: it repeats when it ends)."""
_WATCH_S = 0.05
"""How often the handover drive reads the robot's status (twice a frame at 10 fps)."""
_TRUTH_GRID_M = 0.25
MARKERS = 4
"""Markers of a random layout: a few, as an integrator lays them for two cameras."""
MARKER_SIDE_M = 0.3
"""A marker's side: an A3 print's black square, 20 to 30 camera pixels at 3 to 4 m."""
_MARKER_GAP_M = 0.8
_LAYOUT_TRIES = 10_000
_AWAY = Pose2D(1e3, 1e3, 0.0)
"""Where the robot is while the marker pictures are taken (outside every view)."""
"""Spacing of the overlap's points the truth is carried through."""


@dataclass(frozen=True)
class Path2D:
    """Keyframes (times (K,), world poses (K, 3)) the robot moves between linearly."""

    times: npt.NDArray[np.float64]
    poses: npt.NDArray[np.float64]

    def at(self, t: float) -> Pose2D:
        """The pose at `t` seconds from the start (the path repeats)."""
        t = t % float(self.times[-1])
        x, y, yaw = (float(np.interp(t, self.times, self.poses[:, k])) for k in range(3))
        return Pose2D(x, y, math.atan2(math.sin(yaw), math.cos(yaw)))


def overlap_region(world: SimWorld, a: str, b: str, reach_m: float) -> Polygon:
    """The free floor both cameras see (world frame), less `reach_m` at its edges."""
    seen = [Polygon().union(*world.drivable_floor(c, frame="world")) for c in (a, b)]
    region = seen[0].intersection(seen[1]).buffer(-reach_m)
    if region.is_empty:
        raise ValueError(f"cameras {a} and {b} share no floor the robot fits on")
    return max(getattr(region, "geoms", [region]), key=lambda g: g.area)


def random_path(region: Polygon, seed: int) -> Path2D:
    """Straight runs between random points of `region` (each run inside it), turning in
    place between them; the seed decides."""
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = region.bounds

    def point() -> npt.NDArray[np.float64]:
        while True:
            p = rng.uniform((x0, y0), (x1, y1))
            if region.contains(Point(p)):
                return p

    here = point()
    yaw = float(rng.uniform(-math.pi, math.pi))
    times, poses = [0.0], [(here[0], here[1], yaw)]
    while len(times) < 2 * _RUNS:
        there = point()
        run = there - here
        if not region.contains(shapely.LineString([here, there])) or np.hypot(*run) < 0.5:
            continue
        heading = math.atan2(run[1], run[0])
        turn = math.atan2(math.sin(heading - yaw), math.cos(heading - yaw))
        yaw += turn
        times.append(times[-1] + abs(turn) / TURN_RAD_S)
        poses.append((here[0], here[1], yaw))
        times.append(times[-1] + float(np.hypot(*run)) / SPEED_M_S)
        poses.append((there[0], there[1], yaw))
        here = there
    return Path2D(np.asarray(times), np.asarray(poses))


def overlap_grid(region: Polygon) -> npt.NDArray[np.float64]:
    """Points of `region` (N, 2) every `_TRUTH_GRID_M`."""
    x0, y0, x1, y1 = region.bounds
    xs, ys = np.arange(x0, x1, _TRUTH_GRID_M), np.arange(y0, y1, _TRUTH_GRID_M)
    grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    inside: npt.NDArray[np.float64] = grid[shapely.contains_xy(region, grid[:, 0], grid[:, 1])]
    return inside


def true_site_floor(world: SimWorld, bundle: Bundle, camera: str, region: Polygon) -> Pose2D:
    """The bundle's floor frame of `camera` in the world frame, from the truth carried
    through the camera's calibration (module docstring): the rigid fit of the region's
    points as the daemon sees them to where they are."""
    grid = overlap_grid(region)
    on_floor = np.column_stack([grid, np.zeros(len(grid))])
    in_floor = apply(invert(world.T_world_floor(camera)), on_floor)
    in_floor[:, 2] = 0.0  # the poses' headings: none is needed for points
    seen = through_the_image(in_floor, true_calibration(world, camera), bundle.camera(camera))
    return kabsch_2d(seen[:, :2], grid)


def true_transform(
    world: SimWorld, bundle: Bundle, a: str, b: str, region: Polygon
) -> tuple[Pose2D, npt.NDArray[np.float64]]:
    """`T_a_b` between the bundle's floor frames of cameras a and b (`true_site_floor`),
    and the region's points in b's bundle floor frame (N, 2)."""
    T_world_b = true_site_floor(world, bundle, b, region)
    T_a_b = true_site_floor(world, bundle, a, region).inverse().compose(T_world_b)
    return T_a_b, T_world_b.inverse().apply(overlap_grid(region))


def random_layout(region: Polygon, seed: int) -> MarkerLayout:
    """`MARKERS` markers of `MARKER_SIDE_M` at random points of `region` (world frame =
    site frame), whole and with their white border inside it, at least `_MARKER_GAP_M`
    apart, at random headings; the seed decides."""
    rng = np.random.default_rng(seed)
    inner = region.buffer(-MARKER_SIDE_M)
    x0, y0, x1, y1 = inner.bounds
    spots: list[npt.NDArray[np.float64]] = []
    for _ in range(_LAYOUT_TRIES):
        if len(spots) == MARKERS:
            break
        p = rng.uniform((x0, y0), (x1, y1))
        if inner.contains(Point(p)) and all(np.hypot(*(p - q)) >= _MARKER_GAP_M for q in spots):
            spots.append(p)
    if len(spots) < MARKERS:
        raise ValueError(f"the overlap holds no {MARKERS} markers {_MARKER_GAP_M} m apart")
    markers = {
        i: {
            "x": float(p[0]),
            "y": float(p[1]),
            "yaw_deg": float(rng.uniform(-180.0, 180.0)),
            "side_m": MARKER_SIDE_M,
        }
        for i, p in enumerate(spots)
    }
    return MarkerLayout.model_validate({"format": MARKERS_FORMAT, "markers": markers})


def marker_registration(
    world: SimWorld,
    config_path: Path,
    folder: Path,
    region: Polygon,
    *,
    cameras: tuple[str, str],
    seed: int,
) -> dict[str, Any]:
    """Markers of a random layout drawn on the floor of each camera's picture (its true
    geometry, the `sim` source's read noise), registered by `from_markers` through the
    config's bundle, against the truth: each camera's error, and cam a to cam b's."""
    layout = random_layout(region, seed)
    layout_path = folder / "markers.toml"
    markers = {str(i): m.model_dump() for i, m in layout.markers.items()}
    write_toml(layout_path, {"format": MARKERS_FORMAT, "markers": markers})
    world.set_robot_pose(ROBOT, _AWAY)
    noise = ReadNoise(DEFAULT_SIGMA, seed)
    pictures = {}
    for cam in cameras:
        true = true_calibration(world, cam)
        drawn = draw_floor_markers(
            world.render(cam),
            true.camera,
            true.T_cam_floor,
            # the floor frame's origin in the world's (the site frame is the world's)
            transform_pose(world.T_world_floor(cam), Pose2D(0.0, 0.0, 0.0)),
            layout,
            floor_mask=world.drivable_mask(cam),
        )
        pictures[cam] = folder / f"markers-{cam}.png"
        if not cv2.imwrite(str(pictures[cam]), noise.apply(drawn)):
            raise InputError("cannot write the picture", path=pictures[cam])
    registration = from_markers(
        config_path, layout_path, pictures, out=folder / "site-markers.toml"
    )
    registration.write()
    bundle = load_bundle(load_config(config_path).bundle.path, verify_models=False)
    truth = {cam: true_site_floor(world, bundle, cam, region) for cam in cameras}
    out: dict[str, Any] = {"unregistered": registration.unregistered}
    if set(cameras) <= set(registration.registered):
        found = {cam: registration.registered[cam].T_site_floor for cam in cameras}
        for cam in cameras:
            out[cam] = _errors(found[cam], truth[cam])
        a, b = cameras
        relative = found[a].inverse().compose(found[b])
        out["relative"] = _errors(relative, truth[a].inverse().compose(truth[b]))
    return out


def _errors(found: Pose2D, truth: Pose2D) -> dict[str, float]:
    """How far a found transform is from the truth: its origin (m) and heading (deg)."""
    turn = math.atan2(math.sin(found.yaw - truth.yaw), math.cos(found.yaw - truth.yaw))
    return {
        "error_m": math.hypot(found.x - truth.x, found.y - truth.y),
        "error_deg": abs(math.degrees(turn)),
    }


def _pose_errors(
    world: SimWorld,
    bundle_root: Path,
    records: list[TrackRecord],
    path: Path2D,
    wall_start: float,
) -> dict[str, dict[str, float]]:
    """Each camera's logged positions against the truth at their capture times (in the
    camera's bundle floor frame, carried through its calibration)."""
    bundle = load_bundle(bundle_root, verify_models=False)
    out = {}
    for cam in sorted({r.camera for r in records}):
        mine = [r for r in records if r.camera == cam]
        true_world = [path.at(r.t - wall_start) for r in mine]
        in_floor = [transform_pose(invert(world.T_world_floor(cam)), p) for p in true_world]
        truth = through_the_image(
            np.array([[p.x, p.y, p.yaw] for p in in_floor]),
            true_calibration(world, cam),
            bundle.camera(cam),
        )
        error = np.array([[r.x, r.y] for r in mine]) - truth[:, :2]
        out[cam] = {
            "rms_m": float(np.sqrt(np.mean(np.sum(error**2, axis=1)))),
            "bias_m": float(np.hypot(*error.mean(axis=0))),
        }
    return out


@dataclass(frozen=True)
class DriveResult:
    """One registration drive: what registration wrote and how far it is from the truth."""

    registration: Registration
    truth: Pose2D
    """`T_a_b`, the b floor frame in a's (a the reference: the site frame)"""
    error_m: float
    """distance of the registered b origin from the true one"""
    error_deg: float
    """heading error of the registered b frame"""
    overlap_error_m: float
    """RMS over the overlap's points of how far the registration misplaces them"""
    pose_errors: dict[str, dict[str, float]]
    """camera -> the logged positions against the truth at their capture times: `rms_m`,
    and `bias_m`, the length of their mean error (what no fit can average away)"""
    records: int
    seconds: float
    markers: dict[str, Any]
    """the same cameras registered from floor markers (`marker_registration`)"""
    handover: HandoverResult | None = None
    """the second drive's, on the registered site (None: not driven)"""

    def to_json(self) -> dict[str, Any]:
        """Plain JSON: the errors, the truth and the registration's report."""
        return {
            "error_m": self.error_m,
            "error_deg": self.error_deg,
            "overlap_error_m": self.overlap_error_m,
            "truth": {
                "x": self.truth.x,
                "y": self.truth.y,
                "yaw_deg": math.degrees(self.truth.yaw),
            },
            "pose_errors": self.pose_errors,
            "records": self.records,
            "seconds": self.seconds,
            "markers": self.markers,
            "handover": None if self.handover is None else self.handover.to_json(),
            "registration": self.registration.report(),
        }


def _drive(
    world: SimWorld,
    config: EdgeConfig,
    path: Path2D,
    seconds: float,
    watch: Callable[[EdgeDaemon, float], None] | None = None,
) -> float:
    """Run the daemon on `config` for `seconds` with the robot on `path` (its receiver
    listening where the config's link connects); `watch(daemon, start)` is called every
    `_WATCH_S`, `start` the monotonic time the path began at. Returns the wall-clock time
    of the path's start."""
    start = time.monotonic()
    wall_start = time.time() - (time.monotonic() - start)

    def poses() -> dict[str, Pose2D]:
        return {ROBOT: path.at(time.monotonic() - start)}

    world.set_robot_pose(ROBOT, poses()[ROBOT])
    robot_config = config.robots[ROBOT]
    listen = robot_config.options["connect"]
    with (
        Receiver(
            "zenoh",
            ROBOT,
            load_key(robot_config.key_file),
            options={"listen": list(listen)},
            timeout_s=robot_config.watchdog_ms / 1e3,
        ),
        DaemonThread(EdgeDaemon(config, context={"sim_world": world, "poses": poses})) as run,
    ):
        while time.monotonic() - start < seconds:
            if watch is not None:
                watch(run.daemon, start)
            time.sleep(_WATCH_S)
    return wall_start


@dataclass(frozen=True)
class HandoverResult:
    """A drive with the registered site: the robot's site pose against the truth."""

    handovers: int
    jumps_m: tuple[float, ...]
    """at each handover, how far the site pose's error moved from the sample before it
    (`_WATCH_S` earlier, under the other camera) to the one after"""
    site_rms_m: float
    """RMS of the site pose's error over the drive (the tracker's lag included)"""

    def to_json(self) -> dict[str, Any]:
        """Plain JSON."""
        jumps = list(self.jumps_m)
        return {
            "handovers": self.handovers,
            "max_jump_m": max(jumps, default=0.0),
            "jumps_m": jumps,
            "site_rms_m": self.site_rms_m,
        }


def _handover_drive(
    world: SimWorld, config_path: Path, path: Path2D, reference: str, seconds: float
) -> HandoverResult:
    """Drive the path again with the daemon reading the registered site file, and follow
    the robot's site pose (the controlling camera's track through the site file) against
    the truth at the track's time, carried into the reference's bundle frame."""
    config = load_config(config_path)
    bundle = load_bundle(config.bundle.path, verify_models=False)
    true, calibrated = true_calibration(world, reference), bundle.camera(reference)
    to_reference = invert(world.T_world_floor(reference))
    samples: list[tuple[str, float, float]] = []
    """(controlling camera, error x, error y) every `_WATCH_S`"""

    def watch(daemon: EdgeDaemon, start: float) -> None:
        status = daemon.robot_status(ROBOT, time.monotonic())
        cam, there = status["camera"], status["site_pose"]
        track = daemon.pipelines[cam].trackers[ROBOT].track if cam in daemon.pipelines else None
        if there is None or track is None:
            return
        at = path.at(track.t - start)
        truth = carried(transform_pose(to_reference, at), true, calibrated)
        samples.append((cam, there["x"] - truth.x, there["y"] - truth.y))

    _drive(world, config, path, seconds, watch)
    jumps = tuple(
        float(math.hypot(x1 - x0, y1 - y0))
        for (c0, x0, y0), (c1, x1, y1) in itertools.pairwise(samples)
        if c0 != c1
    )
    errors = np.array([(x, y) for _, x, y in samples]).reshape(-1, 2)
    rms = float(np.sqrt(np.mean(np.sum(errors**2, axis=1)))) if len(errors) else math.nan
    return HandoverResult(len(jumps), jumps, rms)


def registration_drive(
    bundle_root: Path,
    robot: str,
    folder: Path,
    *,
    cameras: tuple[str, str] = ("cam1", "cam2"),
    seed: int = 0,
    seconds: float = 40.0,
    world_path: Path | None = None,
    handover_s: float = 0.0,
) -> DriveResult:
    """Drive the robot through the overlap of `cameras` for `seconds`, with the daemon
    logging its tracks in `folder`, then register from that log (module docstring); with
    `handover_s`, drive the path again that long with the daemon on the registered site
    and follow the robot's site pose across handovers."""
    a, b = cameras
    bundle = load_bundle(bundle_root)
    if folder.exists() and any(folder.iterdir()):
        raise InputError("is not empty: give a new folder for the drive's files", path=folder)
    folder.mkdir(parents=True, exist_ok=True)
    with SimWorld.load(world_path, robots={ROBOT: robot}, seed=seed) as world:
        reach = float(np.max(np.hypot(*world.robot_footprint(ROBOT).points.T)))
        region = overlap_region(world, a, b, reach)
        path = random_path(region, seed)
        track_log = folder / "tracks.jsonl"
        links = {ROBOT: {"connect": [f"tcp/127.0.0.1:{free_port()}"], "listen": []}}
        raw = site_config(
            world,
            bundle,
            SitePlan({ROBOT: cameras}),
            folder,
            links,
            extra={"track_log": str(track_log)},
        )
        config_path = folder / "gateway.toml"
        write_toml(config_path, raw)
        wall_start = _drive(world, EdgeConfig.model_validate(raw), path, seconds)
        truth, points = true_transform(world, bundle, a, b, region)
        errors = _pose_errors(world, bundle_root, read_track_log(track_log), path, wall_start)
        registration = from_tracks(config_path, [track_log], reference=a)
        registration.write()
        markers = marker_registration(
            world, config_path, folder, region, cameras=cameras, seed=seed
        )
        handover = None
        if handover_s > 0 and b in registration.registered:
            handover = _handover_drive(world, config_path, path, a, handover_s)
    records = int(registration.details["records"])
    if b not in registration.registered:
        nan = float("nan")
        return DriveResult(registration, truth, nan, nan, nan, errors, records, seconds, markers)
    found = registration.registered[b].T_site_floor
    error = _errors(found, truth)
    miss = np.linalg.norm(found.apply(points) - truth.apply(points), axis=1)
    return DriveResult(
        registration,
        truth,
        error_m=error["error_m"],
        error_deg=error["error_deg"],
        overlap_error_m=float(np.sqrt(np.mean(miss**2))),
        pose_errors=errors,
        records=records,
        seconds=seconds,
        markers=markers,
        handover=handover,
    )
