"""The planner: limits, goals, the exact swept-footprint check, and the paper's Fig. 1.

Every safety claim is checked against exact shapely geometry: a returned trajectory is cut
into pieces over which no footprint point moves more than 5 mm, and each piece's footprint
must lie inside the floor polygon at more than 2.5 mm from its boundary, which proves that the
continuous sweep stays on the floor.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import MultiPolygon, box

from edge_runtime.planner import DrivableFloor, Goal, Limits, Planner, PlannerParams, PlanResult
from edge_runtime.planner.bench import CAMERA, HUSKY, HUSKY_HEIGHT_M
from edge_runtime.planner.kinematics import dynamic_window, integrate
from nerfoot.geometry import Pose2D, look_at

pytestmark = pytest.mark.gateway

FOOT, HEIGHT = HUSKY, HUSKY_HEIGHT_M  # 0.99 x 0.67 m, corners cut, 0.4 m tall
LIMITS = Limits(v_max=0.6, w_max=1.2, a_max=0.8, alpha_max=2.5)
STEP = 0.005


def _polygons(poses: np.ndarray) -> np.ndarray:
    out: np.ndarray = shapely.polygons([FOOT.at(Pose2D(*p)) for p in poses])
    return out


def sweep_clearance(region: MultiPolygon, res: PlanResult, i: int) -> float:
    """Exact: the least distance (metres) from candidate i's swept footprint to forbidden
    floor, cut into 5 mm pieces (-inf when a piece leaves the floor)."""
    assert res.sweep is not None
    radius = float(np.max(np.linalg.norm(FOOT.points, axis=1)))
    s = res.sweep
    pieces = [s.poses[i, :1]]
    for k in range(s.v.shape[1]):
        motion = (abs(s.v[i, k]) + abs(s.w[i, k]) * radius) * s.dt[i, k]
        n = max(1, math.ceil(motion / STEP))
        ones = np.ones((1, n))
        sub = integrate(
            Pose2D(*s.poses[i, k]), s.v[i, k] * ones, s.w[i, k] * ones, s.dt[i, k] / n * ones
        )[0]
        np.testing.assert_allclose(sub[-1], s.poses[i, k + 1], atol=1e-9)  # arcs join up
        pieces.append(sub[1:])
    polys = _polygons(np.concatenate(pieces))
    if not np.all(shapely.contains(region, polys)):
        return -math.inf
    return float(np.min(shapely.distance(region.boundary, polys)))


def assert_swept_inside(region: MultiPolygon, res: PlanResult, i: int) -> None:
    assert sweep_clearance(region, res, i) > STEP / 2


def drive(
    planner: Planner,
    floor: DrivableFloor,
    start: Pose2D,
    goal: Goal,
    *,
    steps: int,
    verify: int = 1,
    limits: Limits = LIMITS,
    velocity: tuple[float, float] = (0.0, 0.0),
    until_still: bool = True,
) -> tuple[list[Pose2D], PlanResult]:
    """Closed loop on the planner's own motion model: follow each command for one period,
    every `verify`-th chosen trajectory checked exactly (0: none), every pose on the floor.
    Ends at the goal, on a stop, or (`until_still`) once the robot is still and stays so."""
    pose, vel = start, velocity
    path = [pose]
    res = planner.plan(pose, vel, goal, floor, limits)
    for step in range(steps):
        res = planner.plan(pose, vel, goal, floor, limits)
        if res.reason == "goal_reached" or res.command is None:
            break
        if until_still and res.command == (0.0, 0.0) and vel == (0.0, 0.0):
            break
        if verify and step % verify == 0 and res.chosen is not None:
            assert_swept_inside(floor.region, res, res.chosen)
        pose, vel = res.after_period()
        assert floor.region.contains(shapely.Polygon(FOOT.at(pose)))
        path.append(pose)
    return path, res


def planner(mode: str, T: np.ndarray | None = None, **kw: float) -> Planner:
    params = PlannerParams(footprint=mode, **kw)  # type: ignore[arg-type]
    return Planner(FOOT, params, camera=CAMERA, T_cam_floor=T, robot_height=HEIGHT)


def front(pose: Pose2D) -> float:
    return float(FOOT.at(pose)[:, 0].max())


def test_limits_and_acceleration_window() -> None:
    floor = DrivableFloor.from_polygons([box(-2, -2, 3, 2)])
    p = planner("footprint")
    period = p.params.period_s
    for v0, w0 in [(0.0, 0.0), (0.3, -0.5), (0.6, 1.2), (2.0, -9.0)]:
        res = p.plan(Pose2D(0, 0, 0), (v0, w0), Goal.pose(2.5, 1.0), floor, LIMITS)
        v, w = res.velocities[:, 0], res.velocities[:, 1]
        assert res.velocities.shape == (257, 2) and res.candidates.shape == (257, 21, 3)
        assert np.all((v >= 0.0) & (v <= LIMITS.v_max) & (np.abs(w) <= LIMITS.w_max))
        vc, wc = min(v0, LIMITS.v_max), float(np.clip(w0, -LIMITS.w_max, LIMITS.w_max))
        assert np.all(np.abs(v - vc) <= LIMITS.a_max * period + 1e-12)
        assert np.all(np.abs(w - wc) <= LIMITS.alpha_max * period + 1e-12)
        stop = res.velocities[res.stop_index]
        assert stop[0] * wc == pytest.approx(stop[1] * vc)  # braking keeps the curvature
        assert abs(stop[0]) <= vc and abs(stop[1]) <= abs(wc)
        assert res.command is not None and res.chosen is not None
        assert res.command == tuple(res.velocities[res.chosen])
        if v0 == 0.0:  # from rest: turning in place is a candidate
            assert np.any((v == 0.0) & (w > 0.0)) and np.any((v == 0.0) & (w < 0.0))
        # the modelled motion (piecewise-constant velocity) stays within the limits too
        s = res.sweep
        assert s is not None
        t = np.concatenate([np.zeros((257, 1)), np.cumsum(s.dt, axis=1) - 0.5 * s.dt], axis=1)
        for vel, v_now, lim in [(s.v, vc, LIMITS.a_max), (s.w, wc, LIMITS.alpha_max)]:
            dv = np.diff(np.concatenate([np.full((257, 1), v_now), vel], axis=1), axis=1)
            dt = np.diff(t, axis=1)
            assert np.all(np.abs(dv)[dt > 1e-12] <= lim * dt[dt > 1e-12] * (1 + 1e-9) + 1e-12)
            assert np.all(dv[dt <= 1e-12] == 0.0)


def test_goal_reached_stops_and_heading_is_turned_to() -> None:
    floor = DrivableFloor.from_polygons([box(-2, -2, 3, 2)])
    p = planner("footprint")
    goal = Goal.pose(1.0, 0.5, yaw=math.pi / 2, tolerance_m=0.1, yaw_tolerance_rad=0.1)
    res = p.plan(Pose2D(1.02, 0.47, math.pi / 2 - 0.05), (0.1, 0.0), goal, floor, LIMITS)
    assert res.command is None and res.reason == "goal_reached"
    res = p.plan(Pose2D(1.02, 0.47, 0.0), (0.0, 0.0), goal, floor, LIMITS)
    assert res.command is not None and res.command[1] > 0.0  # turns left, towards +90 degrees
    path, res = drive(p, floor, Pose2D(-1.0, -1.0, 0.0), goal, steps=250, verify=0)
    assert res.reason == "goal_reached"
    assert math.hypot(path[-1].x - 1.0, path[-1].y - 0.5) <= 0.1


OPEN = box(-1.0, -3.0, 7.0, 3.0)


@pytest.mark.parametrize("goal", [(0.9, 0.0), (0.9, 0.3), (2.24, 1.6), (2.24, -1.6)])
def test_stopped_robot_turns_to_a_goal_behind_or_aside_and_reaches_it(
    goal: tuple[float, float],
) -> None:
    # distance alone scores turning in place as no progress: a robot facing away from its
    # goal used to send (0, 0) forever
    floor = DrivableFloor.from_polygons([OPEN])
    p, start = planner("footprint"), Pose2D(2.24, 0.0, 0.0)
    first = p.plan(start, (0.0, 0.0), Goal.pose(*goal), floor, LIMITS)
    assert first.command is not None and first.command[1] != 0.0
    if goal[1]:
        assert math.copysign(1.0, first.command[1]) == math.copysign(1.0, goal[1])
    else:
        assert first.command[0] == 0.0  # straight behind: a pure rotation
    path, res = drive(p, floor, start, Goal.pose(*goal), steps=120, verify=4, until_still=False)
    assert res.reason == "goal_reached", path[-1]
    assert math.hypot(path[-1].x - goal[0], path[-1].y - goal[1]) <= 0.15


# A dead-end slot 0.80 m wide: too narrow for the 0.99 x 0.67 m robot to turn round in.
SLOT = shapely.union_all([box(-3.0, -2.0, 0.01, 2.0), box(0.0, -0.4, 2.0, 0.4)])


def test_blocked_robot_stops_and_backs_out_when_it_may_reverse() -> None:
    floor = DrivableFloor.from_polygons([SLOT])
    start, goal = Pose2D(2.0 - 0.59 - 0.05, 0.0, 0.0), Goal.pose(-1.5, 0.0)  # 5 cm from the end
    path, res = drive(planner("footprint"), floor, start, goal, steps=40, until_still=False)
    assert res.command == (0.0, 0.0) and res.reason == "ok"  # it turns what it can, then stops
    assert path[-1] == path[-2] == path[-10]
    assert abs(path[-1].yaw) < 0.1 and abs(path[-1].x - start.x) < 0.01
    reverse = Limits(v_max=0.6, w_max=1.2, a_max=0.8, alpha_max=2.5, v_min=-0.4)
    path, res = drive(planner("footprint"), floor, start, goal, steps=200, verify=8, limits=reverse)
    assert res.reason == "goal_reached"


@pytest.mark.slow
@settings(max_examples=10, deadline=None)
@given(
    start=st.tuples(st.floats(0, 1), st.floats(0, 1), st.floats(-math.pi, math.pi)),
    vel=st.tuples(st.floats(0.0, 0.6), st.floats(-1.2, 1.2)),
    goal=st.tuples(st.floats(0, 1), st.floats(0, 1), st.none() | st.floats(-math.pi, math.pi)),
)
def test_no_deadlock_short_of_a_goal_on_open_floor(
    start: tuple[float, float, float],
    vel: tuple[float, float],
    goal: tuple[float, float, float | None],
) -> None:
    # Any heading and velocity, starting far enough from the walls to brake and still turn
    # in place (1.1 m), goal 0.8 m from them: reached within a bounded time (4.9 m at
    # 0.6 m/s is 8 s, plus turning). Nearer the walls a robot that cannot reverse can be
    # carried by its speed into a corner where it cannot turn: a real dead end, not a bug.
    w, h = 6.0, 5.0
    floor = DrivableFloor.from_polygons([box(0.0, 0.0, w, h)], resolution=0.02)
    pose = Pose2D(1.1 + start[0] * (w - 2.2), 1.1 + start[1] * (h - 2.2), start[2])
    target = Goal.pose(0.8 + goal[0] * (w - 1.6), 0.8 + goal[1] * (h - 1.6), goal[2])
    path, res = drive(planner("footprint"), floor, pose, target, steps=300, verify=0, velocity=vel)
    assert res.reason == "goal_reached", (len(path), path[-1])


def test_off_floor_start_is_a_stop() -> None:
    floor = DrivableFloor.from_polygons([box(-2, -2, 3, 2)])
    res = planner("footprint").plan(Pose2D(2.7, 0, 0), (0.0, 0.0), Goal.pose(0, 0), floor, LIMITS)
    assert res.command is None and res.reason == "start_off_floor" and not res.safe.any()


# The paper's Fig. 1: a camera watches a room whose far wall is at x = 4 m; the robot drives
# at the wall, its goal beyond it. Its image box (with the robot's height) climbs over the
# wall in the image long before its wheels get near it.
ROOM = box(-1.0, -2.0, 4.0, 2.0)
T_ROOM = look_at([-3.0, 0.0, 2.6], [2.5, 0.0, 0.0])


@pytest.mark.parametrize("mode", ["footprint", "box"])
def test_fig1_robot_at_a_wall_stops_before_leaving_the_floor(mode: str) -> None:
    floor = DrivableFloor.from_polygons([ROOM])
    p = planner(mode, T_ROOM)
    path, res = drive(p, floor, Pose2D(1.5, 0.0, 0.0), Goal.pose(6.0, 0.0), steps=300, verify=2)
    gap = 4.0 - front(path[-1])
    assert res.command in (None, (0.0, 0.0))  # it came to a stop
    assert len(path) > 20 and abs(path[-1].y) < 0.3
    if mode == "footprint":
        assert 0.0 < gap < 0.08  # it drives up to the wall
    else:
        # the ray through the box's top front corner meets the floor beyond the wall when
        # the front is past x_f: (x_f + 3) * 2.6 / 2.2 - 3 = 4, so x_f = 2.92
        assert gap > 1.0


def test_fig1_with_the_floor_given_as_a_camera_mask() -> None:
    # the drivable region as an operator would paint it over the camera image
    mask = DrivableFloor.from_polygons([ROOM]).image_mask(CAMERA, T_ROOM)
    floor = DrivableFloor.from_image_mask(mask, CAMERA, T_ROOM)
    assert floor.region.area == pytest.approx(ROOM.area, rel=0.02)
    path, res = drive(
        planner("footprint", T_ROOM),
        floor,
        Pose2D(2.5, 0.0, 0.0),
        Goal.pose(6.0, 0.0),
        steps=200,
        verify=4,
    )
    assert res.command in (None, (0.0, 0.0)) and 0.0 < 4.0 - front(path[-1]) < 0.1


def test_fig1_box_stops_much_earlier_than_footprint() -> None:
    floor = DrivableFloor.from_polygons([ROOM])
    pose = Pose2D(2.0, 0.0, 0.0)  # 1.4 m from the wall: box already blocked
    fp = planner("footprint", T_ROOM).plan(pose, (0.3, 0.0), Goal.pose(6.0, 0.0), floor, LIMITS)
    bx = planner("box", T_ROOM).plan(pose, (0.3, 0.0), Goal.pose(6.0, 0.0), floor, LIMITS)
    assert fp.command is not None and fp.command[0] > 0.3  # still speeding up
    assert bx.command is not None and bx.command[0] < 0.3  # braking
    assert fp.safe.sum() > 2 * bx.safe.sum()


# A corridor 0.80 m wide for a robot 0.67 m wide, seen obliquely so it runs diagonally in the
# image: the footprint fits, the axis-aligned image box does not.
CORRIDOR = shapely.union_all(
    [box(-4.0, -2.5, 0.0, 2.5), box(-0.01, -0.4, 1.01, 0.4), box(1.0, -1.5, 3.0, 1.5)]
)
T_CORRIDOR = look_at([-3.0, -3.0, 3.0], [1.0, 0.0, 0.0])


def test_narrow_corridor_passable_with_footprint_not_with_box() -> None:
    floor = DrivableFloor.from_polygons([CORRIDOR])
    start, goal = Pose2D(-1.5, 0.0, 0.0), Goal.pose(2.2, 0.0)
    path, _ = drive(planner("footprint", T_CORRIDOR), floor, start, goal, steps=200, verify=3)
    assert max(float(FOOT.at(p)[:, 0].min()) for p in path) > 1.0  # all of it out the far end
    path, _ = drive(planner("box", T_CORRIDOR), floor, start, goal, steps=150, verify=3)
    assert len(path) > 20  # it does drive, up to the entrance,
    assert max(front(p) for p in path) < 0.0  # but never gets in


def _room(w: float, h: float, px: float, py: float, ps: float) -> MultiPolygon:
    return MultiPolygon([box(0, 0, w, h).difference(box(px, py, px + ps, py + ps))])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(
    room=st.tuples(st.floats(2.0, 5.0), st.floats(1.6, 4.0), *[st.floats(0, 1)] * 3),
    state=st.tuples(
        st.floats(0, 1),
        st.floats(0, 1),
        st.floats(-math.pi, math.pi),
        st.floats(0.0, 0.6),
        st.floats(-1.2, 1.2),
    ),
    goal=st.tuples(st.floats(-1, 6), st.floats(-1, 6)),
    cfg=st.tuples(st.sampled_from([0.01, 0.02]), st.floats(0.3, 2.0), st.integers(0, 1000)),
)
def test_every_safe_candidate_keeps_the_swept_footprint_on_the_floor(
    room: tuple[float, ...],
    state: tuple[float, ...],
    goal: tuple[float, float],
    cfg: tuple[float, float, int],
) -> None:
    w, h, ox, oy, size = room
    res, horizon, seed = cfg
    region = _room(w, h, ox * w, oy * h, 0.1 + 0.6 * size)
    start = Pose2D(state[0] * w, state[1] * h, state[2])
    vel = (state[3], state[4])
    assume(region.contains(shapely.Polygon(FOOT.at(start))))
    floor = DrivableFloor.from_polygons([region], resolution=res)
    p = planner("footprint", horizon_s=horizon)
    out = p.plan(start, vel, Goal.pose(*goal), floor, LIMITS)
    assume(out.reason != "goal_reached")
    safe = np.flatnonzero(out.safe)
    rng = np.random.default_rng(seed)
    picks = (
        set(rng.choice(safe, size=min(4, len(safe)), replace=False).tolist())
        if len(safe)
        else set()
    )
    if out.chosen is not None:
        picks.add(out.chosen)
        assert out.command == tuple(out.velocities[out.chosen])
        assert out.min_clearance <= sweep_clearance(region, out, out.chosen) + 1e-9
    else:
        assert out.command is None
    for i in picks:
        assert_swept_inside(region, out, i)
    # and the check is not needlessly strict: a refused candidate comes within a few cells
    assert out.sweep is not None
    for i in (
        rng.choice(np.flatnonzero(~out.safe), size=min(3, int((~out.safe).sum())), replace=False)
        if (~out.safe).any()
        else []
    ):
        polys = _polygons(out.sweep.poses[i])
        inside = shapely.contains(region, polys)
        exact = np.where(inside, shapely.distance(region.boundary, polys), 0.0).min()
        motion = (np.abs(out.sweep.v[i]) + np.abs(out.sweep.w[i]) * 0.7) * out.sweep.dt[i]
        assert exact <= 3.0 * res + 0.5 * res + motion.max() + 1e-9


def test_bench_planner_cli_prints_one_json_object(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from nerfoot.cli import main

    assert main(["bench", "planner", "--iterations", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["candidates"] == 257 and out["steps"] == 20 and out["poses_per_candidate"] == 21
    assert out["p50_ms"] > 0 and out["p99_ms"] >= out["p50_ms"]
    assert set(out["scenes"]) == {"open", "wall", "clutter", "corridor"}
    assert main(["bench", "planner", "--steps", "2"]) == 2  # bad input: one line, exit 2


def test_params_and_limits_from_config_shapes() -> None:
    params = PlannerParams.from_mapping({"footprint": "box", "horizon_s": 2.0, "n_v": 5})
    assert params.footprint == "box" and params.n_v == 5
    with pytest.raises(ValueError, match="unknown planner parameters: colour"):
        PlannerParams.from_mapping({"colour": 1})
    with pytest.raises(ValueError):
        PlannerParams(footprint="circle")  # type: ignore[arg-type]

    class LimitsConfig:  # what the edge config carries
        v_max, w_max, a_max, alpha_max = 0.5, 1.0, 0.7, 2.0

    assert Limits.of(LimitsConfig()) == Limits(0.5, 1.0, 0.7, 2.0)
    with pytest.raises(ValueError):
        Planner(FOOT, PlannerParams(footprint="box"))  # the box needs a camera and a height


def test_a_subnormal_velocity_is_a_stopped_robot() -> None:
    """Hypothesis found w0 = 5e-324: its braking time underflows to 0 (it divided by it)."""
    v1, w1, hold = dynamic_window(0.0, 5e-324, LIMITS, period_s=1 / 15, n_v=4, n_w=4)
    assert (v1[-1], w1[-1], hold[-1]) == (0.0, 0.0, 0.0)
