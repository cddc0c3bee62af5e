"""The edge daemon: cameras -> footprint -> track -> plan -> safety -> drive-by-wire.

asyncio orchestrates; decoding runs on each camera's reader thread, inference and the
pose fit on each camera's worker thread, sends on each robot's link thread, so the loop
never blocks. A supervisor tick re-checks every robot's safety facts on its own clock,
so a robot is sent a stop even when no frame arrives at all.

An e-stop latches per robot, persists in `<state_dir>/estop.json` across restarts, and
while it holds the robot is sent nothing but e-stops; only an operator's verified clear
(the bus calls `_on_estop(rid, False)`) releases it, with a signed reset, and drops the
robot's goals so it stays stopped until a new one. The robot's signed status is read on
each tick (`edge_runtime.acks`) and the footprint's motion is compared with the commands
(`edge_runtime.motion`): both are stop reasons.
"""

from __future__ import annotations

import asyncio
import collections
import functools
import logging
import math
import time
from collections.abc import Callable, Coroutine, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from edge_runtime.acks import AckMonitor, AckVerdict
from edge_runtime.config import EdgeConfig, RobotConfig, SafetyConfig
from edge_runtime.estop import EstopLatches, estop_path
from edge_runtime.lease import LeaseFacts, LeaseRole, Leases
from edge_runtime.loaded import LoadedBundle, load
from edge_runtime.metrics import EdgeMetrics
from edge_runtime.motion import MotionCheck
from edge_runtime.perception.handover import Handover
from edge_runtime.perception.pose import Observation
from edge_runtime.perception.segmenter import Segmenter
from edge_runtime.perception.tracker import Tracker
from edge_runtime.pipeline import CameraPipeline, Perception
from edge_runtime.robot import LinkFactory, RobotChannel
from edge_runtime.robot_planners import Planning
from edge_runtime.safety import Facts, SafetySupervisor, StopReason
from edge_runtime.safety_metrics import SafetyCollector
from edge_runtime.sources.base import Frame, create_source
from edge_runtime.sources.reader import CameraReader
from edge_runtime.track_log import TrackLog
from nerfoot.errors import InputError
from nerfoot.formats.bundle import IDENTITY_KEYS, Bundle
from nerfoot.formats.site import Site, load_site

if TYPE_CHECKING:
    from drivers import CommandLink
    from edge_runtime.bus import EdgeBus, Reply
    from nerfoot.geometry.polygon import Pose2D

log = logging.getLogger(__name__)

_STATUS_PERIOD_S = 0.2
_SAMPLES = 20000
LATENCY_WINDOW = 256
"""Frame-to-command times kept per robot for /status's `frame_to_command_ms`: about 17 s
at 15 fps, recent enough for a live view, enough for a p99 that is not just the maximum."""


def open_robot_link(rid: str, config: RobotConfig) -> CommandLink:
    """The drivers' command link for one robot, from its config (key read from its file)."""
    from drivers import Limits, load_key, open_link  # noqa: PLC0415  (zenoh etc. on demand)

    limits = Limits(v_max=config.limits.v_max, w_max=config.limits.w_max)
    return open_link(
        config.transport,
        robot_id=rid,
        key=load_key(config.key_file),
        limits=limits,
        options=config.options,
    )


@dataclass(frozen=True)
class CameraView:
    """A robot as the latest frame of one camera showed it."""

    frame_t: float
    inference_s: float
    observation: Observation | None
    """what the tracker accepted (None: nothing seen, or gated out)"""
    seen_confidence: float | None
    """confidence of what was seen, accepted or not: a doubtful mask stops the robot at
    once even when the tracker rejects it (it would otherwise coast until track loss)"""


def _tracker(safety: SafetyConfig) -> Tracker:
    """A robot's tracker in one camera: gated, and confirmed over `confirm_frames`."""
    return Tracker(safety.gate_m, safety.track_loss_s, confirm_hits=safety.confirm_frames)


def _notifier(loop: asyncio.AbstractEventLoop, event: asyncio.Event) -> Callable[[], None]:
    """A thread-safe way for a reader thread to wake its camera task."""

    def notify() -> None:
        loop.call_soon_threadsafe(event.set)

    return notify


class EdgeDaemon:
    """Runs one gateway configuration until `stop()`; `status()` is the /status document."""

    def __init__(
        self,
        config: EdgeConfig,
        context: Mapping[str, Any] | None = None,
        link_factory: LinkFactory | None = None,
    ) -> None:
        self.config = config
        self.context = dict(context or {})
        self.pipelines: dict[str, CameraPipeline] = {}
        self.metrics = EdgeMetrics(self._readers)
        self.supervisor = SafetySupervisor(config.safety)
        self.channels = {
            rid: RobotChannel(rid, rc, link_factory or open_robot_link, self.metrics)
            for rid, rc in config.robots.items()
        }
        self.handover = {rid: Handover(rid) for rid in config.robots}
        self.leases = Leases(config.robots, config.zenoh.gateway_id, config.lease)
        """which gateway commands each robot (edge_runtime.lease)"""
        self.views: dict[str, dict[str, CameraView]] = {rid: {} for rid in config.robots}
        self.latches = EstopLatches(estop_path(config.state_dir), config.robots)
        for rid, ch in self.channels.items():
            ch.estopped = self.latches.latched(rid)
        self._state_pool = ThreadPoolExecutor(1, thread_name_prefix="state")
        """writes state files in order, off the loop"""
        ack_timeout_s = config.safety.ack_timeout_ms / 1e3
        self._ack_monitors = {rid: AckMonitor(ack_timeout_s) for rid in config.robots}
        self.acks = {rid: AckVerdict(None, 0.0, None, None) for rid in config.robots}
        """robot id -> what its signed status said at the last tick"""
        self.motion: dict[str, MotionCheck] = {}
        """robot id -> its motion check (made once the bundle gives the footprint)"""
        self._motion_camera: dict[str, str | None] = dict.fromkeys(config.robots)
        self.metrics.registry.register(SafetyCollector(self._readers, lambda: self.acks))
        self.bundle: Bundle | None = None
        self.bundle_error: str | None = None
        self.segmenter: Segmenter | None = None
        self.planning: Planning | None = None
        self.ready = False
        self.reload_state: dict[str, Any] | None = None
        """the last reload's result, error and wall time (None: none yet), for /status"""
        self.reloader: Callable[[], Coroutine[Any, Any, bool]] = self.reload
        """what a reload request over zenoh runs (`edge_runtime.main.serve` wraps `reload`
        to tell systemd, as SIGHUP does)"""
        self._reloading = asyncio.Lock()
        self.samples: dict[str, collections.deque[float]] = collections.defaultdict(
            lambda: collections.deque(maxlen=_SAMPLES)
        )
        self.latency = {
            rid: collections.deque[float](maxlen=LATENCY_WINDOW) for rid in config.robots
        }
        """robot id -> its latest frame-to-command times (s)"""
        self.camera_fps: dict[str, float] = {}
        """camera -> its processed frames per second at the latest tick (robot_status reads
        it: the live view's render thread calls that, and `fps` belongs to the loop)"""
        self.bus: EdgeBus | None = None
        self.http_port = 0
        self._stopped = asyncio.Event()
        self._tasks: list[asyncio.Task[None]] = []
        self._started_t = time.monotonic()
        self._next_status = 0.0
        self._ticked_t: float | None = None
        """when the supervisor last began a tick (None before the first)"""
        self._pending: set[asyncio.Task[Any]] = set()
        self.track_log = None if config.track_log is None else TrackLog(config.track_log)
        """where accepted pose fits are logged for `nerfoot site register` (None: nowhere)"""
        self.site: Site | None = None
        """the site file (None: none, or it failed to load): site goals and site poses"""

    def _readers(self) -> dict[str, CameraReader]:
        return {name: pipe.reader for name, pipe in self.pipelines.items()}

    # ---- start and stop -------------------------------------------------------------------

    async def start(self) -> None:
        """Load and verify the bundle, warm the model up, open links, cameras and zenoh."""
        loop = asyncio.get_running_loop()
        loaded = None
        try:
            loaded = await loop.run_in_executor(None, load, self.config)
        except InputError as exc:
            self.bundle_error = str(exc)
            log.error("bundle refused, robots kept stopped: %s", exc)
        if self.config.site is not None:
            try:
                self.site = load_site(self.config.site)
            except InputError as exc:
                log.error("site file refused, goals in the site frame will be: %s", exc)
        for ch in self.channels.values():
            await ch.ensure_link(time.monotonic())
            if ch.estopped:  # latched before the restart: e-stop before anything else
                await ch.stop(StopReason.ESTOP, estop=True)
        if loaded is not None:
            self._build_pipelines(loop, loaded)
        if self.config.zenoh.enabled:
            from edge_runtime.bus import EdgeBus  # noqa: PLC0415  (zenoh only when enabled)

            self.bus = EdgeBus(
                self.config.zenoh,
                self.config.robots,
                loop,
                self._on_goal,
                self._on_estop,
                on_reload=self._on_reload,
                on_status=self._on_status,
                state_dir=self.config.state_dir,
                metrics=self.metrics,
            )
        self.ready = self.segmenter is not None and self.segmenter.ready
        self.metrics.ready.set(1.0 if self.ready else 0.0)
        self._tasks.append(loop.create_task(self._supervise(), name="supervisor"))
        for pipe in self.pipelines.values():
            pipe.reader.start()
        log.info("edge daemon started (ready=%s)", self.ready)

    def _build_pipelines(self, loop: asyncio.AbstractEventLoop, loaded: LoadedBundle) -> None:
        safety = self.config.safety
        for name, cam in self.config.cameras.items():
            event = asyncio.Event()
            reader = CameraReader(
                name,
                create_source(cam, self.context),
                _notifier(loop, event),
                decoded=lambda seconds: self._observe("decode", seconds),
            )
            pipe = CameraPipeline(
                name=name,
                config=cam,
                reader=reader,
                model=loaded.cameras[name],
                trackers={rid: _tracker(safety) for rid in cam.robots},
                pool=ThreadPoolExecutor(1, thread_name_prefix=f"infer-{name}"),
                crops=self.config.crops,
            )
            self.pipelines[name] = pipe
            self._tasks.append(loop.create_task(self._camera_loop(pipe, event), name=name))
        for rid, rc in self.config.robots.items():
            for goal in rc.goals:
                loaded.planning.set_goal(rid, goal.camera, goal)
        self._install(loaded)

    def _install(self, loaded: LoadedBundle) -> None:
        """Make `loaded` the bundle in use (on the loop, between two frames): the cameras
        take its fitters and floors, the planners keep their goals, every track must be
        confirmed afresh (the footprint or the floor frame may have changed) and the
        motion checks start over at the new footprint's scale."""
        if self.planning is not None:
            loaded.planning.adopt_goals(self.planning)
        for name, pipe in self.pipelines.items():
            pipe.model = loaded.cameras[name]
            for tracker in pipe.trackers.values():
                tracker.suspend()
        self.bundle, self.segmenter, self.planning = (
            loaded.bundle,
            loaded.segmenter,
            loaded.planning,
        )
        self.metrics.bundle.info({k: v or "" for k, v in loaded.bundle.identity().items()})
        safety = self.config.safety
        for rid, rc in self.config.robots.items():
            check = MotionCheck(
                loaded.extent_m,
                v_max=rc.limits.v_max,
                a_max=rc.limits.a_max,
                w_max=rc.limits.w_max,
                alpha_max=rc.limits.alpha_max,
                window_s=safety.motion_window_ms / 1e3,
                latency_s=safety.motion_latency_ms / 1e3,
            )
            self.motion[rid] = check
            self.channels[rid].on_motion = check.command

    async def reload(self) -> bool:
        """Load the bundle at `bundle.path` again beside the running one and swap it in;
        a bundle that fails to load, verify or warm up is refused and the running one
        stays (logged, counted, in /status). True when swapped in."""
        if self.bundle is None:  # refused at start: no pipelines to swap into
            return self._reloaded("the bundle was refused at start: restart the daemon")
        async with self._reloading:  # one at a time: the last request loads the newest
            log.info("reloading the bundle from %s", self.config.bundle.path)
            try:
                loaded = await asyncio.get_running_loop().run_in_executor(None, load, self.config)
            except InputError as exc:
                log.error("bundle reload refused, the running bundle stays: %s", exc)
                return self._reloaded(str(exc))
            self._install(loaded)
            log.info(
                "bundle reloaded: %s (sha256 %s)", loaded.bundle.root, loaded.bundle.sha256[:16]
            )
            return self._reloaded(None)

    def _reloaded(self, error: str | None) -> bool:
        """Record a reload's result (refused with `error`, or ok); True when ok."""
        result = "ok" if error is None else "refused"
        self.reload_state = {"result": result, "error": error, "t": time.time()}
        self.metrics.reloads.labels(result).inc()
        return error is None

    def stop(self) -> None:
        """Ask `run` to shut down (safe from a signal handler)."""
        self._stopped.set()

    async def run(self) -> None:
        """Start, run until `stop()`, then shut down (stop commands first)."""
        try:
            await self.start()
            await self._stopped.wait()
        finally:
            await self.shutdown()

    async def shutdown(self) -> None:
        """Send stop to every robot first, then close cameras, zenoh and links."""
        for ch in self.channels.values():
            ch.halted = True
        for ch in self.channels.values():
            await ch.stop(StopReason.SHUTDOWN)
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        for pipe in self.pipelines.values():
            pipe.reader.stop()
            pipe.pool.shutdown(wait=False)
        if self.bus is not None:
            self.bus.close()
        for ch in self.channels.values():
            await ch.close()
        self._state_pool.shutdown(wait=True)  # a pending latch reaches the disk
        if self.track_log is not None:
            self.track_log.close()
        log.info("edge daemon stopped")

    # ---- requests from zenoh --------------------------------------------------------------

    @property
    def estop(self) -> dict[str, bool]:
        """Robot id -> whether its e-stop is latched."""
        return {rid: self.latches.latched(rid) for rid in self.channels}

    def _on_goal(self, rid: str, msg: Any) -> None:
        if self.planning is None:
            return
        try:
            error = self.planning.goal_from_message(rid, msg, set(self.config.cameras), self.site)
        except Exception as exc:  # nothing a message holds may end the handler
            error = f"{type(exc).__name__}: {exc}"
        if error:
            log.warning("robot %s: goal refused: %s", rid, error)

    def _on_reload(self, reply: Reply) -> None:
        """An operator's verified reload request: reload, then answer with the result and
        the bundle now running."""

        async def reload_and_answer() -> None:
            await self.reloader()
            running = self.bundle.identity() if self.bundle else {}
            bundle = {"path": str(self.config.bundle.path), **running}
            reply({**(self.reload_state or {}), "bundle": bundle})

        self._background(reload_and_answer())

    def request_estop(self, rid: str) -> None:
        """An e-stop request that came another way than zenoh (the operator page's button):
        latch robot `rid` here, and spread the request on zenoh so that every gateway that
        drives the robot latches too. Call on the loop."""
        log.warning("robot %s: e-stop requested on the operator page", rid)
        self._on_estop(rid, True)
        if self.bus is not None:
            self.bus.spread_estop(rid)

    def _on_status(self, reply: Reply) -> None:
        """A status query over zenoh (`nerfoot fleet status`): answered with /status."""
        reply(self.status())

    def _on_estop(self, rid: str, active: bool) -> None:
        """`active`: latch robot `rid`'s e-stop (any request, authenticated or not);
        otherwise an operator's verified clear: release it with a reset."""
        if active:
            self.latches.latch(rid)
            self.channels[rid].estopped = True
            self._background(self._latch(rid))
        else:
            self._background(self._clear(rid, self.latches.epoch(rid)))

    async def _latch(self, rid: str) -> None:
        log.warning("robot %s: e-stop latched", rid)
        await self.channels[rid].stop(StopReason.ESTOP, estop=True)
        try:
            await asyncio.get_running_loop().run_in_executor(self._state_pool, self.latches.save)
        except (OSError, ValueError) as exc:
            log.error("robot %s: e-stop not persisted (held until restart): %s", rid, exc)

    async def _clear(self, rid: str, epoch: int) -> None:
        if not self.latches.latched(rid) and self.acks[rid].state != "estopped":
            return  # neither this gateway nor the robot holds an e-stop
        loop = asyncio.get_running_loop()
        try:
            cleared = await loop.run_in_executor(self._state_pool, self.latches.clear, rid, epoch)
        except (OSError, ValueError) as exc:
            log.error("robot %s: e-stop clear not persisted, robot kept e-stopped: %s", rid, exc)
            return
        if not cleared or self.latches.latched(rid):
            log.warning("robot %s: e-stop clear overtaken by a newer e-stop", rid)
            return
        log.warning("robot %s: e-stop cleared by the operator: reset, waiting for a goal", rid)
        if self.planning is not None:
            self.planning.clear_goals(rid)
        if not await self.channels[rid].release_estop(StopReason.NO_GOAL):
            log.error("robot %s: reset not sent; the robot stays e-stopped", rid)

    def _background(self, coro: Coroutine[Any, Any, Any]) -> None:
        # the loop keeps only weak references to tasks: hold one until it is done
        task = asyncio.get_running_loop().create_task(coro)
        self._pending.add(task)
        task.add_done_callback(self._pending.discard)

    # ---- the per-frame path ---------------------------------------------------------------

    async def _camera_loop(self, pipe: CameraPipeline, event: asyncio.Event) -> None:
        failing = False
        while True:
            await event.wait()
            event.clear()
            frame = pipe.reader.take()
            if frame is None:
                continue
            try:
                await self._process(pipe, frame)
            except Exception:  # a bad frame must not end the camera: its robots go stale
                if not failing:
                    log.exception(
                        "camera %s: frame %d failed (robots go stale)", pipe.name, frame.seq
                    )
                failing = True
                continue
            if failing:
                log.info("camera %s: frames processed again", pipe.name)
                failing = False

    async def _process(self, pipe: CameraPipeline, frame: Frame) -> None:
        assert self.segmenter is not None
        hints = {rid: tr.predicted_yaw(frame.t) for rid, tr in pipe.trackers.items()}
        t0 = time.monotonic()
        self._observe("queue", t0 - frame.t)
        pipe.busy_since = t0
        try:
            perception = await asyncio.get_running_loop().run_in_executor(
                pipe.pool, pipe.perceive, self.segmenter, frame, hints
            )
            self._observe("inference", perception.inference_s)
            self._observe("fit", perception.done_t - t0 - perception.inference_s)
            await self._on_perception(pipe, perception)
        finally:
            pipe.busy_since = None

    def _observe(self, stage: str, seconds: float) -> None:
        self.metrics.stage.labels(stage).observe(seconds)
        self.samples[stage].append(seconds)

    async def _on_perception(self, pipe: CameraPipeline, per: Perception) -> None:
        now = time.monotonic()
        pipe.latest = per
        pipe.count_frame(now)
        assigned = pipe.assign(per)
        for rid, tracker in pipe.trackers.items():
            seen = assigned.get(rid)
            obs = seen
            if seen is not None and not tracker.update(seen.pose, seen.t, seen.confidence):
                obs = None
            if obs is not None and self.track_log is not None:
                self.track_log.record(rid, obs)
            confidence = None if seen is None else seen.confidence
            self.views[rid][pipe.name] = CameraView(
                per.frame.t,
                per.inference_s,
                obs,
                None if confidence is None else _finite_or_zero(confidence),
            )
        for rid in pipe.trackers:
            if self._controller(rid, now) == pipe.name:
                self._watch_motion(rid, pipe.name, self.views[rid][pipe.name].observation, now)
                await self._control(rid, pipe, per, now)

    def _watch_motion(self, rid: str, camera: str, obs: Observation | None, now: float) -> None:
        check = self.motion.get(rid)
        if check is None:
            return
        track = self.pipelines[camera].trackers[rid].track
        if self._motion_camera[rid] != camera or (track is not None and track.hits == 1):
            check.reset()  # another camera's floor frame, or a new track: start afresh
            self._motion_camera[rid] = camera
        if obs is not None:
            check.observe(obs.t, obs.pose)
        holding = check.holding(now)
        if check.mismatch(now) and not holding:
            log.warning("robot %s: footprint motion contradicts the commands", rid)

    def _controller(self, rid: str, now: float) -> str | None:
        trackers = {n: p.trackers[rid] for n, p in self.pipelines.items() if rid in p.trackers}
        # a view whose latest mask is doubtful never wins control: a close, large view with a
        # low-confidence fit would otherwise keep a robot stopped that another camera sees well
        trusted = self.config.safety.min_confidence
        scores = {
            cam: v.observation.confidence * v.observation.area_px
            for cam, v in self.views[rid].items()
            if v.observation is not None and (v.seen_confidence or 0.0) >= trusted
        }
        whole = {
            cam: v.observation.whole
            for cam, v in self.views[rid].items()
            if v.observation is not None
        }
        before = self.handover[rid].handovers
        cam = self.handover[rid].choose(trackers, scores, now, whole)
        if self.handover[rid].handovers != before:
            self.metrics.handovers.labels(rid).inc()
        drivable = cam is not None and trackers[cam].alive(now) and trackers[cam].confirmed()
        self.leases.saw(rid, scores.get(cam, 0.0) if drivable and cam else 0.0, now)
        return cam

    def _lease_role(self, rid: str, now: float) -> LeaseRole:
        """Whether this gateway commands `rid` now (edge_runtime.lease), from its own view,
        its peers' and the robot's signed status; on taking over, the robot's reported
        motion becomes the channel's last command."""
        ch = self.channels[rid]
        link = ch.link
        arbiter = self.leases.arbiters[rid]
        before = arbiter.role
        role = arbiter.decide(
            LeaseFacts(
                own=self.own_view(rid, now),
                peers=self.bus.peers.of(rid) if self.bus is not None else {},
                holds=link is not None and link.holds_lease,
                holder=None if link is None else link.holder,
                session=0 if link is None else link.session,
                now=now,
            )
        )
        status = None if link is None else link.status
        if role is LeaseRole.DRIVE and before is not LeaseRole.DRIVE and status is not None:
            ch.adopt(status.v, status.w)
        return role

    def own_view(self, rid: str, now: float) -> float:
        """This gateway's view score of `rid` now (0: it cannot drive it)."""
        return self.leases.view(rid, now, self.config.safety.track_loss_s)

    def facts(self, rid: str, now: float) -> Facts:
        """Everything the safety supervisor needs about robot `rid` now."""
        cam = self.handover[rid].camera
        view = self.views[rid].get(cam) if cam else None
        tracker = self.pipelines[cam].trackers[rid] if cam in self.pipelines else None
        track = tracker.track if tracker else None
        ack = self.acks[rid].reason
        check = self.motion.get(rid)
        return Facts(
            now=now,
            bundle_ok=self.bundle is not None,
            ready=self.ready,
            estop=self.latches.latched(rid),
            transport_ok=self.channels[rid].transport_ok,
            frame_t=view.frame_t if view else None,
            inference_s=view.inference_s if view else None,
            track_t=track.t if track else None,
            track_tentative=tracker is not None and track is not None and not tracker.confirmed(),
            confidence=min(
                _finite_or_zero(track.confidence) if track else 0.0,
                view.seen_confidence if view and view.seen_confidence is not None else 1.0,
            ),
            robot_rejects=ack is StopReason.ROBOT_REJECTS,
            link_delay=ack is StopReason.LINK_DELAY,
            motion_mismatch=check is not None and check.holding(now),
        )

    async def _control(self, rid: str, pipe: CameraPipeline, per: Perception, now: float) -> None:
        ch = self.channels[rid]
        role = self._lease_role(rid, now)
        if role is not LeaseRole.DRIVE:  # another gateway commands it: the tick stands by
            if role is LeaseRole.RELEASE:
                await ch.release()
            return
        reason = self.supervisor.check(self.facts(rid, now))
        track = pipe.trackers[rid].track
        if reason is None and track is not None and self.planning is not None:
            t0 = time.monotonic()
            # planned on the camera's worker thread: cameras plan in parallel, the loop stays free
            decide = functools.partial(
                self.planning.decide,
                rid,
                pipe.name,
                floor=pipe.model.floor,
                pose=track.pose,
                velocity=ch.last,
                limits=ch.config.limits,
            )
            reason, command, result = await asyncio.get_running_loop().run_in_executor(
                pipe.pool, decide
            )
            self._observe("plan", time.monotonic() - t0)
            pipe.plans[rid] = result
            # whatever happened meanwhile (an e-stop request, a failed send) wins over the plan
            reason = self.supervisor.check(self.facts(rid, time.monotonic())) or reason
            if reason is None and command is not None:
                t1 = time.monotonic()
                if await ch.drive(*command) is None:
                    reason = StopReason.TRANSPORT_ERROR
                else:
                    done = time.monotonic()
                    self._observe("send", done - t1)
                    self._commanded(rid, done - per.frame.t)
                    return
        if await ch.stop(reason or StopReason.LOST_TRACK):
            self._commanded(rid, time.monotonic() - per.frame.t)

    def _commanded(self, rid: str, seconds: float) -> None:
        """A command went out `seconds` after its frame was captured."""
        self._observe("frame_to_command", seconds)
        self.latency[rid].append(seconds)

    # ---- the supervisor's own clock -------------------------------------------------------

    async def _supervise(self) -> None:
        tick = self.config.safety.tick_ms / 1e3
        while True:
            try:
                await self._tick(time.monotonic())
            except Exception:  # the supervisor must outlive any one failure
                log.exception("supervisor tick failed")
            await asyncio.sleep(tick)

    async def _tick(self, now: float) -> None:
        self._ticked_t = now
        for pipe in self.pipelines.values():
            pipe.reader.check_stall(now)
            self.camera_fps[pipe.name] = fps = pipe.fps(now)
            self.metrics.fps.labels(pipe.name).set(fps)
        for rid, ch in self.channels.items():
            await ch.ensure_link(now)
            self._check_acks(rid, time.monotonic())
            role = self._lease_role(rid, now)
            if role is not LeaseRole.DRIVE:
                await self._stand_by(rid, role)
                continue
            reason = self.supervisor.check(self.facts(rid, now))
            if reason is StopReason.STALE_FRAME:
                self._suspend_track(rid)
            if reason is not None:
                await ch.stop(reason, estop=reason is StopReason.ESTOP)
            elif ch.stop_reason is not None:
                await ch.stop(ch.stop_reason)  # keep a planner stop going out: never silence
            await ch.retry_reset(self.acks[rid].state == "estopped")
        if self.bus is not None and now >= self.leases.next_publish:
            self.leases.next_publish = now + self.config.lease.publish_ms / 1e3
            for rid in self.channels:
                self.bus.publish_view(rid, self.own_view(rid, now))
        if self.bus is not None and now >= self._next_status:
            self._next_status = now + _STATUS_PERIOD_S
            for rid in self.channels:
                self.bus.publish(rid, self.robot_status(rid, now))

    async def _stand_by(self, rid: str, role: LeaseRole) -> None:
        """Another gateway commands `rid`: send nothing of this gateway's own but its
        heartbeats (its link stays acknowledged, ready to take over) and the operator's
        e-stops and resets (stopping is always allowed)."""
        ch = self.channels[rid]
        if role is LeaseRole.RELEASE:
            await ch.release()
        self._watch_others(rid)
        if self.latches.latched(rid):
            await ch.stop(StopReason.ESTOP, estop=True)
        else:
            await ch.heartbeat(self.config.lease.heartbeat_ms / 1e3)
        await ch.retry_reset(self.acks[rid].state == "estopped")

    def _watch_others(self, rid: str) -> None:
        """While another gateway commands `rid`, its motion check takes the speeds the
        robot's signed status says it applies as the commands: the footprint moves by
        another's orders, and must not look like a robot driving on its own when this
        gateway takes over."""
        link = self.channels[rid].link
        status, at = (None, None) if link is None else (link.status, link.status_t)
        check = self.motion.get(rid)
        seen = self.leases.others_seen
        if check is None or status is None or at is None or seen.get(rid) == at:
            return
        seen[rid] = at
        check.command(at, status.v, status.w)

    def _suspend_track(self, rid: str) -> None:
        """The controlling camera went stale and the robot is being stopped: its track must
        be confirmed afresh by new frames before it drives the robot again."""
        cam = self.handover[rid].camera
        if cam in self.pipelines:
            self.pipelines[cam].trackers[rid].suspend()

    def _check_acks(self, rid: str, now: float) -> None:
        ch = self.channels[rid]
        link = ch.link
        if link is None:
            return
        before = self.acks[rid].reason
        verdict = self._ack_monitors[rid].update(
            link.unacked_s(now), link.status, link.last_sent_seq, link.acknowledged
        )
        self.acks[rid] = verdict
        if verdict.reason is not before:
            log.warning(
                "robot %s: acknowledgements %s (unacked %.0f ms, robot rejected %s, state %s)",
                rid,
                verdict.reason.value if verdict.reason else "ok again",
                verdict.unacked_s * 1e3,
                verdict.rejected,
                verdict.state,
            )

    # ---- the service manager's view (edge_runtime.service) --------------------------------

    def not_ready(self) -> str | None:
        """Why the daemon is not ready to drive yet (None once the bundle is verified, the
        model warmed up and every camera opened)."""
        if self.bundle_error is not None:
            return f"bundle refused: {self.bundle_error}"
        if not self.ready:
            return "loading the bundle"
        closed = [name for name, pipe in self.pipelines.items() if not pipe.reader.connected]
        return f"waiting for camera {', '.join(closed)} to open" if closed else None

    def hung(self, now: float, limit_s: float) -> list[str]:
        """The workers that made no progress within `limit_s`: the supervisor's tick, each
        camera's reader thread, each camera's frame in processing."""
        out = []
        if self._ticked_t is not None and now - self._ticked_t > limit_s:
            out.append("supervisor")
        for name, pipe in self.pipelines.items():
            if not pipe.reader.progressing(now, limit_s):
                out.append(f"camera {name} reader")
            if pipe.busy_since is not None and now - pipe.busy_since > limit_s:
                out.append(f"camera {name} processing")
        return out

    def summary(self, now: float) -> str:
        """One line for systemd's STATUS=: the bundle's identity (its sha256, shortened),
        cameras with their frame rates, robots with their stop reasons."""
        cameras = ", ".join(
            f"{name} {pipe.fps(now):.1f} fps" if pipe.reader.connected else f"{name} not open"
            for name, pipe in self.pipelines.items()
        )
        robots = ", ".join(
            f"{rid} stopped ({ch.stop_reason.value})" if ch.stop_reason else f"{rid} driving"
            for rid, ch in self.channels.items()
        )
        bundle = ""
        if self.bundle is not None:
            b = self.bundle
            bundle = f"bundle {b.spec.robot.name} {b.sha256[:12]} {b.created}; "
        return f"{bundle}cameras: {cameras or 'none'}; robots: {robots}"

    # ---- status ---------------------------------------------------------------------------

    def robot_status(self, rid: str, now: float) -> dict[str, Any]:
        """One robot's state (published on zenoh and part of /status)."""
        ch = self.channels[rid]
        cam = self.handover[rid].camera
        track = self.pipelines[cam].trackers[rid].track if cam in self.pipelines else None
        pose = site_pose = None
        if track is not None:
            pose = _pose_json(track.pose)
            if self.site is not None and cam in self.site.cameras:
                site_pose = _pose_json(self.site.to_site(cam, track.pose))
        return {
            "robot": rid,
            "t": now,
            "camera": cam,
            "pose": pose,
            "site_pose": site_pose,
            "confidence": track.confidence if track else 0.0,
            "tracked": bool(track and now - track.t <= self.config.safety.track_loss_s),
            "command": {"v": ch.last[0], "w": ch.last[1]},
            "stopped": ch.stop_reason.value if ch.stop_reason else None,
            "estop": self.latches.latched(rid),
            "transport_ok": ch.transport_ok,
            "robot_state": self.acks[rid].state,
            "robot_rejects": self.acks[rid].reason is StopReason.ROBOT_REJECTS,
            "robot_rejected": self.acks[rid].rejected,
            "unacked_ms": self.acks[rid].unacked_s * 1e3,
            "motion_mismatch": rid in self.motion and self.motion[rid].holding(now),
            "operator_rejected": dict(self.bus.rejected.get(rid, {})) if self.bus else {},
            "link_connected": bool(ch.link is not None and ch.link.connected),
            "handovers": self.handover[rid].handovers,
            "gateway": self.config.zenoh.gateway_id,
            "lease": self._lease_status(rid, now),
            "goal": self.planning.goal_json(rid, cam) if self.planning and cam else None,
            "camera_fps": self.camera_fps.get(cam) if cam else None,
            "frame_to_command_ms": _quantiles_ms(self.latency[rid]),
            "recent_stops": [
                {"reason": reason.value, "age_s": now - t}
                for t, reason in reversed(ch.recent_stops)
            ],
        }

    def _lease_status(self, rid: str, now: float) -> dict[str, Any]:
        """Who holds `rid`'s lease by its signed status, and this gateway's part in it."""
        link = self.channels[rid].link
        holder = None if link is None else link.holder
        held = link is not None and link.holds_lease
        role = self.leases.arbiters[rid].role
        state = "held" if held else "claiming" if role is LeaseRole.DRIVE else "standby"
        return {
            "holder": f"{holder:08x}" if holder else None,
            "held": held,
            "state": state,
            "session": None if link is None else f"{link.session:08x}",
            "view": self.own_view(rid, now),
        }

    def status(self) -> dict[str, Any]:
        """The /status document."""
        now = time.monotonic()
        cameras = {}
        for name, pipe in self.pipelines.items():
            c = pipe.reader.counters
            last = pipe.latest.frame.t if pipe.latest else None
            cameras[name] = {
                "connected": pipe.reader.connected,
                "fps": pipe.fps(now),
                "frames": c.frames,
                "drops": c.drops,
                "reconnects": c.reconnects,
                "stalls": c.stalls,
                "errors": c.errors,
                "repeats": c.repeats,
                "cropped_frames": pipe.cropped,
                "last_frame_age_ms": None if last is None else (now - last) * 1e3,
            }
        return {
            "gateway": self.config.zenoh.gateway_id,
            "ready": self.ready,
            "uptime_s": now - self._started_t,
            "bundle": {
                "path": str(self.config.bundle.path),
                "precision": self.config.bundle.precision,
                "ok": self.bundle is not None,
                "error": self.bundle_error,
                **(self.bundle.identity() if self.bundle else dict.fromkeys(IDENTITY_KEYS)),
                "reload": self.reload_state,
                "reload_requests_rejected": (
                    dict(self.bus.rejected[self.bus.inbox.gateway]) if self.bus else {}
                ),
            },
            "cameras": cameras,
            "robots": {rid: self.robot_status(rid, now) for rid in self.channels},
        }


def _quantiles_ms(seconds: collections.deque[float]) -> dict[str, float] | None:
    """p50 and p99 (ms) of `seconds` with their count; None when there are none."""
    if not seconds:
        return None
    # a copy first: the live view's render thread reads while the loop appends
    p50, p99 = np.percentile(np.asarray(list(seconds)) * 1e3, [50, 99])
    return {"p50": float(p50), "p99": float(p99), "n": len(seconds)}


def _pose_json(pose: Pose2D) -> dict[str, float]:
    """A pose as /status shows it."""
    return {"x": pose.x, "y": pose.y, "yaw": pose.yaw}


def _finite_or_zero(confidence: float) -> float:
    """A confidence that is not a finite number counts as none (low_confidence follows)."""
    return confidence if math.isfinite(confidence) else 0.0
