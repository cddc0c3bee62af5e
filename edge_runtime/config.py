"""The gateway configuration: one TOML file, validated in full before anything starts.

Pydantic models with unknown keys forbidden and a description on every field (Frigate's
model): a typo is an error with its key path, never a silently ignored setting. Secrets
are not in the file: robots name key files (systemd credentials in production).

A config that validates must also work: non-finite numbers, a validity window the drivers
refuse, limits a transport cannot carry, transport options its backend refuses and key
files `drivers.load_key` refuses are all errors here, with their key paths, rather than a
daemon whose every send (stops included) raises at run time.
"""

from __future__ import annotations

import os
import re
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from drivers.errors import DriverError
from drivers.messages import Limits
from drivers.transport import ROBOT_ID, Role, check_robot_id, parse_options, transport_class
from nerfoot.errors import InputError
from nerfoot.formats.site import SITE_FILE

Point = tuple[float, float]

VALIDITY_MS_MAX = Limits().validity_ms_max
"""the longest validity window the drivers let a gateway grant (drivers.Limits)"""
WIRE_SPEED_MAX = float(np.finfo(np.float32).max)
"""the wire frame (zenoh, serial) carries v and w as float32"""
_PROBLEMS = "cross_checks"
CREDENTIAL = "credential:"
"""prefix of a key file that is a systemd credential, by name: `credential:husky1.key`"""
_CREDENTIAL_NAME = re.compile(r"[A-Za-z0-9_.@-]+")


def _credential_path(value: Any) -> Any:
    """`credential:NAME` as the file NAME in `$CREDENTIALS_DIRECTORY` (what systemd's
    LoadCredential= provides), so a unit can be renamed or templated without editing the
    config; anything else unchanged."""
    if not (isinstance(value, str) and value.startswith(CREDENTIAL)):
        return value
    name = value.removeprefix(CREDENTIAL)
    if not _CREDENTIAL_NAME.fullmatch(name) or name in (".", ".."):
        raise ValueError(f"{value!r}: a credential name is letters, digits and _ . @ -")
    folder = os.environ.get("CREDENTIALS_DIRECTORY")
    if not folder:
        raise ValueError(
            f"{value!r} needs $CREDENTIALS_DIRECTORY (set by systemd's LoadCredential=)"
        )
    return Path(folder) / name


KeyFile = Annotated[Path, BeforeValidator(_credential_path)]
"""a key file path, or `credential:NAME` for a systemd credential"""


class _Section(BaseModel):
    # no inf or NaN anywhere: a limit of inf clamps nothing, a NaN compares false everywhere
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class BundleConfig(_Section):
    """Which model bundle to load and how to run it."""

    path: Path = Field(description="nerfoot-bundle folder")
    precision: Literal["int8", "fp32"] = Field(default="int8", description="model file to run")
    threads: int = Field(default=2, ge=1, le=64, description="onnxruntime intra-op threads")
    public_key: Path | None = Field(
        default=None,
        description="trusted Ed25519 public key (`nerfoot bundle keygen` writes KEY.pub): when "
        "set, a bundle without bundle.sig by this key, or changed since it was signed, is "
        "refused (bundle_invalid, robots kept stopped)",
    )


class CropsConfig(_Section):
    """Where the bundle's crop model (`model.roi`) runs: a window around each tracked robot,
    at the camera's own resolution (docs/edge.md, Crops)."""

    enabled: bool = Field(
        default=False,
        description="segment tracked robots in windows with the crop model, where the "
        "bundle has one (false: the full-frame model on every frame). Off by default: the "
        "trained crop model measured worse in the simulated room than the full-frame one "
        "(docs/edge.md, Crops); turn it on where `nerfoot eval segmenter` on the site's own "
        "images shows its `crops` figures better",
    )
    full_frame_every: int = Field(
        default=15,
        ge=1,
        description="frames between full-frame checks while every robot of a camera is "
        "tracked (a robot entering, a track gone wrong); a robot without a confirmed track "
        "makes every frame a full frame",
    )
    slack_m: float = Field(
        default=0.1,
        ge=0,
        description="how far from its track's prediction a robot may be, m: the window "
        "holds the robot at that offset along each floor axis",
    )
    slack_s: float = Field(
        default=0.2,
        ge=0,
        description="seconds of the robot's speed added to `slack_m` (with the time since "
        "it was last seen): a faster robot gets a wider window",
    )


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
    pose_error_px: float | None = Field(
        default=None,
        ge=0,
        description="how far (image pixels) this camera may see the robot from where it "
        "stands: the floor keeps that much more clearance, more of it far from the camera; "
        "None: the bundle's measurement of the calibration (cameras.<calibration>."
        "pose_error_px), else edge_runtime.robot_planners.UNMEASURED_POSE_ERROR_PX",
    )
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
    v_min: float = Field(
        default=0.0,
        le=0,
        description="reverse speed limit, m/s (negative: the planner may back the robot out "
        "of a corner; 0 = never reverse); its magnitude at most v_max",
    )

    @model_validator(mode="after")
    def _reverse_within_v_max(self) -> LimitsConfig:
        if -self.v_min > self.v_max:
            raise ValueError(f"v_min {self.v_min} is faster than v_max {self.v_max} in reverse")
        return self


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
    key_file: KeyFile = Field(
        description="per-robot secret key file (mode 600), or credential:NAME for a systemd "
        "credential in $CREDENTIALS_DIRECTORY"
    )
    limits: LimitsConfig = Field(description="velocity and acceleration limits")
    watchdog_ms: int = Field(
        default=500,
        gt=0,
        le=10_000,
        description="the robot receiver's timeout (drivers.Receiver accepts up to 10 s)",
    )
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
        if v > VALIDITY_MS_MAX:
            raise ValueError(
                f"must be at most {VALIDITY_MS_MAX} (drivers.Limits.validity_ms_max): the "
                "drivers refuse to send a longer window, stops included"
            )
        return v


class PlannerConfig(_Section):
    """Trajectory planner parameters (see edge_runtime.planner)."""

    footprint: Literal["footprint", "box"] = Field(
        default="footprint", description="check the real footprint or its bounding box"
    )
    horizon_s: float = Field(default=1.0, gt=0, description="arc horizon, seconds")
    steps: int = Field(default=20, ge=3, description="samples along each arc (the planner needs 3)")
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
    confirm_frames: int = Field(
        default=3,
        ge=1,
        description="a new track drives the robot only after this many agreeing frames in a "
        "row (tentative_track until then); a stale_frame stop makes the track tentative "
        "again, so every camera reconnect is confirmed afresh",
    )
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
    """The daemon's zenoh session (status, goals, e-stop requests, bundle reloads)."""

    enabled: bool = Field(default=True, description="open a zenoh session")
    mode: Literal["peer", "client"] = Field(default="peer", description="zenoh mode")
    connect: list[str] = Field(default_factory=list, description="endpoints to connect to")
    listen: list[str] = Field(default_factory=list, description="endpoints to listen on")
    multicast_scouting: bool = Field(default=False, description="multicast scouting")
    config: Path | None = Field(
        default=None, description="zenoh JSON5 config file (TLS, access control), applied first"
    )
    operator_key_file: KeyFile | None = Field(
        default=None,
        description="operator key file (mode 600, `nerfoot keygen --operator`) or "
        "credential:NAME: goals, e-stop releases and bundle reloads on zenoh must be signed "
        "with it; without one all three are refused",
    )
    gateway_id: str = Field(
        default="gateway",
        pattern=f"^{ROBOT_ID.pattern}$",
        description="this gateway's id on zenoh, 1 to 32 letters, digits, '-' or '_' (one per "
        "site): `nerfoot edge reload --gateway ID` reaches it at nerfoot/gateway/<ID>/reload",
    )


class LeaseConfig(_Section):
    """Which of several gateways that see a robot commands it (docs/site.md, "Several
    gateways"). The robot's lease makes sure at most one does; these settings decide which
    one should, from the views the gateways publish on zenoh."""

    hysteresis: float = Field(
        default=1.3,
        ge=1.0,
        description="the holder hands the robot over when another gateway's view score "
        "(mask confidence x footprint pixels, as between one gateway's cameras) is this many "
        "times its own: the cameras' own handover rule, so control does not flap",
    )
    hold_ms: float = Field(
        default=300.0,
        ge=0,
        description="... for this long in a row before the holder releases (three frames "
        "at 10 fps: one good frame of the other camera is no reason); also how long a "
        "gateway that released waits before it claims again",
    )
    view_timeout_ms: float = Field(
        default=500.0,
        gt=0,
        description="a peer's published view older than this counts as none (the track "
        "loss time: a gateway that stopped publishing has stopped seeing)",
    )
    publish_ms: float = Field(
        default=100.0, gt=0, description="how often this gateway publishes its views"
    )
    heartbeat_ms: float = Field(
        default=100.0,
        gt=0,
        description="a gateway on standby sends the robot a signed heartbeat this often, so "
        "its link is acknowledged and it can take over without a stop first",
    )


class HttpConfig(_Section):
    """Metrics, /status and the live view."""

    host: str = Field(default="127.0.0.1", description="bind address")
    port: int = Field(default=8080, ge=0, le=65535, description="port (0 = any free port)")
    live_fps: float = Field(default=5.0, gt=0, description="live view frame rate")
    token_file: KeyFile | None = Field(
        default=None,
        description="bearer token file (mode 600, 64 hex digits: `nerfoot keygen --out FILE`) "
        "or credential:NAME; "
        "when set, every page needs `Authorization: Bearer <token>`, the `nerfoot_token` "
        "cookie or `?token=` once (which sets the cookie)",
    )
    max_live_clients: int = Field(
        default=4,
        ge=1,
        description="live-view renders served at once, more get 503: each stream draws and "
        "encodes a frame at live_fps (6.5 ms of CPU at 640x480, measured), so 4 at 5 fps take "
        "13 % of one core, about what one 15 fps camera's control path takes",
    )


class EdgeConfig(_Section):
    """The whole gateway configuration file."""

    bundle: BundleConfig = Field(description="model bundle")
    cameras: dict[str, CameraConfig] = Field(min_length=1, description="cameras by name")
    robots: dict[str, RobotConfig] = Field(min_length=1, description="robots by id")
    planner: PlannerConfig = Field(default_factory=PlannerConfig, description="planner")
    safety: SafetyConfig = Field(default_factory=SafetyConfig, description="safety supervisor")
    zenoh: ZenohConfig = Field(default_factory=ZenohConfig, description="zenoh session")
    http: HttpConfig = Field(default_factory=HttpConfig, description="HTTP server")
    lease: LeaseConfig = Field(
        default_factory=LeaseConfig, description="several gateways seeing one robot"
    )
    crops: CropsConfig = Field(
        default_factory=CropsConfig, description="the crop model around tracked robots"
    )
    state_dir: Path | None = Field(
        default=None,
        description="folder of the daemon's persisted state (e-stop latches, operator "
        "counters); default $STATE_DIRECTORY (systemd), $NERFOOT_STATE_DIR, or the XDG state "
        "folder",
    )
    site: Path | None = Field(
        default=None,
        description="site file (nerfoot-site/1, `nerfoot site register`): goals given in the "
        "site frame are carried into each camera's floor frame through it, and /status gives "
        "each robot's site pose; unset: site.toml beside this file where there is one",
    )
    track_log: Path | None = Field(
        default=None,
        description="JSON lines file the daemon appends every accepted pose fit to (t, "
        "camera, robot, x, y, yaw, confidence: docs/site.md), for `nerfoot site register`; "
        "unset: none written. About 100 bytes a robot a camera a frame (20 MB an hour for "
        "one robot in two 15 fps cameras): turn it on for a registration drive",
    )

    @model_validator(mode="after")
    def _cross_checks(self) -> EdgeConfig:
        """References between sections, and each robot's settings against what its
        transport can do; each problem as `key.path: message` (see `config_errors`)."""
        problems = []
        from edge_runtime.sources.base import option_error  # noqa: PLC0415  (imports this)

        for name, cam in self.cameras.items():
            problems += [
                f"cameras.{name}.robots: unknown robot {r!r}"
                for r in cam.robots
                if r not in self.robots
            ]
            if (error := option_error(cam)) is not None:
                problems += [f"cameras.{name}.options.{m}" for m in _messages(error)]
        for rid, robot in self.robots.items():
            problems += [
                f"robots.{rid}.goals: unknown camera {g.camera!r}"
                for g in robot.goals
                if g.camera not in self.cameras
            ]
            problems += _robot_problems(rid, robot)
        if problems:
            raise PydanticCustomError(
                _PROBLEMS, "{summary}", {"summary": "; ".join(problems), "problems": problems}
            )
        return self


def _robot_problems(rid: str, robot: RobotConfig) -> list[str]:
    """What would make opening or sending to robot `rid` fail: an id the drivers refuse,
    options its transport's own model refuses, limits its encoding cannot carry."""
    problems = []
    try:
        check_robot_id(rid)
    except DriverError as exc:
        problems.append(f"robots.{rid}: {exc}")
    try:
        # the backend's constructor validates its options (and opens nothing)
        transport_class(robot.transport)(rid, Role.GATEWAY, robot.options)
    except DriverError as exc:
        problems.append(f"robots.{rid}.options: {exc}")
    else:
        problems += _can_problems(rid, robot)
    cap = _speed_cap(robot.transport)
    for name in ("v_max", "w_max"):
        value = getattr(robot.limits, name)
        if value > cap:
            problems.append(
                f"robots.{rid}.limits.{name}: {value} is more than the {robot.transport} "
                f"transport carries ({cap:g})"
            )
    return problems


def _can_problems(rid: str, robot: RobotConfig) -> list[str]:
    """A python-can interface name python-can does not know: the link would never open
    (the daemon retries it for ever, the robot stopped)."""
    if robot.transport != "can":
        return []
    from can.interfaces import VALID_INTERFACES  # noqa: PLC0415  (python-can, CAN only)

    from drivers.can.transport import CanOptions  # noqa: PLC0415

    interface = parse_options(CanOptions, "can", robot.options).interface
    if interface in VALID_INTERFACES:
        return []
    known = ", ".join(sorted(VALID_INTERFACES))
    return [f"robots.{rid}.options.interface: python-can has no {interface!r} (has: {known})"]


def _speed_cap(transport: str) -> float:
    """The largest |v| (m/s) and |w| (rad/s) a transport's encoding carries."""
    if transport == "can":
        from drivers.can.codec import VELOCITY_MAX  # noqa: PLC0415  (cantools, CAN only)

        return VELOCITY_MAX
    return WIRE_SPEED_MAX


def _key_path(loc: tuple[int | str, ...]) -> str:
    return ".".join(str(p) for p in loc) or "(top)"


def _messages(exc: ValidationError) -> list[str]:
    """Every error of a validation as `key.path: message`; the cross-checks' problems,
    which carry their own key paths, one per line."""
    out = []
    for e in exc.errors():
        if e["type"] == _PROBLEMS:
            out += e["ctx"]["problems"]
        else:
            out.append(f"{_key_path(e['loc'])}: {e['msg']}")
    return out


def config_errors(path: Path) -> tuple[EdgeConfig | None, list[str]]:
    """Parse and validate `path`; every problem as `key.path: message` on one line: the
    schema and cross-checks, then what the daemon would refuse at start (the bundle's
    files and hashes, key files, zenoh settings, mask images, planner parameters), checked
    with the drivers' and planner's own code and no heavy imports (models are not opened)."""
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        return None, [f"(file): cannot read: {exc}"]
    except tomllib.TOMLDecodeError as exc:
        return None, [f"(file): not valid TOML: {exc}"]
    try:
        config = EdgeConfig.model_validate(raw)
    except ValidationError as exc:
        return None, [" ".join(e.split()) for e in _messages(exc)]
    base = path.parent
    errors = []
    if not (base / config.bundle.path / "bundle.json").is_file():
        errors.append(f"bundle.path: no bundle.json in {base / config.bundle.path}")
    else:
        errors += _bundle_errors(config, base / config.bundle.path, base)
    errors += _file_errors(resolve(config, base))
    errors += _planner_errors(config)
    return config, [" ".join(e.split()) for e in errors]  # one line each (zenoh's span several)


def _file_errors(config: EdgeConfig) -> list[str]:
    """The files a resolved config names, read as the daemon will read them: key files
    through `drivers.load_key` (mode 600, 32 bytes), zenoh configs and endpoints through
    the zenoh config builder, mask images present."""
    from drivers import load_key  # noqa: PLC0415  (drivers' key rules, one copy)

    errors = []
    keys: dict[str, Path | None] = {
        f"robots.{rid}.key_file": robot.key_file for rid, robot in config.robots.items()
    }
    keys["zenoh.operator_key_file"] = config.zenoh.operator_key_file
    keys["http.token_file"] = config.http.token_file
    for where, key_file in keys.items():
        if key_file is None:
            continue
        try:
            load_key(key_file)
        except DriverError as exc:
            errors.append(f"{where}: {exc}")
    sessions = {
        f"robots.{rid}.options": robot.options
        for rid, robot in config.robots.items()
        if robot.transport == "zenoh"
    }
    if config.zenoh.enabled:
        z = config.zenoh
        sessions["zenoh"] = {
            "mode": z.mode,
            "connect": z.connect,
            "listen": z.listen or None,
            "config": z.config,
            "multicast_scouting": z.multicast_scouting,
        }
    for where, options in sessions.items():
        errors += [f"{where}{e}" for e in _zenoh_errors(options)]
    for name, cam in config.cameras.items():
        if cam.floor.mask is not None and not cam.floor.mask.is_file():
            errors.append(f"cameras.{name}.floor.mask: no such file {cam.floor.mask}")
    if config.track_log is not None and (problem := _unwritable(config.track_log)):
        errors.append(f"track_log: {problem}")
    if config.site is not None:
        from nerfoot.formats.site import load_site  # noqa: PLC0415  (the format's own rules)

        try:
            load_site(config.site)
        except InputError as exc:
            errors.append(f"site: {exc}")
    return errors


def _unwritable(path: Path) -> str | None:
    """Why the daemon could not append to `path` (None: it could): a folder in its place,
    or its nearest existing folder not writable (the daemon makes the missing ones)."""
    if path.is_dir():
        return f"{path} is a folder"
    if path.exists():
        return None if os.access(path, os.W_OK) else f"{path} is not writable"
    folder = path.parent
    while not folder.exists():
        folder = folder.parent
    return None if os.access(folder, os.W_OK | os.X_OK) else f"cannot write in {folder}"


def _planner_errors(config: EdgeConfig) -> list[str]:
    """The planner's own refusal of its parameters (options merged in) at each camera's
    frame rate; the daemon would otherwise refuse them at start, as `bundle_invalid`."""
    from edge_runtime.robot_planners import planner_params  # noqa: PLC0415  (imports this module)

    errors = set()
    for cam in config.cameras.values():
        try:
            planner_params(config.planner, cam.fps)
        except InputError as exc:
            errors.add(str(exc))
    return sorted(errors)


def _zenoh_errors(options: dict[str, Any]) -> list[str]:
    """Why the drivers' zenoh config builder would refuse `options` (its config file missing
    or not a zenoh config, an endpoint zenoh cannot parse), each as `.key: message` or
    `: message` to follow the section's key path; empty when it would not."""
    import zenoh  # noqa: PLC0415  (only for configs that use it)

    from drivers.zenoh.transport import ZenohOptions, session_config  # noqa: PLC0415

    opts = ZenohOptions.model_validate(options)  # already checked by the transport
    if opts.config is not None and not opts.config.is_file():
        return [f".config: no such file {opts.config}"]
    try:
        session_config(opts)
    except DriverError as exc:
        return [f".config: {exc}"]
    except zenoh.ZError as exc:
        return [f": zenoh refuses these settings: {exc}"]
    return []


def _bundle_errors(config: EdgeConfig, root: Path, base: Path) -> list[str]:
    """The bundle's own problems (format, hashes, its signature where a public key is set;
    models are not opened here) and calibrations the cameras name that it does not hold."""
    from nerfoot.formats.bundle import load_bundle  # noqa: PLC0415  (hashes the model files)

    public_key = config.bundle.public_key
    try:
        bundle = load_bundle(
            root,
            precisions=(config.bundle.precision,),
            verify_models=False,
            public_key=None if public_key is None else base / public_key,
        )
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
    if config.bundle.public_key is not None:
        data["bundle"]["public_key"] = base / config.bundle.public_key
    for rid, robot in config.robots.items():
        data["robots"][rid]["key_file"] = base / robot.key_file
        if robot.transport == "zenoh" and robot.options.get("config") is not None:
            data["robots"][rid]["options"]["config"] = base / robot.options["config"]
    if config.zenoh.config is not None:
        data["zenoh"]["config"] = base / config.zenoh.config
    if config.zenoh.operator_key_file is not None:
        data["zenoh"]["operator_key_file"] = base / config.zenoh.operator_key_file
    for key in ("state_dir", "track_log", "site"):
        if getattr(config, key) is not None:
            data[key] = base / getattr(config, key)
    if config.site is None and (base / SITE_FILE).is_file():
        data["site"] = base / SITE_FILE
    if config.http.token_file is not None:
        data["http"]["token_file"] = base / config.http.token_file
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
