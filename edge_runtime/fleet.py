"""The fleet view: every gateway, camera and robot on a zenoh network, from one bounded look.

Each daemon's bus (edge_runtime/bus.py) declares a liveliness token `nerfoot/gateway/<id>`
and a queryable `nerfoot/gateway/<id>/status` that answers its /status document; each
gateway link to a robot declares `nerfoot/<robot>/gateway/<zid>` (drivers/zenoh). `gather`
asks for both at once, a liveliness get on `nerfoot/**` and a get on
`nerfoot/gateway/*/status`, each ending when every answer is in or at `seconds`, whichever
comes first; `fleet_view` turns what came back into the view (`FleetView`), pure, so it
is tested without a network.

A query rather than waiting for the 5 Hz `nerfoot/<robot>/edge/status` publications: the
answers come as soon as each gateway's loop has built them (about 1 ms on loopback), they
hold what the publications do not (cameras, the bundle, gateways without robots), and a
gateway whose token is alive but whose loop does not answer shows as `no_answer` instead
of looking like one that has not published yet.

Answers are read leniently: a key a daemon does not send (an older one: no `lease`, no
`frame_to_command_ms`) is shown as absent, and an answer that is not a status document is
listed in `errors`, never raised.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from typing import Any, Literal

import pydantic

from drivers.transport import check_robot_id

log = logging.getLogger(__name__)

PREFIX = "nerfoot"
STATUS_QUERY = f"{PREFIX}/gateway/*/status"
"""what `gather` asks: every gateway's status queryable"""
LIVELINESS_QUERY = f"{PREFIX}/**"
"""what `gather` asks of liveliness: every nerfoot token"""


def status_key_expr(gateway_id: str) -> str:
    """The key of gateway `gateway_id`'s status queryable (`zenoh.gateway_id`)."""
    return f"{PREFIX}/gateway/{check_robot_id(gateway_id)}/status"


def gateway_token_key(gateway_id: str) -> str:
    """The liveliness token a gateway's bus declares while its session is open."""
    return f"{PREFIX}/gateway/{check_robot_id(gateway_id)}"


# ---- what the gateways answer (read leniently) ---------------------------------------------


class _Answer(pydantic.BaseModel):
    """A part of a status answer: keys it does not know are ignored (newer daemons)."""

    model_config = pydantic.ConfigDict(extra="ignore")


class Lease(_Answer):
    """A robot's lease as one gateway sees it (absent from daemons without leases)."""

    holder: str | None = pydantic.Field(None, description="the holding session, hex")
    held: bool = pydantic.Field(False, description="this gateway holds the lease")
    state: str | None = pydantic.Field(None, description="held, standby, claiming or free")


class RecentStop(_Answer):
    """One stop a gateway started, and how long ago."""

    reason: str = pydantic.Field(description="the stop reason (edge_runtime.safety)")
    age_s: float = pydantic.Field(description="seconds since the stop started")


class Pose(_Answer):
    """Where a gateway's camera in control sees the robot."""

    x: float = pydantic.Field(description="metres, in the frame of the robot status")
    y: float = pydantic.Field(description="metres")
    yaw: float = pydantic.Field(description="radians")


class Latency(_Answer):
    """Frame-to-command times of a robot's latest commands."""

    p50: float = pydantic.Field(description="median, ms")
    p99: float = pydantic.Field(description="99th percentile, ms")
    n: int = pydantic.Field(description="commands it is taken over")


class _RobotAnswer(_Answer):
    gateway: str | None = None
    camera: str | None = None
    pose: Pose | None = None
    stopped: str | None = None
    estop: bool = False
    robot_state: str | None = None
    unacked_ms: float | None = None
    link_connected: bool = False
    camera_fps: float | None = None
    frame_to_command_ms: Latency | None = None
    recent_stops: list[RecentStop] = pydantic.Field(default_factory=list)
    lease: Lease | None = None


class _CameraAnswer(_Answer):
    connected: bool = False
    fps: float = 0.0
    frames: int = 0
    drops: int = 0
    last_frame_age_ms: float | None = None


class _BundleAnswer(_Answer):
    ok: bool = False
    error: str | None = None
    sha256: str | None = None


class _GatewayAnswer(_Answer):
    ready: bool = False
    uptime_s: float | None = None
    bundle: _BundleAnswer = pydantic.Field(default_factory=_BundleAnswer)
    cameras: dict[str, _CameraAnswer] = pydantic.Field(default_factory=dict)
    robots: dict[str, _RobotAnswer] = pydantic.Field(default_factory=dict)


# ---- the view ------------------------------------------------------------------------------

GatewayState = Literal["ready", "degraded", "loading", "bundle_refused", "no_answer"]
CameraState = Literal["streaming", "no_frames", "not_open"]
RobotState = Literal["driving", "stopped", "estop"]


class GatewayRow(pydantic.BaseModel):
    """One gateway: its state and what it owns."""

    gateway: str = pydantic.Field(description="its zenoh.gateway_id")
    state: GatewayState = pydantic.Field(
        description="ready; degraded: a camera not open; loading: the model is warming up; "
        "bundle_refused; no_answer: its token is alive, its status did not come in time"
    )
    uptime_s: float | None = pydantic.Field(description="seconds since the daemon started")
    bundle_sha256: str | None = pydantic.Field(description="sha256 of the bundle in use")
    bundle_error: str | None = pydantic.Field(description="why the bundle was refused")
    cameras: list[str] = pydantic.Field(description="the cameras it reads")
    robots: list[str] = pydantic.Field(description="the robots it drives")


class CameraRow(pydantic.BaseModel):
    """One camera of one gateway."""

    gateway: str = pydantic.Field(description="the gateway that reads it")
    camera: str = pydantic.Field(description="its name in that gateway's config")
    state: CameraState = pydantic.Field(
        description="streaming; no_frames: open, no frame processed in the last 2 s; not_open"
    )
    fps: float = pydantic.Field(description="frames processed per second (last 2 s)")
    last_frame_age_ms: float | None = pydantic.Field(description="age of the newest frame")
    frames: int = pydantic.Field(description="frames decoded since start")
    drops: int = pydantic.Field(description="frames replaced before they were processed")


class RobotView(pydantic.BaseModel):
    """One robot as one gateway sees it."""

    gateway: str = pydantic.Field(description="the gateway this view is from")
    state: RobotState = pydantic.Field(description="driving, stopped (see `stopped`) or estop")
    stopped: str | None = pydantic.Field(description="the current stop reason")
    last_stop: RecentStop | None = pydantic.Field(description="the latest stop started")
    lease: Lease | None = pydantic.Field(description="the lease; null: the daemon has none")
    camera: str | None = pydantic.Field(description="the camera in control")
    pose: Pose | None = pydantic.Field(description="the tracked pose (null: none)")
    fps: float | None = pydantic.Field(description="that camera's frames per second")
    frame_to_command_ms: Latency | None = pydantic.Field(description="latest commands")
    unacked_ms: float | None = pydantic.Field(description="oldest unacknowledged frame")
    robot_state: str | None = pydantic.Field(description="what the robot's signed status says")
    link_connected: bool = pydantic.Field(description="a robot subscribes to the commands")


class RobotRow(pydantic.BaseModel):
    """One robot: who holds its lease, and every gateway's view of it."""

    robot: str = pydantic.Field(description="robot id")
    lease_holder: str | None = pydantic.Field(
        description="the gateway whose view says it holds the lease (null: none does)"
    )
    lease_session: str | None = pydantic.Field(description="the holding session, hex")
    links: list[str] = pydantic.Field(description="zenoh ids of live gateway links to it")
    views: list[RobotView] = pydantic.Field(description="one per gateway that drives it")


class FleetView(pydantic.BaseModel):
    """What `nerfoot fleet status --json` prints."""

    waited_s: float = pydantic.Field(description="how long the look took")
    gateways: list[GatewayRow]
    cameras: list[CameraRow]
    robots: list[RobotRow]
    tokens: list[str] = pydantic.Field(description="every nerfoot liveliness token seen")
    errors: list[str] = pydantic.Field(description="answers that could not be read, and more")


@dataclass
class Gathered:
    """What one look at the network brought back."""

    tokens: list[str] = field(default_factory=list)
    answers: list[tuple[str, bytes]] = field(default_factory=list)
    """(key, payload) of each status answer"""
    errors: list[str] = field(default_factory=list)
    waited_s: float = 0.0


def gather(session: Any, seconds: float) -> Gathered:
    """Ask the network over an open zenoh `session` for every nerfoot liveliness token and
    every gateway's status, both at once; returns when both are complete, at most about
    `seconds` later. Duplicate answers are kept (no consolidation): two daemons sharing a
    gateway id both answer, and the view says so."""
    import zenoh  # noqa: PLC0415  (only where a look is taken)

    t0 = time.monotonic()
    tokens = session.liveliness().get(LIVELINESS_QUERY, timeout=seconds)
    answers = session.get(STATUS_QUERY, timeout=seconds, consolidation=zenoh.ConsolidationMode.NONE)
    out = Gathered()
    for reply in tokens:
        if reply.ok is not None:
            out.tokens.append(str(reply.ok.key_expr))
    for reply in answers:
        if reply.ok is not None:
            out.answers.append((str(reply.ok.key_expr), reply.ok.payload.to_bytes()))
        elif reply.err is not None:
            out.errors.append(f"error reply: {reply.err.payload.to_string()}")
    out.waited_s = time.monotonic() - t0
    return out


def _gateway_state(answer: _GatewayAnswer) -> GatewayState:
    if not answer.bundle.ok:
        return "bundle_refused" if answer.bundle.error else "loading"
    if not answer.ready:
        return "loading"
    if any(not cam.connected for cam in answer.cameras.values()):
        return "degraded"
    return "ready"


def _camera_row(gateway: str, name: str, cam: _CameraAnswer) -> CameraRow:
    state: CameraState = "not_open"
    if cam.connected:
        state = "streaming" if cam.fps > 0 else "no_frames"
    return CameraRow(
        gateway=gateway,
        camera=name,
        state=state,
        fps=cam.fps,
        last_frame_age_ms=cam.last_frame_age_ms,
        frames=cam.frames,
        drops=cam.drops,
    )


def _robot_view(gateway: str, robot: _RobotAnswer) -> RobotView:
    state: RobotState = "driving"
    if robot.estop:
        state = "estop"
    elif robot.stopped is not None:
        state = "stopped"
    return RobotView(
        gateway=robot.gateway or gateway,
        state=state,
        stopped=robot.stopped,
        last_stop=robot.recent_stops[0] if robot.recent_stops else None,
        lease=robot.lease,
        camera=robot.camera,
        pose=robot.pose,
        fps=robot.camera_fps,
        frame_to_command_ms=robot.frame_to_command_ms,
        unacked_ms=robot.unacked_ms,
        robot_state=robot.robot_state,
        link_connected=robot.link_connected,
    )


def _parse_token(key: str) -> tuple[str, str, str] | None:
    """('gateway', id, '') for a gateway's token, ('link', robot, zid) for a link's; None
    for any other token."""
    parts = key.split("/")
    if len(parts) == 3 and parts[:2] == [PREFIX, "gateway"]:
        return "gateway", parts[2], ""
    if len(parts) == 4 and parts[0] == PREFIX and parts[2] == "gateway":
        return "link", parts[1], parts[3]
    return None


def _answer_gateway(key: str) -> str | None:
    parts = key.split("/")
    ok = len(parts) == 4 and parts[:2] == [PREFIX, "gateway"] and parts[3] == "status"
    return parts[2] if ok else None


def _read_answers(gathered: Gathered, errors: list[str]) -> dict[str, _GatewayAnswer]:
    answers: dict[str, _GatewayAnswer] = {}
    for key, payload in gathered.answers:
        gateway = _answer_gateway(key)
        if gateway is None:
            errors.append(f"{key}: not a gateway status key")
            continue
        try:
            answer = _GatewayAnswer.model_validate(json.loads(payload))
        except (ValueError, pydantic.ValidationError) as exc:  # JSONDecodeError is a ValueError
            errors.append(f"{key}: not a status document: {str(exc).splitlines()[0]}")
            continue
        if gateway in answers:
            errors.append(
                f"gateway {gateway}: more than one daemon answers (zenoh.gateway_id shared?)"
            )
            continue
        answers[gateway] = answer
    return answers


def fleet_view(gathered: Gathered) -> FleetView:
    """The fleet view of one look: gateways, cameras, robots, sorted by id."""
    errors = list(gathered.errors)
    answers = _read_answers(gathered, errors)
    tokens = sorted(set(gathered.tokens))
    token_gateways: set[str] = set()
    links: dict[str, list[str]] = {}
    for key in tokens:
        parsed = _parse_token(key)
        if parsed is None:
            continue
        kind, name, zid = parsed
        if kind == "gateway":
            token_gateways.add(name)
        else:
            links.setdefault(name, []).append(zid)
    gateways: list[GatewayRow] = []
    cameras: list[CameraRow] = []
    views: dict[str, list[RobotView]] = {}
    for gid in sorted(token_gateways | set(answers)):
        answer = answers.get(gid)
        if answer is None:
            gateways.append(
                GatewayRow(
                    gateway=gid,
                    state="no_answer",
                    uptime_s=None,
                    bundle_sha256=None,
                    bundle_error=None,
                    cameras=[],
                    robots=[],
                )
            )
            continue
        gateways.append(
            GatewayRow(
                gateway=gid,
                state=_gateway_state(answer),
                uptime_s=answer.uptime_s,
                bundle_sha256=answer.bundle.sha256,
                bundle_error=answer.bundle.error,
                cameras=sorted(answer.cameras),
                robots=sorted(answer.robots),
            )
        )
        cameras += [_camera_row(gid, n, c) for n, c in sorted(answer.cameras.items())]
        for rid, robot in answer.robots.items():
            views.setdefault(rid, []).append(_robot_view(gid, robot))
    robots = [
        _robot_row(rid, views.get(rid, []), links.get(rid, []), errors)
        for rid in sorted(set(views) | set(links))
    ]
    return FleetView(
        waited_s=gathered.waited_s,
        gateways=gateways,
        cameras=cameras,
        robots=robots,
        tokens=tokens,
        errors=errors,
    )


def _robot_row(rid: str, views: list[RobotView], links: list[str], errors: list[str]) -> RobotRow:
    held = [v for v in views if v.lease is not None and v.lease.held]
    if len(held) > 1:
        errors.append(f"robot {rid}: {len(held)} gateways say they hold the lease")
    # the holder's word first
    sessions = [v.lease.holder for v in held + views if v.lease is not None and v.lease.holder]
    return RobotRow(
        robot=rid,
        lease_holder=", ".join(v.gateway for v in held) or None,
        lease_session=next(iter(sessions), None),
        links=sorted(links),
        views=views,
    )
