"""Which gateway owns which camera, which cameras see which robot, and what each camera's
recording shows (pure: the same arguments and seed give the same layout and pictures).

Camera `cam<i>` belongs to gateway `gw<i mod G>` (round robin, so neighbouring cameras
belong to different gateways). Robot `r<k>` is seen by camera `k mod C` and, with more
than one gateway, by the next camera that another gateway owns (`(k + 1) mod C` mostly): every
robot is then watched by two gateways and its lease matters. A robot drives to and fro
along the camera's axis, half a lap later in its second camera than in its first, so
while it is near one camera it is far from the other, and the two views' scores (mask
confidence times footprint pixels) cross twice a lap and the lease moves (edge_runtime.lease).
Each of a camera's robots drives a lane of its own (a y offset), so the robots never meet
in a picture. The recordings loop; each robot starts at a seeded point of its lap. The
half lap between a robot's two views holds from the recordings' first frames: each gateway
opens its cameras when it has started, so their start times (a second or two apart on a
busy box, of an 8 s lap) shift it somewhat.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from nerfoot.errors import InputError
from nerfoot.geometry import Pose2D

NEAR_X, FAR_X = 0.7, 2.3
"""The ends of a lap along the camera's axis (floor frame, m): the synthetic camera
(edge_runtime.synthetic.scene.default_camera) sees a robot about twice as large at the near
end as at the far end, more than the lease's hysteresis (1.3)."""
LAP_S = 8.0
"""One lap, near end to far end and back, in seconds: 0.4 m/s on average, 0.63 m/s at the
middle (a cosine), within the 0.5 m gate a tracker allows between frames at 2 fps or more."""
LANE_SPAN = (-1.0, 1.0)
"""The lanes' y range (m): inside the synthetic floor (y within 1.5 m) with the robot's
half width (0.25 m) to spare."""
LANE_GAP_M = 0.6
"""Least distance between two lanes: the robot's width (0.5 m) and a margin, so two robots
of one camera never touch in its picture."""
GOAL_AHEAD_M = 0.4
"""A robot's goal lies this far beyond the lap's far end: never reached, it drives on."""


@dataclass(frozen=True)
class Sighting:
    """One robot as one camera records it: its lane and where in the lap it starts."""

    robot: str
    lane_y: float
    phase: float
    """Where in its lap it is when the recording starts (0: the near end): the robot's own
    seeded start in its first camera, half a lap later in its second, so the two cameras'
    views of it are out of step and the better one changes."""

    def pose(self, fraction: float) -> Pose2D:
        """Where it is `fraction` (0..1) through the recording's lap: to and fro along the
        lane, facing away from the camera (a continuous loop: no jump a tracker would lose)."""
        mid, half = (NEAR_X + FAR_X) / 2, (FAR_X - NEAR_X) / 2
        x = mid - half * math.cos(2 * math.pi * (fraction + self.phase))
        return Pose2D(x, self.lane_y, 0.0)

    def goal(self) -> list[float]:
        """The goal the gateway drives it to."""
        return [FAR_X + GOAL_AHEAD_M, self.lane_y]


@dataclass(frozen=True)
class SiteLayout:
    """Gateways, cameras and robots of one bench run."""

    gateways: int
    cameras: int
    robots: int
    seed: int = 0

    def __post_init__(self) -> None:
        for name, value in (("--gateways", self.gateways), ("--cameras", self.cameras)):
            if value < 1:
                raise InputError(f"{value}: must be at least 1", field=name)
        if self.robots < 1:
            raise InputError(f"{self.robots}: must be at least 1", field="--robots")
        if self.cameras < self.gateways:
            raise InputError(
                f"{self.cameras} cameras for {self.gateways} gateways: each gateway needs one",
                field="--cameras",
            )
        most = int((LANE_SPAN[1] - LANE_SPAN[0]) / LANE_GAP_M) + 1
        busiest = max(len(self.sightings(c)) for c in self.camera_names)
        if busiest > most:
            raise InputError(
                f"{busiest} robots in one camera: at most {most} fit its floor's lanes "
                "(add cameras)",
                field="--robots",
            )

    @property
    def gateway_names(self) -> list[str]:
        """`gw0`, `gw1`, ..."""
        return [f"gw{g}" for g in range(self.gateways)]

    @property
    def camera_names(self) -> list[str]:
        """`cam0`, `cam1`, ..."""
        return [f"cam{c}" for c in range(self.cameras)]

    @property
    def robot_names(self) -> list[str]:
        """`r0`, `r1`, ..."""
        return [f"r{k}" for k in range(self.robots)]

    def owner(self, camera: str) -> str:
        """The gateway that owns `camera`."""
        return f"gw{int(camera.removeprefix('cam')) % self.gateways}"

    def cameras_of(self, gateway: str) -> list[str]:
        """The cameras `gateway` owns."""
        return [c for c in self.camera_names if self.owner(c) == gateway]

    def seen_by(self, robot: str) -> list[str]:
        """The cameras that see `robot`: its first, and with several gateways the next one
        another gateway owns."""
        k = int(robot.removeprefix("r"))
        first = k % self.cameras
        if self.gateways == 1:
            return [f"cam{first}"]
        after = (f"cam{(first + step) % self.cameras}" for step in range(1, self.cameras))
        other = next(c for c in after if self.owner(c) != self.owner(f"cam{first}"))
        return [f"cam{first}", other]

    def sightings(self, camera: str) -> list[Sighting]:
        """The robots `camera` records, each in its own lane."""
        seen = {r: self.seen_by(r) for r in self.robot_names}
        mine = [(r, cams.index(camera)) for r, cams in seen.items() if camera in cams]
        lanes = _lanes(len(mine))
        return [
            Sighting(r, y, (self.lap_start(r) + 0.5 * role) % 1.0)
            for (r, role), y in zip(mine, lanes, strict=True)
        ]

    def robots_of(self, gateway: str) -> list[str]:
        """The robots any camera of `gateway` sees."""
        cams = set(self.cameras_of(gateway))
        return [r for r in self.robot_names if cams & set(self.seen_by(r))]

    def lap_start(self, robot: str) -> float:
        """Where (0..1) in its lap `robot` is when its first camera's recording starts:
        seeded per robot, so the robots' handovers do not all fall at once."""
        return random.Random(f"{self.seed}:{robot}").random()


def _lanes(count: int) -> list[float]:
    """`count` lane offsets spread over LANE_SPAN (one: the middle)."""
    if count <= 1:
        return [0.0] * count
    low, high = LANE_SPAN
    return [low + (high - low) * i / (count - 1) for i in range(count)]
