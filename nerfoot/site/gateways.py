"""Several gateways at the simulated site, every part a real process: the zenoh router, the
world (room, robot, its receiver, the camera streams) and one `nerfoot edge run` per
gateway, each owning some of the world's cameras and all holding the robot's key. The
robot's lease decides who commands it (docs/site.md, "Several gateways"); this stack drives
it through their views and judges, from the receiver's own setpoints, who commanded when.

`GatewaysStack(options).running()` starts everything with the robot at the first point;
`goal(i)` sends the operator-signed goal of point i to every gateway (in each camera's
floor frame, as that gateway sees it), `wait_at(i)` waits for the truth to get there,
`kill(gateway)` is a SIGKILL. `command_blocks` groups the receiver's applied velocity
commands by the session that sent them: with one robot, consecutive blocks are the lease's
holders. `drive_rounds` and `kill_holder` are the measurements (`nerfoot experiment
gateways`, tests/site/test_gateways.py).
"""

from __future__ import annotations

import itertools
import logging
import math
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from drivers import generate_key, load_key, write_key
from drivers.operator import OperatorSigner
from nerfoot.atomic import write_text
from nerfoot.net import free_port
from nerfoot.site.loop import ROBOT
from nerfoot.site.soak import scrape
from nerfoot.site.soak.processes import Gateway, Router, World, copy_logs, restart_sec
from nerfoot.site.soak.router import put_goals
from nerfoot.site.soak.world import WorldSpec

log = logging.getLogger(__name__)

_POLL_S = 0.05
NEAR_CAM1 = (1.0, -0.5, math.pi)
"""A world pose of the default room's floor that cam1 and cam2 both see, 2.8 m from cam1
and 5.2 m from cam2: cam1's view of a robot there is the better by far."""
NEAR_CAM2 = (-1.5, -0.5, math.pi)
"""... and one 3.0 m from cam2 and 4.8 m from cam1: cam2's is the better by more than the
lease's hysteresis (1.3)."""
_ARRIVAL_S = 60.0
"""The longest a 2.5 m leg may take (at 0.5 m/s, with the turn at each end: about 8 s)."""
_START_S = 60.0
"""A gateway's start, as the soak's (python, the bundle, the model, the streams), doubled:
two gateways start at once on two cores."""


class GatewaysOptions(BaseModel):
    """What a stack of several gateways runs on."""

    model_config = ConfigDict(extra="forbid")

    bundle: Path = Field(description="the bundle folder every gateway runs")
    robot: str = Field(description="'husky' or a URDF path")
    world: Path | None = Field(default=None, description="world TOML (None: default room)")
    seed: int = Field(default=0, description="seed of the world and its sensor noise")
    gateways: dict[str, list[str]] = Field(
        min_length=2, description="gateway id -> the world cameras it owns"
    )
    points_m: list[tuple[float, float, float]] = Field(
        min_length=1, description="world poses (x, y m, yaw rad): the start, then goals"
    )
    tolerance_m: float = Field(default=0.1, gt=0, description="how close a goal counts")
    lease_ms: int = Field(default=1000, gt=0, description="the receiver's lease (ms)")
    logs: Path | None = Field(default=None, description="where the logs are copied at the end")


@dataclass(frozen=True)
class Block:
    """Consecutive applied velocity commands of one gateway session."""

    session: str
    first_t: float
    last_t: float
    commands: int


@dataclass
class Setpoints:
    """The receiver's applied setpoints, (t, v, w, reason, session), as the world reports."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    rows: list[tuple[float, float, float, str, str]] = field(default_factory=list)

    def add(self, sp: list[Any]) -> None:
        """One `sp` line of the world process."""
        with self.lock:
            self.rows.append((float(sp[0]), float(sp[1]), float(sp[2]), str(sp[3]), str(sp[4])))

    def since(self, t: float) -> list[tuple[float, float, float, str, str]]:
        """The setpoints applied after `t` (monotonic s)."""
        with self.lock:
            return [r for r in self.rows if r[0] > t]


def command_blocks(rows: list[tuple[float, float, float, str, str]]) -> list[Block]:
    """The applied velocity commands grouped into runs of one session, in order."""
    blocks: list[Block] = []
    for t, _, _, reason, session in rows:
        if reason != "command":
            continue
        if blocks and blocks[-1].session == session:
            last = blocks[-1]
            blocks[-1] = Block(session, last.first_t, t, last.commands + 1)
        else:
            blocks.append(Block(session, t, t, 1))
    return blocks


def handover_gaps_s(blocks: list[Block]) -> list[float]:
    """Between consecutive blocks: from the last command of one holder to the first of the
    next (how long the robot went without a valid command at each handover)."""
    return [b.first_t - a.last_t for a, b in itertools.pairwise(blocks)]


class GatewaysStack:
    """The processes of one site of several gateways, and the robot's goals."""

    def __init__(self, options: GatewaysOptions) -> None:
        self.options = options
        self.setpoints = Setpoints()
        self.gateways: dict[str, Gateway] = {}
        self.ports: dict[str, int] = {}
        self.points: dict[str, list[list[float]]] = {}
        """camera -> the options' points in that camera's floor frame (its gateway's view)"""

    @contextmanager
    def running(self) -> Iterator[GatewaysStack]:
        """Everything up, the robot at the first point and tracked; all stopped on exit."""
        options = self.options
        with tempfile.TemporaryDirectory(prefix="nerfoot-gateways-") as tmp, ExitStack() as stack:
            folder = Path(tmp)
            stack.callback(
                copy_logs, folder, self.options.logs
            )  # last on exit: every process ended
            self.router = Router(f"tcp/127.0.0.1:{free_port()}", folder / "router.log")
            self.router.start()
            stack.callback(self.router.stop)
            operator_key = folder / "operator.key"
            write_key(operator_key, generate_key())
            self.signer = OperatorSigner(load_key(operator_key), ROBOT)
            cameras = list(dict.fromkeys(c for cams in options.gateways.values() for c in cams))
            spec = WorldSpec(
                bundle=options.bundle,
                robot=options.robot,
                world=options.world,
                seed=options.seed,
                cameras=cameras,
                router=self.router.endpoint,
                folder=folder,
                http_port=free_port(),
                operator_key=operator_key,
                gap_m=0.5,
                leg_m=2.0,
                gateways=options.gateways,
                points_m=options.points_m,
                lease_ms=options.lease_ms,
            )
            spec_path = folder / "world.json"
            write_text(spec_path, spec.model_dump_json())
            self.world = World(spec_path, folder / "world.log", self.setpoints.add)
            stack.callback(self.world.stop)
            ready = self.world.ready["ready"]
            self.ports = {g: int(p) for g, p in ready["http_ports"].items()}
            self.points = ready["points"]
            self.world.ask(op="place", pose=list(options.points_m[0]))
            for name, config in ready["configs"].items():
                gateway = Gateway(Path(config), folder / f"{name}.log", restart_sec(), None)
                gateway.start()
                stack.callback(gateway.stop)
                self.gateways[name] = gateway
            self._wait_tracked(_START_S)
            yield self

    def status(self, gateway: str) -> dict[str, Any] | None:
        """The gateway's /status entry of the robot (None while it is down)."""
        return scrape.robot_status(self.ports[gateway], ROBOT)

    def _wait_tracked(self, timeout_s: float) -> None:
        """Until every gateway whose camera sees the first point tracks the robot."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            states = [self.status(g) for g in self.gateways]
            if all(s is not None and s["tracked"] for s in states):
                return
            time.sleep(_POLL_S)
        raise TimeoutError(f"the gateways did not all track the robot within {timeout_s} s")

    def sessions(self) -> dict[str, str]:
        """gateway -> the session (hex) its link to the robot signs with, by its /status."""
        out = {}
        for name in self.gateways:
            status = self.status(name)
            if status is not None and status.get("lease", {}).get("session"):
                out[name] = status["lease"]["session"]
        return out

    def goal(self, index: int) -> None:
        """Send point `index` as a goal to every gateway, in each camera's floor frame."""
        frames = []
        for cameras in self.options.gateways.values():
            for cam in cameras:
                x, y, _ = self.points[cam][index]
                goal = {
                    "camera": cam,
                    "waypoints": [[x, y]],
                    "tolerance_m": self.options.tolerance_m,
                }
                frames.append(self.signer.sign_goal(goal))
        put_goals(self.router.endpoint, ROBOT, frames)

    def truth(self) -> dict[str, Any]:
        """The world's judge: the robot's true pose, collisions, clearance."""
        return self.world.ask(op="truth")

    def wait_at(self, index: int, timeout_s: float) -> bool:
        """Whether the robot's true position came within the goal tolerance (plus the
        estimate's few centimetres) of point `index` within `timeout_s`."""
        x, y, _ = self.options.points_m[index]
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            px, py, _ = self.truth()["pose"]
            if math.hypot(px - x, py - y) <= self.options.tolerance_m + 0.05:
                return True
            time.sleep(_POLL_S * 4)
        return False

    def kill(self, gateway: str) -> float:
        """SIGKILL the gateway's process (its supervisor restarts it after RestartSec);
        returns when (monotonic s)."""
        self.gateways[gateway].kill()
        return time.monotonic()


def drive_rounds(stack: GatewaysStack, rounds: int) -> dict[str, Any]:
    """Drive from the first point to the second and back, `rounds` times, and judge it:
    the commanding gateways in order, the time without a valid command at each handover,
    contact, and the receiver's own counts of the lease."""
    start = time.monotonic()
    legs = []
    for _ in range(rounds):
        for index in (1, 0):
            stack.goal(index)
            legs.append(stack.wait_at(index, _ARRIVAL_S))
    names = {session: gateway for gateway, session in stack.sessions().items()}
    blocks = command_blocks(stack.setpoints.since(start))
    truth = stack.truth()
    return {
        "legs_reached": sum(legs),
        "legs": len(legs),
        "holders": [names.get(b.session, b.session) for b in blocks],
        "handover_gaps_ms": [round(g * 1e3, 1) for g in handover_gaps_s(blocks)],
        "collisions": truth["collisions"],
        "receiver": truth["receiver"],
    }


def kill_holder(stack: GatewaysStack, settle_s: float = 2.0) -> dict[str, Any]:
    """Send the second point as the goal, SIGKILL whichever gateway commands the robot
    `settle_s` later, and judge what follows: when and why the robot stopped, and when and
    by whom it was commanded again."""
    stack.goal(1)
    time.sleep(settle_s)
    blocks = command_blocks(stack.setpoints.since(time.monotonic() - settle_s))
    if not blocks:
        raise RuntimeError("no gateway drove towards the goal")
    names = {session: gateway for gateway, session in stack.sessions().items()}
    holder = names[blocks[-1].session]
    killed = stack.kill(holder)
    time.sleep(stack.options.lease_ms / 1e3 + 4.0)
    after = stack.setpoints.since(killed)
    stop = next((r for r in after if r[1] == 0.0 and r[2] == 0.0), None)
    taken = command_blocks(after)
    return {
        "killed": holder,
        "stop_after_ms": None if stop is None else round((stop[0] - killed) * 1e3, 1),
        "stop_reason": None if stop is None else stop[3],
        "taken_by": names.get(taken[0].session, taken[0].session) if taken else None,
        "taken_after_ms": round((taken[0].first_t - killed) * 1e3, 1) if taken else None,
    }
