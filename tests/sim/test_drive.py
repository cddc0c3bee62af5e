"""The simulated site: a real `drivers.Receiver` on zenoh 127.0.0.1, driven by a real
`CommandLink`, moves a crate through the differential-drive model; its URDF collision box
against the tiny room's walls judges every physics step.

The physics depends only on the setpoints' times (recorded here as the receiver applies
them), so every expectation is computed from those times: the real-time loop's jitter moves
when things happen, never whether the numbers agree.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from drivers import Receiver, Setpoint, generate_key, open_link
from drivers.link import CommandLink
from edge_runtime.config import CameraConfig, FloorConfig
from edge_runtime.sources.base import create_source
from nerfoot.errors import InputError
from nerfoot.geometry import Pose2D
from nerfoot.net import free_port
from nerfoot.sim.contact import TOUCH_M
from nerfoot.sim.drive import DriveConfig, DriveReport, SimSite, SiteRobot, contact_release_m, ramp
from nerfoot.sim.world import SimWorld
from tests.edge.harness import link_options, wait
from tests.sim.tiny_room import HALF_LENGTH_M, tiny_room, write_crate

real_time = pytest.mark.slow  # a live receiver drives for one to three seconds

SKIN_M = 0.001  # pybullet's skin around the convex wall slabs (tests/sim/test_contact.py)
SKIN_TOL_M = 1e-4  # the skin is 1 mm to within 0.1 mm (0.97 mm measured)
WALL_X = 1.5
CONTACT_X = WALL_X - HALF_LENGTH_M - SKIN_M  # the crate's spin axis where its front touches
LANE = Pose2D(0.9, -0.5, 0.0)  # facing the +x wall, clear of the cabinet (y > 0.4)
PERIOD_S = 0.02  # the test's control loop
DRIVE = DriveConfig(latency_s=0.05)

Policy = Callable[[DriveReport], tuple[float, float] | None]
"""What the test sends, from what the robot did so far: (v, w), or None to send nothing."""


@dataclass
class Driven:
    """A site with one robot `r1` behind a live receiver, and the setpoints it applied."""

    site: SimSite
    link: CommandLink
    receiver: Receiver
    setpoints: list[Setpoint] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def applied(self) -> list[Setpoint]:
        with self.lock:
            return list(self.setpoints)

    def run(self, policy: Policy, seconds: float) -> list[tuple[float, Pose2D]]:
        """Step the site in real time for `seconds`, sending what `policy` says every
        `PERIOD_S`; the (site time, pose) seen at each period."""
        seen = []
        end = time.monotonic() + seconds
        while (now := time.monotonic()) < end:
            self.site.step_to(now)
            report = self.site.report("r1")
            seen.append((self.site.t, report.pose))
            command = policy(report)
            if command is not None:
                self.link.send_velocity(*command, validity_ms=1000)
            time.sleep(max(0.0, now + PERIOD_S - time.monotonic()))
        self.site.step_to(time.monotonic())
        return seen


@contextmanager
def driven(tmp_path: Path, start: Pose2D, timeout_s: float) -> Iterator[Driven]:
    _, world = tiny_room(tmp_path)
    crate = str(write_crate(tmp_path))
    key, port = generate_key(), free_port()
    site = SimSite(world, {"r1": SiteRobot(crate, DRIVE, start)}, start_s=time.monotonic())
    holder: list[Driven] = []
    out = site.output("r1")

    def apply(sp: Setpoint) -> None:
        with holder[0].lock:
            holder[0].setpoints.append(sp)
        out.apply(sp)

    rx = Receiver(
        "zenoh",
        "r1",
        key,
        options={"listen": [f"tcp/127.0.0.1:{port}"]},
        timeout_s=timeout_s,
        output=apply,
    )
    with site, rx, open_link("zenoh", "r1", key, options=link_options(port)) as link:
        holder.append(Driven(site, link, rx))
        wait(lambda: link.status is not None, 10.0, "the receiver's first status")
        yield holder[0]


def first_command(setpoints: list[Setpoint]) -> Setpoint:
    return next(s for s in setpoints if s.reason == "command")


def on_grid(site: SimSite, t: float) -> float:
    """The first physics step boundary at or after `t`: when a setpoint due at `t` acts."""
    start = site.t - round((site.t - t) / site.dt) * site.dt  # any grid point: they align
    return start + math.ceil((t - start) / site.dt - 1e-9) * site.dt


def ramp_distance(t: float, speed: float, rate: float) -> float:
    """Distance covered `t` seconds after a step to `speed` from rest at `rate`."""
    if t <= 0.0:
        return 0.0
    t_ramp = speed / rate
    if t <= t_ramp:
        return 0.5 * rate * t * t
    return 0.5 * speed * t_ramp + speed * (t - t_ramp)


def test_ramp_mean_is_exact_when_the_target_is_reached_mid_step() -> None:
    end, mean = ramp(0.0, 0.1, rate=1.0, dt=0.2)  # reached after 0.1 s, held 0.1 s
    assert end == 0.1
    assert mean * 0.2 == pytest.approx(0.5 * 0.1 * 0.1 + 0.1 * 0.1)
    assert ramp(0.5, 0.0, rate=1.0, dt=0.1) == pytest.approx((0.4, 0.45))


def test_the_same_setpoints_give_the_same_motion_however_it_is_stepped(tmp_path: Path) -> None:
    _, world = tiny_room(tmp_path)
    crate = str(write_crate(tmp_path))
    setpoints = [(0.0, 0.3, 0.5), (0.4, 0.5, -0.8), (0.9, 0.2, 1.5), (1.3, 0.0, 0.0)]
    reports = []
    for chunk in (1.0 / 240.0, 0.0173, 2.0):
        with SimSite(world, {"r1": SiteRobot(crate, DRIVE, Pose2D(-0.5, -0.3, 0.0))}) as site:
            for t, v, w in setpoints:
                site.command("r1", t, v, w)
            for k in range(1, math.ceil(2.0 / chunk) + 1):
                site.step_to(min(2.0, k * chunk))
            reports.append(site.report("r1"))
    assert reports[0] == reports[1] == reports[2]
    assert reports[0].v == 0.0 and reports[0].pose != Pose2D(-0.5, -0.3, 0.0)


def test_following_the_clock_moves_as_a_replay_of_the_same_setpoints(tmp_path: Path) -> None:
    _, world = tiny_room(tmp_path)
    crate = str(write_crate(tmp_path))
    robots = {"r1": SiteRobot(crate, DRIVE, Pose2D(-0.5, -0.3, 0.0))}
    start = time.monotonic()
    given = []
    with SimSite(world, robots, start_s=start) as live, live.following_the_clock(0.013):
        for v, w in ((0.4, 0.6), (0.2, -1.0), (0.0, 0.0)):
            given.append((time.monotonic(), v, w))
            live.command("r1", *given[-1])
            time.sleep(0.1)
    with SimSite(world, robots, start_s=start) as replay:
        for setpoint in given:
            replay.command("r1", *setpoint)
        replay.step_to(live.t)
    assert replay.report("r1") == live.report("r1")
    assert live.report("r1").pose.x > -0.5 and live.report("r1").late_setpoints == 0


def test_a_sim_source_renders_the_robot_where_the_site_moved_it(tmp_path: Path) -> None:
    _, world_config = tiny_room(tmp_path)
    crate = str(write_crate(tmp_path))
    start = Pose2D(-0.5, -0.3, 0.0)
    with SimWorld(world_config, robots={"r1": crate}) as world:
        world.set_robot_pose("r1", start)
        cfg = CameraConfig(
            source="sim:top",
            kind="sim",
            calibration="top",
            floor=FloorConfig(polygons=[[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]]),
            robots=["r1"],
        )
        with SimSite.for_world(world, DRIVE) as site:  # the world's robots, where they stand
            source = create_source(cfg, {"sim_world": world, "poses": site.poses})
            source.open()
            before = source.read()
            site.command("r1", 0.0, 0.5, 0.0)
            site.step_to(1.0)
            after = source.read()
            source.close()
        assert world.robot_pose("r1") == site.poses()["r1"] == site.report("r1").pose
    assert before is not None and after is not None
    assert site.report("r1").pose.x > start.x + 0.3
    assert np.abs(before.astype(int) - after.astype(int)).max() > 100  # it moved in view


def test_arcs_with_v_and_w_ramping_together_converge_in_the_physics_step(tmp_path: Path) -> None:
    """The one approximation (both velocities ramping in one step) is second order in dt."""
    _, world = tiny_room(tmp_path)
    crate = str(write_crate(tmp_path))
    ends = {}
    for hz in (100.0, 240.0, 9600.0):
        drive = DriveConfig(physics_hz=hz, latency_s=0.0)
        with SimSite(world, {"r1": SiteRobot(crate, drive, Pose2D(-1.0, -0.8, 0.0))}) as site:
            site.command("r1", 0.0, 0.5, 1.5)
            site.command("r1", 0.6, 0.3, -1.0)
            site.step_to(1.2)
            ends[hz] = site.report("r1").pose
    ref = ends[9600.0]
    error = {hz: math.hypot(ends[hz].x - ref.x, ends[hz].y - ref.y) for hz in (100.0, 240.0)}
    assert error[240.0] < 1e-6  # 0.5 um measured
    assert error[100.0] / error[240.0] == pytest.approx(2.4**2, rel=0.2)
    # the yaw is exact at any step: w's ramp mean is
    assert ends[100.0].yaw == pytest.approx(ref.yaw, abs=1e-12)


def test_turning_into_furniture_is_a_collision_and_the_turn_is_held(tmp_path: Path) -> None:
    _, world = tiny_room(tmp_path)
    crate = str(write_crate(tmp_path))
    # 3 cm below the cabinet's front face (y = 0.4): a turn in place swings its corners in
    start = Pose2D(0.9, 0.4 - 0.15 - 0.03, 0.0)
    with SimSite(world, {"r1": SiteRobot(crate, DRIVE, start)}) as site:
        site.command("r1", 0.0, 0.0, 1.0)
        site.step_to(1.5)
        report = site.report("r1")
    assert len(report.collisions) == 1 and report.in_contact
    assert (report.pose.x, report.pose.y) == (start.x, start.y)
    # held below the yaw at which a corner reaches the face: 0.03 + 0.15 = r sin(yaw + a)
    corner, corner_angle = math.hypot(0.25, 0.15), math.atan2(0.15, 0.25)
    touch_yaw = math.asin(0.18 / corner) - corner_angle
    assert touch_yaw - 0.02 < report.pose.yaw < touch_yaw
    assert report.w == 0.0


def test_robots_on_one_site_move_independently(tmp_path: Path) -> None:
    _, world = tiny_room(tmp_path)
    crate = str(write_crate(tmp_path))
    robots = {
        "a": SiteRobot(crate, DRIVE, LANE),
        "b": SiteRobot(crate, DRIVE, Pose2D(-0.5, -0.3, math.pi)),
    }
    with SimSite(world, robots) as site:
        site.command("a", 0.0, 0.5, 0.0)
        site.command("b", 0.0, 0.2, 0.0)
        site.step_to(1.5)
        a, b = site.report("a"), site.report("b")
        poses = site.poses()
    assert len(a.collisions) == 1 and b.collisions == ()
    assert poses == {"a": a.pose, "b": b.pose}
    assert b.pose.x < -0.5 and b.pose.y == pytest.approx(-0.3)
    with pytest.raises(InputError, match="no robot 'c'"):
        site.report("c")
    with pytest.raises(ValueError, match="must be finite"):
        site.command("a", 2.0, math.nan, 0.0)


def test_a_robot_that_starts_in_a_wall_is_refused(tmp_path: Path) -> None:
    _, world = tiny_room(tmp_path)
    crate = str(write_crate(tmp_path))
    with pytest.raises(InputError, match="starts in contact"):
        SimSite(world, {"r1": SiteRobot(crate, DRIVE, Pose2D(CONTACT_X + 0.01, -0.5, 0.0))})


@real_time
def test_driven_at_a_wall_it_collides_once_and_is_held(tmp_path: Path) -> None:
    speed = 0.5
    with driven(tmp_path, LANE, timeout_s=0.3) as d:
        d.run(lambda r: (speed, 0.0), seconds=1.4)
        report = d.site.report("r1")
        t0 = on_grid(d.site, first_command(d.applied()).t + DRIVE.latency_s)
    assert len(report.collisions) == 1 and report.in_contact
    hit = report.collisions[0]
    # the first step whose pose is within TOUCH_M of the wall
    t_touch = t0 + _time_to(CONTACT_X - TOUCH_M - LANE.x, speed, DRIVE.a_max)
    slack = SKIN_TOL_M / speed
    assert t_touch - slack <= hit.t < t_touch + DRIVE.dt + slack
    assert hit.pose.x >= CONTACT_X - TOUCH_M - SKIN_TOL_M
    # held at its last clear pose, the wheels stopped: never through the wall
    assert report.pose.x < CONTACT_X - TOUCH_M + SKIN_TOL_M
    assert report.pose.x > CONTACT_X - contact_release_m(DRIVE)
    assert report.min_clearance_m >= -speed * DRIVE.dt  # at most one step into the skin


@real_time
def test_stopping_5cm_short_of_the_wall_never_touches(tmp_path: Path) -> None:
    goal_x, stop_within, gain = CONTACT_X - 0.05, 0.002, 2.5

    def approach(r: DriveReport) -> tuple[float, float]:
        left = goal_x - r.pose.x
        return (min(0.4, gain * left), 0.0) if left > stop_within else (0.0, 0.0)

    with driven(tmp_path, LANE, timeout_s=0.3) as d:
        d.run(approach, seconds=2.5)
        report = d.site.report("r1")
    assert report.collisions == () and not report.in_contact
    assert report.v == 0.0
    # the robot stops inside the last `stop_within` before the goal, less what it rolls on
    # after the stop (one control period and the latency at the speed it had, the ramp down)
    last_speed = gain * stop_within
    rolled = last_speed * PERIOD_S + DRIVE.braking_distance(last_speed) + 0.4 * DRIVE.dt
    assert goal_x - stop_within - rolled <= report.pose.x <= goal_x
    assert report.min_clearance_m == pytest.approx(CONTACT_X - report.pose.x, abs=1e-4)
    assert 0.05 <= report.min_clearance_m <= 0.05 + stop_within + rolled


@real_time
@pytest.mark.parametrize(("v", "w"), [(0.4, 0.0), (0.0, 1.2)])
def test_acceleration_limits_and_latency_shape_a_step_command(
    tmp_path: Path, v: float, w: float
) -> None:
    start = Pose2D(-0.5, -0.3, 0.0)  # 0.75 m from every wall: nothing to touch
    with driven(tmp_path, start, timeout_s=1.0) as d:
        seen = d.run(lambda r: (v, w), seconds=0.8)
        setpoints = d.applied()
        late = d.site.report("r1").late_setpoints
    first = first_command(setpoints)
    t0 = on_grid(d.site, first.t + DRIVE.latency_s)
    changed = [s.t for s in setpoints if s.t > first.t and (s.v, s.w) != (first.v, first.w)]
    valid_until = (changed[0] if changed else math.inf) + DRIVE.latency_s
    checked = [(t, pose) for t, pose in seen if t < valid_until]
    assert late == 0 and len(checked) > 20
    assert any(t < t0 for t, _ in checked) and any(t > t0 + 0.5 for t, _ in checked)
    assert (first.v, first.w) == pytest.approx((v, w), abs=1e-3)  # as the wire carries it
    for t, pose in checked:
        if v:
            moved = ramp_distance(t - t0, first.v, DRIVE.a_max)
            assert pose.x - start.x == pytest.approx(moved, abs=1e-9)
            assert pose.y == start.y and pose.yaw == 0.0
        else:
            turned = ramp_distance(t - t0, first.w, DRIVE.alpha_max)
            assert pose.yaw == pytest.approx(turned, abs=1e-9)
            assert (pose.x, pose.y) == pytest.approx((start.x, start.y), abs=1e-12)


@real_time
def test_the_watchdog_stop_brings_it_to_rest_within_the_braking_distance(tmp_path: Path) -> None:
    speed, start = 0.4, Pose2D(-1.1, -0.5, 0.0)
    t_quiet: list[float] = []

    def then_silence(r: DriveReport) -> tuple[float, float] | None:
        if not t_quiet and r.pose.x > start.x + 0.12:
            t_quiet.append(time.monotonic())
        return None if t_quiet else (speed, 0.0)

    with driven(tmp_path, start, timeout_s=0.3) as d:
        seen = d.run(then_silence, seconds=1.8)
        setpoints = d.applied()
        report = d.site.report("r1")
        assert d.receiver.stats.watchdog_stops == 1
    stop = next(s for s in setpoints if s.reason == "watchdog")
    t_stop = on_grid(d.site, stop.t + DRIVE.latency_s)
    assert report.v == 0.0 and report.collisions == ()
    at_stop = next(pose for t, pose in seen if t >= stop.t)  # where it was as the stop came
    braking = DRIVE.braking_distance(speed)
    assert 0.0 < report.pose.x - at_stop.x <= braking + speed * (PERIOD_S + DRIVE.dt)
    # at rest once the latency and the ramp down are over, and it stays there
    rest = [pose.x for t, pose in seen if t >= t_stop + speed / DRIVE.a_max]
    assert rest and all(x == rest[0] for x in rest)


def _time_to(distance: float, speed: float, rate: float) -> float:
    """When a step to `speed` from rest at `rate` has covered `distance`."""
    t_ramp = speed / rate
    if distance <= 0.5 * speed * t_ramp:
        return math.sqrt(2.0 * distance / rate)
    return t_ramp + (distance - 0.5 * speed * t_ramp) / speed


def test_a_placed_robot_stands_at_rest_with_its_setpoints_dropped(tmp_path: Path) -> None:
    _, world = tiny_room(tmp_path)
    crate = str(write_crate(tmp_path))
    with SimSite(world, {"r1": SiteRobot(crate, DRIVE, LANE)}) as site:
        site.command("r1", 0.0, 0.5, 0.0)
        site.step_to(0.2)
        moved = site.report("r1").pose
        there = Pose2D(0.0, -0.5, 1.0)
        site.place("r1", there)
        site.step_to(1.0)
        report = site.report("r1")
        with pytest.raises(InputError, match="in contact"):
            site.place("r1", Pose2D(CONTACT_X + 0.01, -0.5, 0.0))
    assert moved.x > LANE.x
    assert report.pose == there and report.v == report.w == 0.0  # the old setpoint is gone
    assert report.min_clearance_m > 0.1  # measured afresh from where it was put
