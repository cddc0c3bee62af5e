"""The gateway configuration: one TOML file, validated in full before anything starts.

Pydantic models with unknown keys forbidden and a description on every field (Frigate's
model): a typo is an error with its key path, never a silently ignored setting. Secrets
are not in the file: robots name key files (systemd credentials in production).
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from nerfoot.errors import InputError

Point = tuple[float, float]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class BundleConfig(_Section):
    """Which model bundle to load and how to run it."""

    path: Path = Field(description="nerfoot-bundle/1 folder")
    precision: Literal["int8", "fp32"] = Field(default="int8", description="model file to run")
    threads: int = Field(default=2, ge=1, le=64, description="onnxruntime intra-op threads")


class FloorConfig(_Section):
    """A camera's drivable floor: polygons in its floor frame, or a mask image."""

    polygons: list[list[Point]] = Field(
        default_factory=list, description="drivable polygons, metres, floor frame"
    )
    mask: Path | None = Field(default=None, description="mask image (PNG), nonzero = drivable")
    mask_frame: Literal["image", "floor"] = Field(
        default="image",
        description="`image`: the mask is drawn over the camera image; `floor`: it is laid "
        "on the floor frame (see mask_origin, mask_resolution)",
    )
    mask_origin: Point = Field(
        default=(0.0, 0.0), description="floor (x, y) of the mask's pixel (0, 0) centre, metres"
    )
    mask_resolution: float = Field(default=0.02, gt=0, description="metres per mask pixel")
    grid_resolution: float = Field(default=0.01, gt=0, description="planner clearance grid, m")

    @model_validator(mode="after")
    def _one_kind(self) -> FloorConfig:
        if bool(self.polygons) == (self.mask is not None):
            raise ValueError("give exactly one of `polygons` or `mask`")
        for poly in self.polygons:
            if len(poly) < 3:
                raise ValueError("a polygon needs at least 3 points")
        return self


class CameraConfig(_Section):
    """One camera: where its frames come from and what floor it watches."""

    source: str = Field(description="video file, rtsp://, http://, /dev/videoN, folder or sim:")
    kind: Literal["opencv", "folder", "sim", "synthetic"] = Field(
        default="opencv", description="camera source backend (see edge_runtime.sources)"
    )
    calibration: str = Field(description="name of this camera's calibration in the bundle")
    floor: FloorConfig = Field(description="drivable floor of this camera")
    robots: list[str] = Field(min_length=1, description="ids of the robots this camera watches")
    fps: float = Field(default=15.0, gt=0, le=120, description="frame rate cap")
    loop: bool = Field(
        default=False, description="replay a file or folder from the start at its end"
    )
    open_timeout_s: float = Field(default=5.0, gt=0, description="open timeout")
    read_timeout_s: float = Field(default=2.0, gt=0, description="read timeout")
    stall_s: float = Field(default=1.0, gt=0, description="no frame for this long = stalled")
    backoff_min_s: float = Field(default=0.5, gt=0, description="first reconnect delay")
    backoff_max_s: float = Field(default=10.0, gt=0, description="longest reconnect delay")
    options: dict[str, Any] = Field(default_factory=dict, description="backend-specific options")


class LimitsConfig(_Section):
    """Velocity and acceleration limits, applied to every command."""

    v_max: float = Field(gt=0, description="linear speed limit, m/s")
    w_max: float = Field(gt=0, description="angular speed limit, rad/s")
    a_max: float = Field(default=1.0, gt=0, description="linear acceleration limit, m/s^2")
    alpha_max: float = Field(default=3.0, gt=0, description="angular acceleration limit, rad/s^2")


class GoalConfig(_Section):
    """A goal in one camera's floor frame: waypoints, the last of which may carry a yaw."""

    camera: str = Field(description="camera whose floor frame the waypoints are in")
    waypoints: list[Point] = Field(min_length=1, description="(x, y) waypoints, metres")
    yaw: float | None = Field(default=None, description="heading at the last waypoint, radians")
    tolerance_m: float = Field(
        default=0.15, gt=0, description="a waypoint counts as reached within"
    )
    yaw_tolerance_rad: float = Field(default=0.2, gt=0, description="heading tolerance at the end")


class RobotConfig(_Section):
    """One robot: its command link, key, limits and watchdog."""

    transport: Literal["zenoh", "serial", "can"] = Field(description="drive-by-wire transport")
    options: dict[str, Any] = Field(default_factory=dict, description="transport options")
    key_file: Path = Field(description="per-robot secret key file (mode 600)")
    limits: LimitsConfig = Field(description="velocity and acceleration limits")
    watchdog_ms: int = Field(default=500, gt=0, description="the robot receiver's timeout")
    validity_ms: int = Field(default=300, gt=0, description="validity window of each command")
    goals: list[GoalConfig] = Field(
        default_factory=list, description="a goal per camera (its floor frame), from the start"
    )

    @field_validator("validity_ms")
    @classmethod
    def _validity_shorter(cls, v: int, info: ValidationInfo) -> int:
        watchdog = info.data.get("watchdog_ms")
        if watchdog is not None and v >= watchdog:
            raise ValueError(f"must be shorter than the robot's watchdog_ms ({watchdog})")
        return v


class PlannerConfig(_Section):
    """Trajectory planner parameters (see edge_runtime.planner)."""

    footprint: Literal["footprint", "box"] = Field(
        default="footprint", description="check the real footprint or its bounding box"
    )
    horizon_s: float = Field(default=1.0, gt=0, description="arc horizon, seconds")
    steps: int = Field(default=20, ge=2, description="samples along each arc")
    n_v: int = Field(default=16, ge=1, description="linear velocity samples")
    n_w: int = Field(default=16, ge=1, description="angular velocity samples")
    margin_m: float = Field(default=0.02, ge=0, description="clearance kept from forbidden floor")
    options: dict[str, Any] = Field(default_factory=dict, description="further planner options")


class SafetyConfig(_Section):
    """When to stop a robot rather than drive it."""

    frame_budget_ms: float = Field(default=200.0, gt=0, description="older frame = stale")
    track_loss_s: float = Field(default=0.5, gt=0, description="unseen this long = track lost")
    min_confidence: float = Field(default=0.5, ge=0, le=1, description="lowest mask confidence")
    inference_budget_ms: float = Field(default=80.0, gt=0, description="slower = overrun")
    tick_ms: float = Field(default=20.0, gt=0, description="supervisor check period")
    ack_timeout_ms: float = Field(
        default=500.0,
        gt=0,
        description="a robot that leaves the gateway's frames unacknowledged in its signed "
        "status this long is stopped (robot_rejects or link_delay); above the receiver's "
        "status period (100 ms) plus the round trip",
    )
    gate_m: float = Field(default=0.5, gt=0, description="tracker gate on position jumps")
    motion_window_ms: float = Field(
        default=1500.0,
        gt=0,
        description="longest window over which the footprint's motion is compared with the "
        "commands sent (motion_mismatch; turns slower than 1.2 rad per window are not "
        "judged); a motion_mismatch stop lasts this long",
    )
    motion_latency_ms: float = Field(
        default=300.0,
        ge=0,
        description="latency allowed between a command and the frames that show its effect "
        "(camera capture-to-read delay plus the link): IP cameras add 100-300 ms",
    )


class ZenohConfig(_Section):
    """The daemon's zenoh session (status, goals, e-stop requests)."""

    enabled: bool = Field(default=True, description="open a zenoh session")
    mode: Literal["peer", "client"] = Field(default="peer", description="zenoh mode")
    connect: list[str] = Field(default_factory=list, description="endpoints to connect to")
    listen: list[str] = Field(default_factory=list, description="endpoints to listen on")
    multicast_scouting: bool = Field(default=False, description="multicast scouting")
    config: Path | None = Field(
        default=None, description="zenoh JSON5 config file (TLS, access control), applied first"
    )
    operator_key_file: Path | None = Field(
        default=None,
        description="operator key file (mode 600, `nerfoot keygen --operator`): goals and "
        "e-stop releases on zenoh must be signed with it; without one both are refused",
    )


class HttpConfig(_Section):
    """Metrics, /status and the live view."""

    host: str = Field(default="127.0.0.1", description="bind address")
    port: int = Field(default=8080, ge=0, le=65535, description="port (0 = any free port)")
    live_fps: float = Field(default=5.0, gt=0, description="live view frame rate")


class EdgeConfig(_Section):
    """The whole gateway configuration file."""

    bundle: BundleConfig = Field(description="model bundle")
    cameras: dict[str, CameraConfig] = Field(min_length=1, description="cameras by name")
    robots: dict[str, RobotConfig] = Field(min_length=1, description="robots by id")
    planner: PlannerConfig = Field(default_factory=PlannerConfig, description="planner")
    safety: SafetyConfig = Field(default_factory=SafetyConfig, description="safety supervisor")
    zenoh: ZenohConfig = Field(default_factory=ZenohConfig, description="zenoh session")
    http: HttpConfig = Field(default_factory=HttpConfig, description="HTTP server")
    state_dir: Path | None = Field(
        default=None,
        description="folder of the daemon's persisted state (e-stop latches, operator "
        "counters); default $STATE_DIRECTORY (systemd), $NERFOOT_STATE_DIR, or the XDG state "
        "folder",
    )

    @model_validator(mode="after")
    def _references(self) -> EdgeConfig:
        problems = []
        for name, cam in self.cameras.items():
            problems += [
                f"cameras.{name}.robots: unknown robot {r!r}"
                for r in cam.robots
                if r not in self.robots
            ]
        for rid, robot in self.robots.items():
            problems += [
                f"robots.{rid}.goals: unknown camera {g.camera!r}"
                for g in robot.goals
                if g.camera not in self.cameras
            ]
        if problems:
            raise ValueError("; ".join(problems))
        return self


def _key_path(loc: tuple[int | str, ...]) -> str:
    return ".".join(str(p) for p in loc) or "(top)"


def config_errors(path: Path) -> tuple[EdgeConfig | None, list[str]]:
    """Parse and validate `path`; every problem as `key.path: message`, plus file checks
    (bundle folder, key files and mask images exist) that need no heavy imports."""
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        return None, [f"(file): cannot read: {exc}"]
    except tomllib.TOMLDecodeError as exc:
        return None, [f"(file): not valid TOML: {exc}"]
    try:
        config = EdgeConfig.model_validate(raw)
    except ValidationError as exc:
        return None, [f"{_key_path(e['loc'])}: {e['msg']}" for e in exc.errors()]
    base = path.parent
    errors = []
    if not (base / config.bundle.path / "bundle.json").is_file():
        errors.append(f"bundle.path: no bundle.json in {base / config.bundle.path}")
    else:
        errors += _bundle_errors(config, base / config.bundle.path)
    for rid, robot in config.robots.items():
        if not (base / robot.key_file).is_file():
            errors.append(f"robots.{rid}.key_file: no such file {base / robot.key_file}")
    if config.zenoh.config is not None and not (base / config.zenoh.config).is_file():
        errors.append(f"zenoh.config: no such file {base / config.zenoh.config}")
    for name, cam in config.cameras.items():
        if cam.floor.mask is not None and not (base / cam.floor.mask).is_file():
            errors.append(f"cameras.{name}.floor.mask: no such file {base / cam.floor.mask}")
    return config, errors


def _bundle_errors(config: EdgeConfig, root: Path) -> list[str]:
    """The bundle's own problems (format, hashes; models are not opened here) and
    calibrations the cameras name that it does not hold."""
    from nerfoot.formats.bundle import load_bundle  # noqa: PLC0415  (hashes the model files)

    try:
        bundle = load_bundle(root, precisions=(config.bundle.precision,), verify_models=False)
    except InputError as exc:
        return [f"bundle.path: {exc}"]
    known = ", ".join(sorted(bundle.cameras))
    return [
        f"cameras.{name}.calibration: {cam.calibration!r} is not in the bundle (has: {known})"
        for name, cam in config.cameras.items()
        if cam.calibration not in bundle.cameras
    ]


def resolve(config: EdgeConfig, base: Path) -> EdgeConfig:
    """The config with its relative paths made relative to `base` (the file's folder)."""
    data = config.model_dump()
    data["bundle"]["path"] = base / config.bundle.path
    for rid in config.robots:
        data["robots"][rid]["key_file"] = base / config.robots[rid].key_file
    if config.zenoh.config is not None:
        data["zenoh"]["config"] = base / config.zenoh.config
    if config.zenoh.operator_key_file is not None:
        data["zenoh"]["operator_key_file"] = base / config.zenoh.operator_key_file
    if config.state_dir is not None:
        data["state_dir"] = base / config.state_dir
    for name, cam in config.cameras.items():
        if cam.floor.mask is not None:
            data["cameras"][name]["floor"]["mask"] = base / cam.floor.mask
        if cam.kind in ("opencv", "folder") and not _is_url(cam.source):
            data["cameras"][name]["source"] = str(base / cam.source)
    return EdgeConfig.model_validate(data)


def _is_url(source: str) -> bool:
    return "://" in source or source.startswith("/dev/") or source.isdigit()


def load_config(path: str | Path) -> EdgeConfig:
    """The validated config with paths resolved, or InputError naming the first problem."""
    path = Path(path)
    config, errors = config_errors(path)
    if errors or config is None:
        key, _, msg = errors[0].partition(": ")
        raise InputError(msg, path=path, field=None if key == "(file)" else key)
    return resolve(config, path.parent)
