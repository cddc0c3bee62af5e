"""The closed loop in one process: the simulated room, one robot, its receiver and the
gateway daemon, and goals driven one after another.

`SiteLoop.running()` loads the world with the robot, a `SimSite` that follows the clock,
the robot's `drivers.Receiver` listening for zenoh on 127.0.0.1 (its setpoints into the
site), and the `EdgeDaemon` on the bundle with the world's cameras as `sim` sources (the
shared world and the site's poses in its context, so every frame shows where the robot
truly is). `drive(route)` carries the robot to the route's start at rest, waits until the
daemon tracks it there, sends the goal the way an operator's goal arrives, and watches
until the daemon reports it reached, the robot makes no progress for `stuck_s`, or
`timeout_s` passes. The judge is the site: collisions and clearance of the robot's URDF
collision shapes at every physics step.
"""

from __future__ import annotations

import logging
import math
import tempfile
import time
from collections.abc import Iterator, Mapping
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from drivers import Receiver, load_key
from edge_runtime.config import EdgeConfig
from edge_runtime.daemon import EdgeDaemon
from edge_runtime.daemon_thread import DaemonThread
from nerfoot.formats.bundle import BundleCamera, load_bundle
from nerfoot.geometry import Pose2D, invert
from nerfoot.net import free_port
from nerfoot.sim.drive import DriveConfig, SimSite, SiteRobot
from nerfoot.sim.world import SimWorld, transform_pose
from nerfoot.site.config import SitePlan, site_config
from nerfoot.site.frames import carried, true_calibration

log = logging.getLogger(__name__)

ROBOT = "robot"
"""The robot's id at the simulated site."""
_POLL_S = 0.05
TRUTH_SLACK_M = 0.03
"""How far beyond the goal's tolerance the true pose may be and count as there: the daemon
steers by its estimate, which is off by a few centimetres."""
TRUTH_SLACK_RAD = 0.05
_FAILED = {"goal_reached": "stopped_short", "stuck": "stuck", "timeout": "timeout"}
"""How a drive ended -> its outcome, where the truth never came to the goal."""
_PROGRESS_M = 0.02
"""Less than this gain in `_remaining` is no progress (perception jitter moves a stopped
robot's estimate by millimetres, not centimetres)."""
_TURN_M = 0.2
_SETTLE_S = 0.6
"""A placed robot must be tracked, still and unsuspected this long before its goal is sent:
longer than the tracker's and the motion check's memory of the carry."""


@dataclass(frozen=True)
class Route:
    """A drive: the start (carried there at rest) and the goal pose, both in `camera`'s
    floor frame; the goal's heading is the one the robot must end with."""

    camera: str
    start: Pose2D
    goal: Pose2D
    tolerance_m: float = 0.05
    """how close the daemon's estimate must come: 5 cm, a twentieth of a Husky (at 3 cm the
    trained Husky bundle's estimate jitters around the goal and 5 of 21 drives stalled)"""
    yaw_tolerance_rad: float = 0.15

    def message(self) -> dict[str, Any]:
        """The goal as an operator sends it on `nerfoot/<robot>/goal`."""
        return {
            "camera": self.camera,
            "waypoints": [[self.goal.x, self.goal.y]],
            "yaw": self.goal.yaw,
            "tolerance_m": self.tolerance_m,
            "yaw_tolerance_rad": self.yaw_tolerance_rad,
        }


@dataclass(frozen=True)
class RouteResult:
    """What happened on one route, judged by the simulator's truth."""

    route: Route
    reached: bool
    """the true pose came to the goal (`outcome` is `reached`)"""
    outcome: str
    """`reached` (the true pose came within the goal's tolerances, plus `TRUTH_SLACK_M` and
    `TRUTH_SLACK_RAD`, at some time of the drive), else why not: `stopped_short` (the
    daemon reported the goal reached, the truth never came there), `stuck` (no progress for
    stuck_s), `timeout`, or `not_tracked` (never acquired at the start)"""
    seconds: float
    collisions: int
    min_clearance_m: float
    final_error_m: float
    """true distance of the robot from the goal at the end"""
    trajectory: tuple[tuple[float, float, float], ...]
    """true poses (camera floor frame) sampled every `_POLL_S`"""

    def to_json(self) -> dict[str, Any]:
        """Plain JSON (the trajectory left out)."""
        g = self.route.goal
        return {
            "camera": self.route.camera,
            "goal": [g.x, g.y, g.yaw],
            "reached": self.reached,
            "outcome": self.outcome,
            "seconds": round(self.seconds, 2),
            "collisions": self.collisions,
            "min_clearance_m": self.min_clearance_m,
            "final_error_m": self.final_error_m,
        }


class SiteLoop:
    """One robot at the simulated site, driven by the gateway on `bundle`."""

    def __init__(
        self,
        bundle: Path,
        robot: str,
        *,
        cameras: tuple[str, ...],
        controller: str = "footprint",
        world: Path | None = None,
        seed: int = 0,
        drive: DriveConfig | None = None,
        margin_m: float | None = None,
        http_port: int | None = None,
        calibrations: Mapping[str, str] | None = None,
        crops: bool = False,
    ) -> None:
        """`robot`: 'husky' or a URDF path; `cameras`: the world cameras the daemon reads
        (each calibrated in the bundle under the same name, or the one `calibrations`
        gives); `crops`: the daemon segments tracked robots with the crop model."""
        self.bundle = load_bundle(bundle)
        self.robot = robot
        self.plan = SitePlan(
            {ROBOT: cameras},
            controller=controller,
            margin_m=margin_m,
            calibrations=dict(calibrations or {}),
            crops=crops,
        )
        self.world_path = world
        self.seed = seed
        self.drive_config = drive
        self.http_port = http_port
        self._world: SimWorld | None = None
        self._site: SimSite | None = None
        self._frames: dict[str, tuple[BundleCamera, BundleCamera]] = {}
        """camera -> (the simulator's calibration, the bundle's): the two floor frames"""
        self._thread: DaemonThread | None = None

    @property
    def daemon(self) -> EdgeDaemon:
        """The running daemon."""
        assert self._thread is not None, "use inside running()"
        return self._thread.daemon

    @property
    def live_url(self) -> str | None:
        """The daemon's live view while running with an HTTP port, else None."""
        if self.http_port is None or self._thread is None:
            return None
        return f"http://127.0.0.1:{self.http_port}/"

    @property
    def world(self) -> SimWorld:
        """The running world."""
        assert self._world is not None, "use inside running()"
        return self._world

    @property
    def site(self) -> SimSite:
        """The running site (the judge)."""
        assert self._site is not None, "use inside running()"
        return self._site

    def to_world(self, camera: str, pose: Pose2D) -> Pose2D:
        """A floor pose of `camera` in the world frame."""
        return transform_pose(self.world.T_world_floor(camera), pose)

    def to_floor(self, camera: str, pose: Pose2D) -> Pose2D:
        """A world pose in `camera`'s floor frame."""
        return transform_pose(invert(self.world.T_world_floor(camera)), pose)

    def as_seen(self, camera: str, pose: Pose2D) -> Pose2D:
        """A pose of `camera`'s (simulator's) floor frame in the daemon's, the bundle's
        calibration of that camera (`nerfoot.site.frames`): where the daemon sees a robot
        standing there, and where it must be sent to send the robot there."""
        true, calibrated = self._frames[camera]
        return carried(pose, true, calibrated)

    @contextmanager
    def running(self, start: Pose2D) -> Iterator[SiteLoop]:
        """Everything up and the robot at `start` (floor frame of the first camera); all
        of it stopped and released on exit."""
        with tempfile.TemporaryDirectory(prefix="nerfoot-site-") as tmp, ExitStack() as stack:
            world = SimWorld.load(self.world_path, robots={ROBOT: self.robot}, seed=self.seed)
            stack.callback(world.close)
            self._world = world
            self._frames = {
                cam: (
                    true_calibration(world, cam),
                    self.bundle.camera(self.plan.calibrations.get(cam, cam)),
                )
                for cam in self.plan.robots[ROBOT]
            }
            camera = self.plan.robots[ROBOT][0]
            port = free_port()
            links = {ROBOT: {"connect": [f"tcp/127.0.0.1:{port}"], "listen": []}}
            raw = site_config(
                world, self.bundle, self.plan, Path(tmp), links, http_port=self.http_port or 0
            )
            config = EdgeConfig.model_validate(raw)
            robot_config = config.robots[ROBOT]
            drive = self.drive_config or DriveConfig.of(robot_config.limits)
            begin = self.to_world(camera, start)
            world.set_robot_pose(ROBOT, begin)
            site = SimSite(
                world.config,
                {ROBOT: SiteRobot(world.robot_model(ROBOT), drive, begin)},
                start_s=time.monotonic(),
            )
            stack.enter_context(site)
            self._site = site
            stack.enter_context(site.following_the_clock())
            stack.enter_context(
                Receiver(
                    "zenoh",
                    ROBOT,
                    load_key(robot_config.key_file),
                    options={"listen": [f"tcp/127.0.0.1:{port}"]},
                    timeout_s=robot_config.watchdog_ms / 1e3,
                    output=site.output(ROBOT),
                )
            )
            daemon = EdgeDaemon(config, context={"sim_world": world, "poses": site.poses})
            self._thread = thread = DaemonThread(daemon, http=self.http_port is not None)
            stack.callback(thread.stop)
            thread.start(timeout=60.0)
            if daemon.bundle_error:
                raise RuntimeError(f"the daemon refused the bundle: {daemon.bundle_error}")
            try:
                yield self
            finally:
                self._thread = None
                self._site = None
                self._world = None

    def status(self) -> dict[str, Any]:
        """The daemon's view of the robot (its /status entry)."""
        status: dict[str, Any] = self.daemon.robot_status(ROBOT, time.monotonic())
        return status

    def true_pose(self, camera: str) -> Pose2D:
        """Where the robot truly is, in `camera`'s floor frame."""
        return self.to_floor(camera, self.site.poses()[ROBOT])

    def _settled(self, camera: str, timeout_s: float) -> bool:
        """Wait until the daemon tracks the robot near its true pose, with no goal and no
        motion suspicion, for `_SETTLE_S` in a row."""
        end = time.monotonic() + timeout_s
        since: float | None = None
        while time.monotonic() < end:
            s, now = self.status(), time.monotonic()
            seen = self.as_seen(camera, self.true_pose(camera))
            ok = (
                s["tracked"]
                and s["camera"] == camera
                and s["pose"] is not None
                and math.hypot(s["pose"]["x"] - seen.x, s["pose"]["y"] - seen.y) < 0.15
                and not s["motion_mismatch"]
                and s["stopped"] == "no_goal"
            )
            since = (since or now) if ok else None
            if since is not None and now - since >= _SETTLE_S:
                return True
            time.sleep(_POLL_S)
        return False

    def drive(self, route: Route, timeout_s: float = 60.0, stuck_s: float = 10.0) -> RouteResult:
        """Carry the robot to the route's start, send its goal, and judge the drive."""
        thread, site = self._thread, self.site
        assert thread is not None
        daemon = self.daemon
        assert daemon.planning is not None
        planning = daemon.planning
        thread.call(planning.clear_goals, ROBOT)
        site.place(ROBOT, self.to_world(route.camera, route.start))
        before = len(site.report(ROBOT).collisions)
        if not self._settled(route.camera, timeout_s=10.0):
            return self._result(route, "not_tracked", 0.0, before, ())
        goal = replace(route, goal=self.as_seen(route.camera, route.goal))  # the daemon's frame
        thread.call(daemon._on_goal, ROBOT, goal.message())
        t0 = time.monotonic()
        trajectory: list[tuple[float, float, float]] = []
        best, best_t, ended, arrived = math.inf, t0, "timeout", False
        while (now := time.monotonic()) - t0 < timeout_s:
            truth = self.true_pose(route.camera)
            trajectory.append((truth.x, truth.y, truth.yaw))
            arrived = arrived or self._within(route, truth)
            error = _remaining(route, truth)
            if error < best - _PROGRESS_M:
                best, best_t = error, now
            s = self.status()
            if s["stopped"] == "goal_reached" and s["goal"] is not None:
                ended = "goal_reached"
                break
            if now - best_t > stuck_s:
                ended = "stuck"
                break
            time.sleep(_POLL_S)
        thread.call(planning.clear_goals, ROBOT)
        outcome = "reached" if arrived else _FAILED[ended]
        return self._result(route, outcome, time.monotonic() - t0, before, tuple(trajectory))

    @staticmethod
    def _within(route: Route, truth: Pose2D) -> bool:
        """The true pose within the goal's tolerances (plus what perception may be off by:
        the goal is judged by the daemon's estimate, the truth checks it)."""
        distance = math.hypot(truth.x - route.goal.x, truth.y - route.goal.y)
        turn = abs(_wrap(truth.yaw - route.goal.yaw))
        return (
            distance <= route.tolerance_m + TRUTH_SLACK_M
            and turn <= route.yaw_tolerance_rad + TRUTH_SLACK_RAD
        )

    def _result(
        self,
        route: Route,
        outcome: str,
        seconds: float,
        collisions_before: int,
        trajectory: tuple[tuple[float, float, float], ...],
    ) -> RouteResult:
        report = self.site.report(ROBOT)
        truth = self.true_pose(route.camera)
        return RouteResult(
            route=route,
            reached=outcome == "reached",
            outcome=outcome,
            seconds=seconds,
            collisions=len(report.collisions) - collisions_before,
            min_clearance_m=report.min_clearance_m,
            final_error_m=math.hypot(truth.x - route.goal.x, truth.y - route.goal.y),
            trajectory=trajectory,
        )


def _remaining(route: Route, truth: Pose2D) -> float:
    """How far the robot still is from the goal, metres: the distance, plus the heading
    error at `_TURN_M` a radian once within reach (so turning in place there is progress)."""
    distance = math.hypot(truth.x - route.goal.x, truth.y - route.goal.y)
    turn = abs(_wrap(truth.yaw - route.goal.yaw)) if distance < 2 * route.tolerance_m else math.pi
    return distance + _TURN_M * turn


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi
