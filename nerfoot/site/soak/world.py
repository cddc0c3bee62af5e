"""The simulated room as a process of its own: `python -m nerfoot.site.soak.world SPEC`.

It loads the world with one robot, writes the config of each gateway (`site_config`, every
camera an MJPEG stream of this process; with several gateways, each owns some cameras and
all share the robot's key), and runs a `SimSite` that follows the clock, the robot's
`drivers.Receiver` as a zenoh client of the site's router (its state file in the spec's
state dir, so a restart keeps its counter), and the camera streams. Commands come as JSON
lines on stdin (`WorldCommand`); what happens goes out as JSON lines on stdout: every
applied setpoint `{"sp": [t, v, w, reason, session]}` (monotonic seconds, one clock on one
host; the session, in hex, of the gateway that commanded it),
and the replies `{"reply": ...}`. The patrol's goals carry no heading (the gateway's
default tolerance): turning to a heading in place next to a wall is the closed-loop
experiment's work, a patrol only needs the robot to drive.
"""

from __future__ import annotations

import json
import logging
import sys
import threading
import time
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from drivers import Receiver, Setpoint, load_key
from edge_runtime.config import EdgeConfig
from edge_runtime.sources.noise import DEFAULT_SIGMA, ReadNoise
from nerfoot.formats.bundle import Bundle, load_bundle
from nerfoot.formats.tomlfile import write_toml
from nerfoot.geometry import Pose2D, invert
from nerfoot.net import free_port
from nerfoot.sim.drive import DriveConfig, SimSite, SiteRobot
from nerfoot.sim.world import SimWorld, transform_pose
from nerfoot.site.config import SitePlan, site_config
from nerfoot.site.frames import carried, true_calibration
from nerfoot.site.loop import ROBOT, Route
from nerfoot.site.soak.mjpeg import MjpegServer, Picture
from nerfoot.site.soak.routes import patrol_routes

log = logging.getLogger(__name__)

CAMERA_FAULTS = ("frozen", "disconnected", "black", "garbage", "occluded")
"""Faults this process makes in a camera's pictures."""
_AWAY = Pose2D(1e3, 1e3, 0.0)
"""Where the robot is put to render the empty room (far outside every view)."""
_TRUTH_PERIOD_S = 0.1
"""How often the true footprint is checked against the floor."""


class WorldSpec(BaseModel):
    """What the world process runs (a JSON file the harness writes)."""

    model_config = ConfigDict(extra="forbid")

    bundle: Path = Field(description="the bundle folder the gateway runs (a link to it)")
    bundle_public_key: Path | None = Field(
        default=None, description="the key the gateway verifies bundles with (None: unsigned)"
    )
    robot: str = Field(description="'husky' or a URDF path")
    world: Path | None = Field(default=None, description="world TOML (None: the default room)")
    seed: int = Field(default=0, description="seed of the world and the sensor noise")
    cameras: list[str] = Field(min_length=1, description="world cameras the gateway watches")
    router: str = Field(description="the zenoh router's endpoint, tcp/127.0.0.1:PORT")
    folder: Path = Field(description="where keys, masks, the config and state files go")
    http_port: int = Field(description="the gateway's /status and /metrics port")
    operator_key: Path = Field(description="the operator key file the gateway verifies")
    gap_m: float = Field(gt=0, description="patrol ends' clearance from walls and furniture")
    leg_m: float = Field(gt=0, description="longest patrol leg, m")
    margin_m: float | None = Field(
        default=None, ge=0, description="the gateway planner's margin, m (None: its default)"
    )
    gateways: dict[str, list[str]] = Field(
        default_factory=dict,
        description="gateway id -> the cameras it owns, for a site of several gateways (each "
        "camera in `cameras`); empty: one gateway, id `gateway`, owning every camera",
    )
    points_m: list[tuple[float, float, float]] = Field(
        default_factory=list,
        description="world poses (x, y m, yaw rad) the harness sends as goals: the ready "
        "message gives each in every camera's floor frame as the gateways see it",
    )
    lease_ms: int = Field(default=1000, gt=0, description="the receiver's lease (ms)")

    @model_validator(mode="after")
    def _owned_cameras_are_streamed(self) -> WorldSpec:
        """Every camera a gateway owns is one of the streamed `cameras`."""
        for gateway, cameras in self.gateways.items():
            if not cameras or set(cameras) - set(self.cameras):
                raise ValueError(f"gateways.{gateway}: cameras must be among {self.cameras}")
        return self

    def owners(self) -> dict[str, list[str]]:
        """gateway id -> its cameras (one gateway, `gateway`, owning all where not given)."""
        return self.gateways or {"gateway": list(self.cameras)}


class WorldCommand(BaseModel):
    """One stdin line: `fault` on/off on `camera`, `place` the robot at a route's start (or
    at the world pose `pose`), `restart` the receiver, or `truth` (the judge's report)."""

    model_config = ConfigDict(extra="forbid")

    op: Literal["fault", "place", "restart", "truth"] = Field(description="what to do")
    kind: str | None = Field(default=None, description="the camera fault (CAMERA_FAULTS)")
    camera: str | None = Field(default=None, description="the camera of a fault")
    on: bool = Field(default=True, description="start (True) or end (False) the fault")
    route: int = Field(default=0, description="the route whose start `place` carries it to")
    pose: tuple[float, float, float] | None = Field(
        default=None, description="the world pose (x, y m, yaw rad) `place` carries it to"
    )


class WorldProcess:
    """The world, its judge, the receiver and the camera streams of one `WorldSpec`."""

    def __init__(self, spec: WorldSpec) -> None:
        self.spec = spec
        self.world = SimWorld.load(spec.world, robots={ROBOT: spec.robot}, seed=spec.seed)
        self.faults: dict[str, set[str]] = {kind: set() for kind in CAMERA_FAULTS}
        self._noise = ReadNoise(DEFAULT_SIGMA, spec.seed)
        self._render_lock = threading.Lock()
        self._last: dict[str, Picture] = {}
        self._empty = {cam: self._render_empty(cam) for cam in spec.cameras}
        self._out_lock = threading.Lock()
        self._garbage = np.random.default_rng(spec.seed)
        fps = {cam: self.world.config.camera(cam).fps for cam in spec.cameras}
        self.streams = MjpegServer(fps, self._picture).start()
        bundle = load_bundle(spec.bundle)
        self.configs: dict[str, Path] = {}
        self.http_ports: dict[str, int] = {}
        key_files: dict[str, Path] | None = None
        raws = []
        for gateway, cameras in spec.owners().items():
            port = spec.http_port if not self.configs else free_port()
            raw = self._gateway_config(bundle, gateway, cameras, port, key_files)
            key_files = {ROBOT: Path(raw["robots"][ROBOT]["key_file"])}
            path = spec.folder / ("edge.toml" if not spec.gateways else f"edge-{gateway}.toml")
            write_toml(path, raw)
            self.configs[gateway], self.http_ports[gateway] = path, port
            raws.append(raw)
        self.config_path = next(iter(self.configs.values()))
        self.config = EdgeConfig.model_validate(raws[0])
        self.robot_config = self.config.robots[ROBOT]
        self.points = {
            cam: [
                carried(
                    transform_pose(invert(self.world.T_world_floor(cam)), Pose2D(*p)),
                    true_calibration(self.world, cam),
                    bundle.camera(cam),
                )
                for p in spec.points_m
            ]
            for cam in spec.cameras
        }
        """camera -> the spec's points in that camera's floor frame, as its gateway sees it"""
        self.routes: list[Route] = patrol_routes(
            self.world, spec.cameras[0], ROBOT, spec.gap_m, spec.leg_m
        )
        start = self._to_world(self.routes[0].camera, self.routes[0].start)
        self.world.set_robot_pose(ROBOT, start)
        drive = DriveConfig.of(self.robot_config.limits)
        self.site = SimSite(
            self.world.config,
            {ROBOT: SiteRobot(self.world.robot_model(ROBOT), drive, start)},
            start_s=time.monotonic(),
        )
        self._follow = self.site.following_the_clock()
        self._follow.__enter__()
        self.receiver = self._receiver()
        self.max_off_floor_m2 = 0.0
        self.watchdog_stops = 0
        self._stop = threading.Event()
        self._judge = threading.Thread(target=self._judge_floor, daemon=True)
        self._judge.start()

    def _gateway_config(
        self,
        bundle: Bundle,
        gateway: str,
        cameras: list[str],
        http_port: int,
        key_files: dict[str, Path] | None,
    ) -> dict[str, Any]:
        """One gateway's config: its cameras as this process's streams, on the router."""
        spec = self.spec
        plan = SitePlan(
            {ROBOT: tuple(cameras)},
            sources={c: {"source": self.streams.url(c), "kind": "opencv"} for c in cameras},
            margin_m=spec.margin_m,
        )
        link = {"mode": "client", "connect": [spec.router]}
        extra = {
            "zenoh": {
                "enabled": True,
                "mode": "client",
                "connect": [spec.router],
                "operator_key_file": str(spec.operator_key),
                "gateway_id": gateway,
            },
            "state_dir": str(spec.folder / f"{gateway}-state"),
        }
        raw = site_config(
            self.world,
            bundle,
            plan,
            spec.folder,
            {ROBOT: link},
            http_port=http_port,
            extra=extra,
            key_files=key_files,
        )
        raw["bundle"]["path"] = str(spec.bundle)  # the link itself: reloads follow it
        if spec.bundle_public_key is not None:
            raw["bundle"]["public_key"] = str(spec.bundle_public_key)
        return raw

    def _to_world(self, camera: str, pose: Pose2D) -> Pose2D:
        return transform_pose(self.world.T_world_floor(camera), pose)

    def _receiver(self) -> Receiver:
        """The robot's receiver on the router, its state in the spec's folder."""
        site_output = self.site.output(ROBOT)

        def apply(sp: Setpoint) -> None:
            site_output.apply(sp)
            if sp.reason == "watchdog":
                self.watchdog_stops += 1
            self.emit({"sp": [sp.t, sp.v, sp.w, sp.reason, f"{sp.session:08x}"]})

        return Receiver(
            "zenoh",
            ROBOT,
            load_key(self.robot_config.key_file),
            options={"mode": "client", "connect": [self.spec.router]},
            timeout_s=self.robot_config.watchdog_ms / 1e3,
            lease_s=self.spec.lease_ms / 1e3,
            output=apply,
            state_path=self.spec.folder / "receiver-state.json",
        ).start()

    def _render_empty(self, camera: str) -> Picture:
        """The room without the robot (what an occluded robot's pixels are replaced by)."""
        pose = self.world.robot_pose(ROBOT)
        self.world.set_robot_pose(ROBOT, _AWAY)
        empty = np.asarray(self.world.render(camera), dtype=np.uint8)
        self.world.set_robot_pose(ROBOT, pose)
        return empty

    def _picture(self, camera: str) -> Picture:
        """The camera's next picture, with its fault applied (the streams' frame source)."""
        if camera in self.faults["frozen"] and camera in self._last:
            return self._last[camera]
        if camera in self.faults["black"]:
            picture = np.zeros_like(self._empty[camera])
        elif camera in self.faults["garbage"]:
            picture = self._garbage.integers(0, 256, self._empty[camera].shape, dtype=np.uint8)
        elif camera in self.faults["occluded"]:
            picture = self._empty[camera]
        else:
            with self._render_lock:
                self.world.set_robot_pose(ROBOT, self.site.poses()[ROBOT])
                picture = np.asarray(self.world.render(camera), dtype=np.uint8)
        picture = self._noise.apply(picture)
        self._last[camera] = picture
        return picture

    def _judge_floor(self) -> None:
        """Keep the largest area of the true footprint outside the room's free floor."""
        free = self.world.free_space()
        footprint = self.world.robot_footprint(ROBOT)
        from shapely.geometry import Polygon  # noqa: PLC0415

        while not self._stop.wait(_TRUTH_PERIOD_S):
            shape = Polygon(footprint.at(self.site.poses()[ROBOT]))
            self.max_off_floor_m2 = max(self.max_off_floor_m2, shape.difference(free).area)

    def emit(self, message: dict[str, Any]) -> None:
        """One JSON line on stdout (thread-safe)."""
        line = json.dumps(message)
        with self._out_lock:
            sys.stdout.write(line + "\n")
            sys.stdout.flush()

    def handle(self, command: WorldCommand) -> dict[str, Any]:
        """Do what `command` says; its reply."""
        if command.op == "fault":
            if command.kind not in self.faults or command.camera not in self.spec.cameras:
                raise ValueError(f"no fault {command.kind!r} on camera {command.camera!r}")
            held = self.faults[command.kind]
            (held.add if command.on else held.discard)(command.camera)
            if command.kind == "disconnected":
                (
                    self.streams.disconnected.add
                    if command.on
                    else self.streams.disconnected.discard
                )(command.camera)
            return {"fault": command.kind, "on": command.on}
        if command.op == "place":
            if command.pose is not None:
                self.site.place(ROBOT, Pose2D(*command.pose))
                return {"placed": list(command.pose)}
            route = self.routes[command.route % len(self.routes)]
            self.site.place(ROBOT, self._to_world(route.camera, route.start))
            return {"placed": command.route}
        if command.op == "restart":
            self.receiver.close()
            self.receiver = self._receiver()
            return {"restarted": time.monotonic()}
        report = self.site.report(ROBOT)
        pose = self.site.poses()[ROBOT]
        return {
            "pose": [pose.x, pose.y, pose.yaw],
            "collisions": len(report.collisions),
            "min_clearance_m": report.min_clearance_m,
            "max_off_floor_m2": self.max_off_floor_m2,
            "watchdog_stops": self.watchdog_stops,
            "receiver": {
                "lease_grants": self.receiver.stats.lease_grants,
                "lease_releases": self.receiver.stats.lease_releases,
                "lease_expiries": self.receiver.stats.lease_expiries,
                "rejected": dict(self.receiver.stats.rejected),
            },
        }

    def close(self) -> None:
        """Stop everything."""
        self._stop.set()
        self.receiver.close()
        self.streams.close()
        self._follow.__exit__(None, None, None)
        self.site.close()
        self.world.close()


def main(argv: list[str]) -> int:
    """Run the world of the spec file `argv[0]` until stdin closes."""
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr)
    logging.getLogger("nerfoot.sim.drive").setLevel(logging.INFO)  # each collision's time, pose
    spec = WorldSpec.model_validate_json(Path(argv[0]).read_text())
    world = WorldProcess(spec)
    try:
        world.emit(
            {
                "ready": {
                    "config": str(world.config_path),
                    "configs": {g: str(path) for g, path in world.configs.items()},
                    "http_ports": world.http_ports,
                    "points": {
                        cam: [[p.x, p.y, p.yaw] for p in points]
                        for cam, points in world.points.items()
                    },
                    "routes": [
                        {"camera": r.camera, "waypoints": [[r.goal.x, r.goal.y]]}
                        for r in world.routes
                    ],
                }
            }
        )
        for line in sys.stdin:
            if not line.strip():
                continue
            try:
                reply = world.handle(WorldCommand.model_validate_json(line))
            except (ValueError, KeyError) as exc:
                reply = {"error": str(exc)}
            world.emit({"reply": reply})
    finally:
        world.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
