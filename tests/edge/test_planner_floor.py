"""The planner's drivable floor (clearance bound, mask inputs) and goal parsing."""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon, box

from edge_runtime.planner import DrivableFloor, Goal, GoalFollower
from nerfoot.errors import InputError
from nerfoot.geometry import Camera, Pose2D, look_at

pytestmark = pytest.mark.gateway

ROOM = box(0.0, 0.0, 3.0, 2.0).difference(box(1.0, 0.8, 1.6, 1.2))  # a room with a pillar
SLIVER = Polygon([(2.0, 0.2), (2.4, 0.2), (2.2, 0.204)])  # a wall thinner than a cell


def _signed_distance(region: shapely.Geometry, xy: np.ndarray) -> np.ndarray:
    pts = shapely.points(xy)
    d = shapely.distance(region.boundary, pts)
    out: np.ndarray = np.where(shapely.contains(region, pts), d, -d)
    return out


@settings(max_examples=15, deadline=None)
@given(res=st.sampled_from([0.01, 0.017, 0.03]), seed=st.integers(0, 2**31 - 1))
def test_clearance_is_a_lower_bound_of_the_exact_distance(res: float, seed: int) -> None:
    region = ROOM.difference(SLIVER)
    floor = DrivableFloor.from_polygons([region], resolution=res)
    rng = np.random.default_rng(seed)
    xy = rng.uniform([-0.2, -0.2], [3.2, 2.2], size=(4000, 2))
    exact = _signed_distance(region, xy)
    bound = floor.clearance_at(xy)
    assert np.all(bound <= np.maximum(exact, 0.0) + 1e-9)  # sound: never more room than there is
    assert np.all(bound[exact <= 0.0] <= 0.0)  # off the floor reads as not drivable
    inside = exact > 0.0
    assert np.all(bound[inside] >= exact[inside] - 3.0 * res)  # and not much tighter than needed
    near = (exact > 2.0 * res) & (
        exact < 0.1
    )  # near walls: exact centre distances, sqrt(2) r slack
    assert np.all(bound[near] >= exact[near] - np.sqrt(2.0) * res - 1e-6)


def test_polygon_inputs_merge_and_keep_holes() -> None:
    floor = DrivableFloor.from_polygons(
        [
            [(0, 0), (2, 0), (2, 1), (0, 1)],
            box(1.5, 0.0, 3.0, 1.0),
            Polygon([(4, 0), (5, 0), (5, 1), (4, 1)], holes=[[(4.4, 0.4), (4.6, 0.4), (4.6, 0.6)]]),
        ],
        resolution=0.02,
    )
    assert len(floor.region.geoms) == 2
    assert floor.region.area == pytest.approx(3.0 + 1.0 - 0.02)
    assert floor.clearance_at([[1.75, 0.5]])[0] > 0.4  # the seam between merged polygons is free
    with pytest.raises(ValueError, match="invalid"):
        DrivableFloor.from_polygons([[(0, 0), (1, 1), (1, 0), (0, 1)]])


def test_floor_mask_maps_pixels_to_metres() -> None:
    mask = np.zeros((100, 200), np.uint8)
    mask[10:90, 20:180] = 255
    floor = DrivableFloor.from_floor_mask(mask, origin=(1.0, -1.0), mask_resolution=0.02)
    # contour through the pixel centres: (20..179) x (10..89) pixels
    expected = box(1.4, -0.8, 1.0 + 179 * 0.02, -1.0 + 89 * 0.02)
    assert floor.region.symmetric_difference(expected).area < 1e-9


def test_image_mask_becomes_the_floor_it_shows() -> None:
    cam = Camera(640, 480, 457.0, 457.0, 319.5, 239.5, dist=(-0.2, 0.05, 0.0, 0.0, 0.0))
    T = look_at([-2.5, 0.3, 2.6], [1.5, 0.0, 0.0])
    truth = box(-0.5, -1.5, 3.5, 1.5).difference(Point(1.5, 0.2).buffer(0.3))
    drawn = DrivableFloor.from_polygons([truth], 0.01).image_mask(cam, T)
    floor = DrivableFloor.from_image_mask(drawn, cam, T, resolution=0.01)
    iou = floor.region.intersection(truth).area / floor.region.union(truth).area
    assert iou > 0.97
    assert len(floor.region.geoms[0].interiors) == 1  # the hole survives the round trip
    assert np.array_equal(floor.image_mask(cam, T), drawn)  # the box check sees the mask given


def test_goal_messages_parse_and_refuse_bad_fields() -> None:
    g = Goal.from_json(b'{"camera": "cam0", "pose": [1.0, 2.0, 0.5]}')
    assert g.waypoints == ((1.0, 2.0),) and g.yaw == 0.5 and g.camera == "cam0"
    w = Goal.from_json({"camera": "c", "waypoints": [[0, 0], [1, 1]], "yaw": None})
    assert Goal.from_json(json.dumps(w.to_json())) == w
    for bad, field in [
        ('{"pose": [1, 2]}', "pose"),
        ('{"waypoints": []}', "waypoints"),
        ('{"pose": [0, 0, 0], "tolerance_m": -1}', "tolerance_m"),
        ('{"pose": [0, 0, 0], "colour": 1}', "colour"),
    ]:
        with pytest.raises(InputError, match=field):
            Goal.from_json(bad, source="nerfoot/r1/goal")
    with pytest.raises(InputError, match="exactly one"):
        Goal.from_json('{"pose": [0, 0, 0], "waypoints": [[1, 1]]}')
    with pytest.raises(InputError, match="JSON"):
        Goal.from_json(b"{nope")


def test_follower_passes_waypoints_in_order_and_checks_heading() -> None:
    goal = Goal(waypoints=((1.0, 0.0), (2.0, 0.0)), yaw=np.pi / 2, tolerance_m=0.1)
    f = GoalFollower(goal)
    assert not f.update(Pose2D(1.95, 0.0, np.pi / 2)) and f.target == (1.0, 0.0)  # order kept
    assert not f.update(Pose2D(1.05, 0.0, 0.0)) and f.target == (2.0, 0.0)
    assert not f.update(Pose2D(2.0, 0.05, 0.0))  # in place but facing the wrong way
    assert f.update(Pose2D(2.0, 0.05, np.pi / 2 + 0.1))
