"""The simulated room as a site: robots moved by their receivers' setpoints through a
differential-drive model, judged at every physics step by their true geometry.

`DriveModel` is one robot's drive: a setpoint (v, w) takes effect `latency_s` after its time,
at the first physics step at or after that; the wheels then ramp towards it at the
acceleration limits, the velocity held within the velocity limits. Each physics step moves
the robot along an exact arc (`nerfoot.geometry.motion.integrate`, the planner's too) at
the step's mean velocities. The rate-limited ramp's mean is exact, so a straight ramp or a turn in
place lands where the analytic ramp does; v and w ramping together is second order in dt.

`SimSite` steps every robot of a room on one fixed grid of simulated time (`step_to(t)`):
each step's new pose is checked with `RoomContact` (the robot's URDF collision shapes
against walls and furniture). A pose in contact is a `collision`, counted once per contact
episode (an episode ends once the robot is clear by more than one step's motion:
`contact_release_m`). The robot is then **held** at its last clear pose with its wheels
stopped (they slip against the obstacle), so it never passes through. `min_clearance_m` is
the smallest clearance of every checked pose (<= `TOUCH_M` once in contact). Robots are not
checked against each other.

Time is simulated: the results depend on the setpoints' times and the `step_to` targets
only, never on when the calls happen; the caller decides how simulated time follows the
wall clock. A live `drivers.Receiver` stamps setpoints with its `time.monotonic()`: start
the site at `time.monotonic()` and call `step_to(time.monotonic())`, or run the block in
`with site.following_the_clock():`, which does that in a thread. A setpoint that
arrives after its effective time was simulated acts at the next step (`late_setpoints`).

Thread-safe for receivers' worker threads calling `apply` (through `SimSite.output`) while
another thread calls `step_to` and a render thread reads `poses()` (the `poses` callable a
`SimSource` takes from the daemon context, which moves the robots of its `SimWorld` in the
render thread, where pybullet is used).
"""

from __future__ import annotations

import bisect
import logging
import math
import threading
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from drivers import ActuatorOutput, Setpoint
from drivers.closing import Closing
from nerfoot.errors import InputError
from nerfoot.geometry import Pose2D
from nerfoot.geometry.motion import VelocityLimits, integrate
from nerfoot.sim.config import WorldConfig
from nerfoot.sim.contact import TOUCH_M, RoomContact
from nerfoot.sim.robots import RobotModel
from nerfoot.sim.world import SimWorld

log = logging.getLogger(__name__)

CLEARANCE_RANGE_M = 1.0
"""How far the clearance query looks: a robot farther than this from everything reports
`min_clearance_m = inf` (the near-wall work this judges is well inside it)."""


class DriveConfig(BaseModel):
    """A differential-drive robot's limits and command latency (what the motors can do)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    v_max: float = Field(default=1.0, gt=0, description="linear speed limit, m/s (both ways)")
    w_max: float = Field(default=1.5, gt=0, description="angular speed limit, rad/s")
    a_max: float = Field(default=1.0, gt=0, description="linear acceleration limit, m/s^2")
    alpha_max: float = Field(default=3.0, gt=0, description="angular acceleration limit, rad/s^2")
    latency_s: float = Field(
        default=0.05, ge=0, le=1.0, description="delay from a setpoint to the wheels, s"
    )
    physics_hz: float = Field(
        default=240.0, ge=10.0, le=10_000.0, description="fixed physics steps per second"
    )

    @classmethod
    def of(cls, limits: VelocityLimits, latency_s: float = 0.05) -> DriveConfig:
        """A drive with the limits of a gateway config's `LimitsConfig` (or any such)."""
        return cls(
            v_max=limits.v_max,
            w_max=limits.w_max,
            a_max=limits.a_max,
            alpha_max=limits.alpha_max,
            latency_s=latency_s,
        )

    @property
    def dt(self) -> float:
        """The physics step, seconds."""
        return 1.0 / self.physics_hz

    def braking_distance(self, v: float) -> float:
        """Distance (m) the robot rolls after a stop setpoint at speed `v`: the latency at
        speed, then the ramp down at `a_max`."""
        return abs(v) * self.latency_s + v * v / (2.0 * self.a_max)


def ramp(x0: float, target: float, rate: float, dt: float) -> tuple[float, float]:
    """A velocity rate-limited towards `target` over `dt`: (its value at the end, its exact
    mean over the step, which may reach the target part-way)."""
    delta = target - x0
    if abs(delta) <= rate * dt:
        reach = abs(delta) / rate
        return target, (0.5 * (x0 + target) * reach + target * (dt - reach)) / dt
    x1 = x0 + math.copysign(rate * dt, delta)
    return x1, 0.5 * (x0 + x1)


def contact_release_m(config: DriveConfig) -> float:
    """Clearance (m) that ends a contact episode: a held robot is at most one step's motion
    (`v_max * dt`) beyond `TOUCH_M`, and creeps back at the wall while pushed, so an episode
    ends only once the robot is clear by twice that (it moved away), never by the creep."""
    return TOUCH_M + 2.0 * config.v_max * config.dt


class DriveModel:
    """One robot's differential drive: pose (world frame), wheel velocities, and the
    setpoints still on their way to the wheels. Not thread-safe (`SimSite` locks it)."""

    def __init__(self, config: DriveConfig, pose: Pose2D) -> None:
        self.config = config
        self.pose = pose
        self.v = 0.0
        self.w = 0.0
        self.target = (0.0, 0.0)
        self._pending: list[tuple[float, int, float, float]] = []  # (t_effective, n, v, w)
        self._received = 0

    def command(self, t: float, v: float, w: float) -> None:
        """A setpoint given at time `t`: it reaches the wheels at `t + latency_s`, clamped to
        the velocity limits."""
        c = self.config
        v = float(np.clip(v, -c.v_max, c.v_max))
        w = float(np.clip(w, -c.w_max, c.w_max))
        self._received += 1  # equal times keep their order
        bisect.insort(self._pending, (t + c.latency_s, self._received, v, w))

    def propose(self, t: float) -> tuple[Pose2D, float, float]:
        """The pose and velocities one physics step after `t`, with the setpoints effective
        by `t` in force (taken: the step is committed by `commit` or `stall`)."""
        while self._pending and self._pending[0][0] <= t:
            _, _, v, w = self._pending.pop(0)
            self.target = (v, w)
        c, dt = self.config, self.config.dt
        v1, v_mean = ramp(self.v, self.target[0], c.a_max, dt)
        w1, w_mean = ramp(self.w, self.target[1], c.alpha_max, dt)
        one = np.ones((1, 1))
        x, y, yaw = integrate(self.pose, v_mean * one, w_mean * one, dt * one)[0, -1]
        return Pose2D(float(x), float(y), float(yaw)), v1, w1

    def commit(self, pose: Pose2D, v: float, w: float) -> None:
        """Take the proposed step."""
        self.pose, self.v, self.w = pose, v, w

    def stall(self) -> None:
        """Refuse the proposed step: the robot stays where it was, its wheels stopped."""
        self.v = self.w = 0.0


@dataclass(frozen=True)
class Collision:
    """The first pose of a contact episode: when (simulated s), where (world frame), and its
    clearance (m, <= `TOUCH_M`)."""

    t: float
    pose: Pose2D
    clearance_m: float


@dataclass(frozen=True)
class DriveReport:
    """What one robot did so far: where it is, its velocities, its contacts and clearance."""

    pose: Pose2D
    v: float
    w: float
    collisions: tuple[Collision, ...]
    min_clearance_m: float
    in_contact: bool
    setpoints: int
    late_setpoints: int
    """Setpoints whose effective time had already been simulated when they arrived (they
    took effect at the next physics step): the caller stepped more than `latency_s` ahead."""


@dataclass
class _Robot:
    drive: DriveModel
    contact: RoomContact
    collisions: list[Collision] = field(default_factory=list)
    min_clearance_m: float = math.inf
    in_contact: bool = False
    release_m: float = 0.0
    setpoints: int = 0
    late_setpoints: int = 0


@dataclass(frozen=True)
class SiteRobot:
    """A robot to put on the site: its model (`husky` or a URDF path), drive, start pose."""

    robot: str | RobotModel
    drive: DriveConfig
    start: Pose2D


class SimSite(Closing):
    """Robots in one room, moved by setpoints and judged by their true geometry (a context
    manager). `start_s` is the simulated time the site starts at (setpoint times are on the
    same clock). InputError for a robot that starts in contact."""

    def __init__(
        self, config: WorldConfig, robots: Mapping[str, SiteRobot], start_s: float = 0.0
    ) -> None:
        self._robots: dict[str, _Robot] = {}
        self._lock = threading.Lock()  # pending setpoints, poses and reports
        self._stepping = threading.Lock()  # one step_to at a time
        self._start_s = start_s
        self._steps = 0
        try:
            for name, spec in robots.items():
                contact = RoomContact(config, spec.robot)
                drive = DriveModel(spec.drive, spec.start)
                release_m = contact_release_m(spec.drive)
                self._robots[name] = _Robot(drive, contact, release_m=release_m)
                clearance = contact.clearance(spec.start, CLEARANCE_RANGE_M)
                if clearance <= TOUCH_M:
                    raise InputError(
                        f"robot {name!r} starts in contact with the room at {spec.start}",
                        field="start",
                    )
                self._robots[name].min_clearance_m = clearance
        except BaseException:
            self.close()
            raise
        steps = {r.drive.config.dt for r in self._robots.values()}
        if len(steps) > 1:
            self.close()
            raise InputError("every robot of a site steps at the same physics_hz", field="drive")
        self._dt = steps.pop() if steps else 1.0 / DriveConfig().physics_hz
        self._poses = {name: r.drive.pose for name, r in self._robots.items()}

    @classmethod
    def for_world(cls, world: SimWorld, drive: DriveConfig, start_s: float = 0.0) -> SimSite:
        """A site of `world`'s room with each of its robots (its model, where it stands now),
        all on `drive`: the robots `SimSource` renders are the ones this site moves."""
        robots = {
            name: SiteRobot(world.robot_model(name), drive, world.robot_pose(name))
            for name in world.robot_names
        }
        return cls(world.config, robots, start_s)

    @property
    def dt(self) -> float:
        """The physics step, seconds."""
        return self._dt

    @property
    def t(self) -> float:
        """Simulated time reached (seconds, the setpoints' clock)."""
        return self._start_s + self._steps * self.dt

    def command(self, name: str, t: float, v: float, w: float) -> None:
        """Robot `name` is given setpoint (v, w) at time `t` (any thread; returns at once).
        ValueError for a value that is not finite (a receiver never sends one: it rejects
        them), so a broken caller fails where it calls, not in the physics."""
        if not all(map(math.isfinite, (t, v, w))):
            raise ValueError(f"{name}: setpoint must be finite, got t={t} v={v} w={w}")
        robot = self._robot(name)
        with self._lock:
            robot.setpoints += 1
            if t + robot.drive.config.latency_s < self.t:
                robot.late_setpoints += 1
            robot.drive.command(t, v, w)

    def place(self, name: str, pose: Pose2D) -> None:
        """Put robot `name` at `pose` (world frame) at rest, as a person carries a robot to a
        start: the setpoints on their way are dropped and its smallest clearance starts
        afresh there (its collisions are kept). InputError where the pose is in contact."""
        robot = self._robot(name)
        clearance = robot.contact.clearance(pose, CLEARANCE_RANGE_M)
        if clearance <= TOUCH_M:
            raise InputError(f"robot {name!r} cannot be placed in contact at {pose}", field="pose")
        with self._stepping, self._lock:  # never between a step's proposal and its commit
            robot.drive = DriveModel(robot.drive.config, pose)
            robot.min_clearance_m = clearance
            robot.in_contact = False
            self._poses[name] = pose

    def output(self, name: str) -> ActuatorOutput:
        """A `drivers.Receiver` output that drives robot `name` (setpoint times = site time)."""
        return _SiteOutput(self, name)

    def step_to(self, t: float) -> None:
        """Advance every robot in physics steps until simulated time `t` (the last step ends
        at or before `t`), checking each new pose against the room."""
        with self._stepping:
            while self._start_s + (self._steps + 1) * self.dt <= t + 1e-12:
                now = self.t
                with self._lock:
                    proposals = {n: r.drive.propose(now) for n, r in self._robots.items()}
                end = now + self.dt
                for name, proposal in proposals.items():
                    self._judge(name, end, proposal)
                with self._lock:
                    self._steps += 1
                    self._poses = {n: r.drive.pose for n, r in self._robots.items()}

    @contextmanager
    def following_the_clock(self, period_s: float = 0.01) -> Iterator[SimSite]:
        """Step the site to `time.monotonic()` every `period_s` in a thread of its own while
        the block runs (the clock of a `drivers.Receiver` in this process), then once more
        at the end. The motion does not depend on `period_s`; it must stay under the
        robots' `latency_s`, or setpoints arrive late. A failure of the stepping thread is
        raised when the block ends."""
        if not 0.0 < period_s <= 1.0:
            raise InputError(f"must be in (0, 1] s, got {period_s}", field="period_s")
        done = threading.Event()
        failed: list[BaseException] = []

        def follow() -> None:
            try:
                while not done.wait(period_s):
                    self.step_to(time.monotonic())
            except BaseException as exc:  # re-raised in the caller's thread
                log.exception("the site's stepping thread failed")
                failed.append(exc)

        thread = threading.Thread(target=follow, name="sim-site-clock", daemon=True)
        thread.start()
        try:
            yield self
        finally:
            done.set()
            thread.join()
        if failed:
            raise failed[0]
        self.step_to(time.monotonic())

    def _judge(self, name: str, t: float, proposal: tuple[Pose2D, float, float]) -> None:
        """Take robot `name`'s proposed step ending at `t`, or hold it where it touches."""
        robot, pose = self._robots[name], proposal[0]
        clearance = robot.contact.clearance(pose, CLEARANCE_RANGE_M)
        with self._lock:
            robot.min_clearance_m = min(robot.min_clearance_m, clearance)
            if clearance > TOUCH_M:
                robot.drive.commit(*proposal)
                robot.in_contact = robot.in_contact and clearance <= robot.release_m
                return
            robot.drive.stall()
            if not robot.in_contact:
                robot.collisions.append(Collision(t, pose, clearance))
                log.info("%s collides at t=%.3f s, %s (clearance %.4f m)", name, t, pose, clearance)
            robot.in_contact = True

    def poses(self) -> dict[str, Pose2D]:
        """Every robot's pose (world frame) after the last physics step: the `poses`
        callable of a `SimSource`'s context."""
        with self._lock:
            return dict(self._poses)

    def report(self, name: str) -> DriveReport:
        """What robot `name` has done so far."""
        robot = self._robot(name)
        with self._lock:
            d = robot.drive
            return DriveReport(
                pose=d.pose,
                v=d.v,
                w=d.w,
                collisions=tuple(robot.collisions),
                min_clearance_m=robot.min_clearance_m,
                in_contact=robot.in_contact,
                setpoints=robot.setpoints,
                late_setpoints=robot.late_setpoints,
            )

    def _robot(self, name: str) -> _Robot:
        if name not in self._robots:
            raise InputError(
                f"no robot {name!r}; the site has {sorted(self._robots)}", field="robot"
            )
        return self._robots[name]

    def close(self) -> None:
        """Release every robot's contact client (idempotent)."""
        for robot in self._robots.values():
            robot.contact.close()


class _SiteOutput(ActuatorOutput):
    """A receiver's setpoints into one robot of a site."""

    def __init__(self, site: SimSite, name: str) -> None:
        site.report(name)  # an unknown robot fails here, not on the first setpoint
        self._site = site
        self._name = name

    def apply(self, setpoint: Setpoint) -> None:
        """Hand the setpoint to the site at its own time."""
        self._site.command(self._name, setpoint.t, setpoint.v, setpoint.w)


__all__ = [
    "CLEARANCE_RANGE_M",
    "Collision",
    "DriveConfig",
    "DriveModel",
    "DriveReport",
    "SimSite",
    "SiteRobot",
    "contact_release_m",
    "ramp",
]
