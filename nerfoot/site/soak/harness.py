"""One soak stack: the zenoh router, the world and the gateway as processes, the robot
patrolling, faults injected one at a time and judged at the robot (docs/soak.md).

`SoakStack(options).running()` starts everything and keeps the robot patrolling its routes
with operator-signed goals (sent again when the robot stands with no fault held: a
restarted gateway has forgotten its goal). `inject(kind)` waits until the robot drives,
injects one fault, and returns its `FaultRecord`; `reload(tampered)` swaps a signed bundle
in live (or offers a tampered one) and returns its `ReloadRecord`; `report()` is the
soak's JSON.
"""

from __future__ import annotations

import logging
import os
import random
import signal
import subprocess
import sys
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
from drivers.operator import OperatorSigner, request_reload
from edge_runtime.config import load_config
from nerfoot.atomic import write_text
from nerfoot.net import free_port
from nerfoot.site.loop import ROBOT
from nerfoot.site.soak import scrape
from nerfoot.site.soak.faults import CAMERA_KINDS, FaultRecord, FaultTally, bounds_s, max_gap_s
from nerfoot.site.soak.processes import (
    Gateway,
    Router,
    World,
    copy_logs,
    faketime_library,
    restart_sec,
    rss_kib,
    tracebacks,
)
from nerfoot.site.soak.reloads import TAMPERED, ReloadRecord, ReloadTally, SoakBundles
from nerfoot.site.soak.router import client_session, put_goals
from nerfoot.site.soak.world import WorldSpec

log = logging.getLogger(__name__)

_POLL_S = 0.02
_SCRAPE_S = 1.0
"""How often /metrics and the RSS are read (a killed gateway loses at most this much)."""
_DRIVING_S = 0.5
"""A fault is injected only after the robot drove this long without a stop."""
_HOLD_AFTER_STOP_S = 0.5
"""A fault is held this much longer once the robot stopped (it must stay stopped)."""
_CPU_BURST_S = 3.0
"""How long a CPU burst lasts (longer than any bound it is judged by)."""
_CLOCK_STEP_S = (-120.0, 120.0)
"""The range a clock step is drawn from: minutes either way, as an NTP jump after a
gateway booted without its RTC."""
_STILL_S = 2.0
"""The robot standing this long with no fault held: the goal is sent again."""
_GATEWAY_AGE_S = 20.0
"""The age at which gateway incarnations are compared: one drives about 10 s after its
start, so at 20 s its model and streams have made their first allocations; a gateway
killed every minute or so rarely lives to a longer warm-up."""
_LEG_SLACK = 4.0
"""A leg gets this many times its length at full speed (turns, slowing near the goal,
faults on the way) before the other end's goal is sent."""
_CARRY_S = 20.0
"""A robot standing this long with no fault held, through goals to either end, is wedged
(the planner finds no safe path from where it is): it is carried to the patrol's start.
Longer than a gateway's restart (about 10 s), which also leaves it standing."""
_GOAL_TAKEN_S = 1.0
"""A goal just sent is the gateway's within this (the zenoh hop, the next frame): until
then its status still says the previous goal was reached."""
_START_S = 30.0
"""A gateway's start: python, the bundle's verification, the model's warm-up, the
cameras opened (measured about 8 s on 2 shared cores; 30 s leaves room for a loaded box)."""
_RELOAD_S = 60.0
"""The longest a reload's answer is waited for: a new bundle is verified and warmed up
beside the running one (about a second here, as a start's bundle step is)."""


class SoakOptions(BaseModel):
    """What one soak runs on."""

    model_config = ConfigDict(extra="forbid")

    bundle: Path = Field(description="the bundle folder")
    robot: str = Field(description="'husky' or a URDF path")
    world: Path | None = Field(default=None, description="world TOML (None: default room)")
    cameras: list[str] = Field(default=["cam1"], min_length=1, description="cameras watched")
    seed: int = Field(default=0, description="seed of the world and the fault schedule")
    http_port: int = Field(default=0, description="the gateway's http port (0: a free one)")
    gap_m: float = Field(
        default=0.25,
        gt=0,
        description="clearance of the robot's circumscribed circle from walls and furniture "
        "at the patrol's ends: a fault may leave the robot driving blind up to its watchdog "
        "(0.5 s at 0.5 m/s), and 15 cm saw contact (docs/lab/2026-12-24-soak.md)",
    )
    leg_m: float = Field(default=2.0, gt=0, description="longest patrol leg, m")
    margin_m: float | None = Field(
        default=None, ge=0, description="the gateway planner's margin, m (None: its default)"
    )
    logs: Path | None = Field(
        default=None, description="folder the processes' logs are copied into at the end"
    )


@dataclass
class _Truth:
    """The applied setpoints, as the world process reports them."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    setpoints: list[tuple[float, float, float, str]] = field(default_factory=list)

    def add(self, sp: list[Any]) -> None:
        with self.lock:
            self.setpoints.append((float(sp[0]), float(sp[1]), float(sp[2]), str(sp[3])))

    def after(self, t: float) -> list[tuple[float, float, float, str]]:
        with self.lock:
            return [s for s in self.setpoints if s[0] > t]

    def last(self) -> tuple[float, float, float, str] | None:
        with self.lock:
            return self.setpoints[-1] if self.setpoints else None

    def last_moving_t(self) -> float:
        """When the robot last got a non-zero setpoint (0 if never)."""
        with self.lock:
            return next((s[0] for s in reversed(self.setpoints) if _moving(s)), 0.0)


def _moving(sp: tuple[float, float, float, str]) -> bool:
    return sp[1] != 0.0 or sp[2] != 0.0


class SoakStack:
    """The processes of one soak and the robot's patrol."""

    def __init__(self, options: SoakOptions) -> None:
        self.options = options
        self.rng = random.Random(options.seed)
        self.truth = _Truth()
        self.faults_held = 0
        self.harness_failures = 0
        self.carries = 0
        """times the wedged robot was carried back to the patrol's start"""
        self.restart_s = restart_sec()
        self.rss: dict[str, list[tuple[float, int]]] = {"world": []}
        self.gateway_rss: list[list[tuple[float, int]]] = []
        self._buckets: list[dict[float, float]] = []
        self._stop = threading.Event()
        self._folder: Path | None = None

    # -- running

    @contextmanager
    def running(self) -> Iterator[SoakStack]:
        """Everything up, the robot patrolling; all of it stopped on exit."""
        with tempfile.TemporaryDirectory(prefix="nerfoot-soak-") as tmp, ExitStack() as stack:
            folder = self._folder = Path(tmp)
            stack.callback(
                copy_logs, folder, self.options.logs
            )  # last on exit: every process ended
            self.port = self.options.http_port or free_port()
            self.router = Router(f"tcp/127.0.0.1:{free_port()}", folder / "router.log")
            self.router.start()
            stack.callback(self.router.stop)
            operator_key = folder / "operator.key"
            write_key(operator_key, generate_key())
            self.operator_key = load_key(operator_key)
            self.signer = OperatorSigner(self.operator_key, ROBOT)
            self.bundles = SoakBundles(self.options.bundle, folder)
            spec = WorldSpec(
                bundle=self.bundles.link,
                bundle_public_key=self.bundles.public_key,
                robot=self.options.robot,
                world=self.options.world,
                seed=self.options.seed,
                cameras=self.options.cameras,
                router=self.router.endpoint,
                folder=folder,
                http_port=self.port,
                operator_key=operator_key,
                gap_m=self.options.gap_m,
                leg_m=self.options.leg_m,
                margin_m=self.options.margin_m,
            )
            spec_path = folder / "world.json"
            write_text(spec_path, spec.model_dump_json())
            self.world = World(spec_path, folder / "world.log", self.truth.add)
            stack.callback(self.world.stop)
            ready = self.world.ready["ready"]
            self.routes: list[dict[str, Any]] = ready["routes"]
            config_path = Path(ready["config"])
            self.config = load_config(config_path)
            self.bounds = bounds_s(self.config, ROBOT, self.options.cameras[0])
            limits = self.config.robots[ROBOT].limits
            self._leg_timeout_s = _LEG_SLACK * self.options.leg_m / limits.v_max
            self.resume_bound_s = self.restart_s + _START_S
            self.tally = FaultTally(self.bounds, self.resume_bound_s)
            self.reloads = ReloadTally(self.resume_bound_s)
            self.clock_file = folder / "faketime"
            write_text(self.clock_file, "+0\n")
            self.gateway = Gateway(
                config_path,
                folder / "gateway.log",
                self.restart_s,
                self.clock_file if faketime_library() else None,
            )
            self.gateway.start()
            stack.callback(self.gateway.stop)
            self._stop.clear()
            for target in (self._patrol, self._scrape):
                thread = threading.Thread(target=self._guarded, args=(target,), daemon=True)
                thread.start()
                stack.callback(thread.join, 5.0)
            stack.callback(self._stop.set)  # first on exit: the threads end, then are joined
            self.wait_driving(timeout_s=120.0 + _START_S)
            self.t0 = time.monotonic()
            yield self

    def _guarded(self, target: Any) -> None:
        try:
            target()
        except Exception:
            self.harness_failures += 1
            log.exception("soak harness thread failed")

    def wait_driving(self, timeout_s: float, after: float | None = None) -> float:
        """Wait for a non-zero setpoint after `after` (default now); its time. TimeoutError
        if none came."""
        since = time.monotonic() if after is None else after
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            moving = [s for s in self.truth.after(since) if _moving(s)]
            if moving:
                return moving[0][0]
            time.sleep(_POLL_S)
        raise TimeoutError(f"the robot did not drive within {timeout_s} s")

    # -- the patrol

    def _send_goal(self, leg: int) -> None:
        """The leg's goal, operator-signed, put on the router as `nerfoot goal` does."""
        goal = self.signer.sign_goal(self.routes[leg % len(self.routes)])
        put_goals(self.router.endpoint, ROBOT, [goal])

    def _patrol(self) -> None:
        """Drive the legs in turn (the first from its start, where the robot is carried);
        when the robot stands `_STILL_S` with no fault held, send the other leg's goal."""
        leg, sent, carried = 0, 0.0, time.monotonic()  # carried to the start first
        self.world.ask(op="place", route=0)
        while not self._stop.is_set():
            now = time.monotonic()
            status = scrape.robot_status(self.port, ROBOT)
            last = self.truth.last()
            still = last is None or not _moving(last)
            still_for = now - self.truth.last_moving_t()
            if (
                status is not None
                and status.get("stopped") == "goal_reached"
                and now - sent > _GOAL_TAKEN_S
            ):
                leg += 1
                log.info("patrol: leg %d", leg)
                self._send_goal(leg)
                sent = now
            elif (
                still and still_for > _CARRY_S and not self.faults_held and now - carried > _CARRY_S
            ):
                # wedged where the planner finds no safe path (next to a wall): carried to
                # the patrol's start, as a person would, and counted
                self.carries += 1
                log.warning(
                    "patrol: robot standing %.0f s (%s): carried to the start",
                    still_for,
                    status and status.get("stopped"),
                )
                self.world.ask(op="place", route=0)
                leg = 0
                self._send_goal(leg)
                sent = carried = now
            elif status is not None and now - sent > self._leg_timeout_s:
                leg += 1  # a leg that never ends (dithering at its goal): the other end
                self._send_goal(leg)
                sent = now
            elif (
                status is not None
                and still
                and still_for > _STILL_S
                and not self.faults_held
                and now - sent > _STILL_S
            ):
                leg += 1  # the other end: also what a goal the gateway cannot reach needs
                self._send_goal(leg)
                sent = now
            self._stop.wait(0.2)

    # -- scraping

    def _scrape(self) -> None:
        """Every `_SCRAPE_S`: the gateway's frame_to_command histogram (the last scrape of
        each incarnation kept) and the RSS of the world and of each gateway incarnation."""
        seen_starts = 0
        while not self._stop.wait(_SCRAPE_S):
            now = time.monotonic()
            world_rss = rss_kib(self.world.proc.pid)
            if world_rss is not None:
                self.rss["world"].append((now, world_rss))
            starts = len(self.gateway.starts)
            while seen_starts < starts:
                self.gateway_rss.append([])
                self._buckets.append({})
                seen_starts += 1
            pid = self.gateway.pid
            gateway_rss = rss_kib(pid) if pid is not None else None
            if gateway_rss is not None and starts:
                self.gateway_rss[-1].append((now - self.gateway.starts[-1], gateway_rss))
            body = scrape.get(self.port, "/metrics")
            if body is not None and starts:
                buckets = scrape.stage_buckets(body, scrape.FRAME_TO_COMMAND)
                if buckets:
                    self._buckets[-1] = buckets

    # -- faults

    def inject(self, kind: str) -> FaultRecord:
        """Wait for the robot to drive, inject one fault of `kind`, hold it until the robot
        stopped (or the bound passed), end it, and wait for driving to resume."""
        self._wait_steady_driving()
        bound = self.bounds[kind]
        self.faults_held += 1
        t = time.monotonic()
        record = FaultRecord(kind, t)
        try:
            end_fault = self._begin(kind)
            hold = _CPU_BURST_S if kind == "cpu_burst" else bound + _HOLD_AFTER_STOP_S
            deadline = t + hold
            while time.monotonic() < deadline:
                stops = [s for s in self.truth.after(t) if not _moving(s)]
                if stops and record.stop_s is None:
                    record.stop_s = stops[0][0] - t
                    deadline = min(deadline, time.monotonic() + _HOLD_AFTER_STOP_S)
                time.sleep(_POLL_S)
            stops = [s for s in self.truth.after(t) if not _moving(s)]
            if stops and record.stop_s is None:
                record.stop_s = stops[0][0] - t
            during = self.truth.after(t)
            record.watchdog = any(s[3] == "watchdog" for s in during)
            end_fault()
            record.max_gap_s = max_gap_s(during, time.monotonic())
        finally:
            self.faults_held -= 1
        record.t_end = time.monotonic()
        try:
            record.resume_s = (
                self.wait_driving(self.resume_bound_s, after=record.t_end) - record.t_end
            )
        except TimeoutError:
            log.warning("no driving within %.0f s after a %s fault", self.resume_bound_s, kind)
        self.tally.records.append(record)
        log.info("fault %s: stop %s s, resume %s s", kind, record.stop_s, record.resume_s)
        return record

    def reload(self, tampered: bool) -> ReloadRecord:
        """Wait for the robot to drive, point the gateway's bundle link at the good bundle
        it does not run (or at the tampered one), ask the gateway to reload as `nerfoot edge
        reload` does, and wait for driving to resume. After a refusal the link goes back to
        the running bundle, as an operator would roll back (a restart must find it)."""
        self._wait_steady_driving()
        running = self.bundles.current
        target = TAMPERED if tampered else self.bundles.next_good()
        self.bundles.point(target)
        t = time.monotonic()
        record = ReloadRecord(tampered, t)
        answer = self._ask_reload()
        t_answer = time.monotonic()
        if tampered:
            self.bundles.point(running)
        if answer is not None:
            record.result = answer.get("result")
            record.reload_s = t_answer - t
            sha = (answer.get("bundle") or {}).get("sha256")
            record.running_ok = sha == self.bundles.sha256[running if tampered else target]
        if record.result == "ok":
            self.bundles.current = target
        try:
            record.resume_s = self.wait_driving(self.resume_bound_s, after=t_answer) - t_answer
        except TimeoutError:
            log.warning("no driving within %.0f s after a reload", self.resume_bound_s)
        self.reloads.records.append(record)
        log.info("reload (tampered=%s): %s, resume %s s", tampered, answer, record.resume_s)
        return record

    def _ask_reload(self) -> dict[str, Any] | None:
        """The gateway's answer to a signed reload query (None: none came)."""
        import zenoh  # noqa: PLC0415

        try:
            with client_session(self.router.endpoint) as session:
                return request_reload(
                    session, self.operator_key, self.config.zenoh.gateway_id, _RELOAD_S
                )
        except zenoh.ZError as exc:
            log.warning("reload not asked: %s", exc)
        return None

    def _wait_steady_driving(self) -> None:
        """Until the robot has driven `_DRIVING_S` without a zero setpoint."""
        end = time.monotonic() + self.resume_bound_s + 60.0
        while time.monotonic() < end:
            recent = self.truth.after(time.monotonic() - _DRIVING_S)
            if len(recent) >= 2 and all(_moving(s) for s in recent):
                return
            time.sleep(_POLL_S)
        raise TimeoutError("the robot did not drive steadily")

    def _begin(self, kind: str) -> Any:
        """Start a fault of `kind`; the callable that ends it."""
        if kind in CAMERA_KINDS:  # on every watched camera: another would take the robot over
            cameras = self.options.cameras
            for camera in cameras:
                self.world.ask(op="fault", kind=kind, camera=camera, on=True)
            return lambda: [
                self.world.ask(op="fault", kind=kind, camera=camera, on=False) for camera in cameras
            ]
        if kind == "link_cut":
            self.router.kill()
            return self.router.start
        if kind == "gateway_kill":
            self.gateway.kill()
            return lambda: None  # its supervisor starts it again after RestartSec
        if kind == "receiver_restart":
            self.world.ask(op="restart")
            return lambda: None
        if kind == "cpu_burst":
            return self._cpu_burst()
        if kind == "clock_step":
            step = self.rng.uniform(*_CLOCK_STEP_S)
            write_text(self.clock_file, f"{step:+.3f}\n")
            return lambda: write_text(self.clock_file, "+0\n")
        raise ValueError(f"no fault kind {kind!r}")

    def _cpu_burst(self) -> Any:
        """One busy process per core; the callable that ends them."""
        busy = [
            subprocess.Popen([sys.executable, "-c", "while True: pass"])
            for _ in range(os.cpu_count() or 1)
        ]

        def end() -> None:
            for proc in busy:
                proc.send_signal(signal.SIGKILL)
                proc.wait(10)

        return end

    # -- the report

    def report(self) -> dict[str, Any]:
        """The soak's JSON (docs/soak.md, "JSON")."""
        truth = self.world.ask(op="truth")
        seconds = time.monotonic() - self.t0
        assert self._folder is not None
        logs = ("router.log", "world.log", "gateway.log")
        unhandled = sum(tracebacks(self._folder / name) for name in logs) + self.harness_failures
        buckets: dict[float, float] = {}
        for b in self._buckets:
            buckets = scrape.add_buckets(buckets, b)
        p50, p99 = scrape.quantile(buckets, 0.5), scrape.quantile(buckets, 0.99)
        over = scrape.over_top_pct(buckets)
        faults = self.tally.to_json()
        warmup_s = min(60.0, seconds / 5)
        growths = self.rss_growths_pct(warmup_s)
        growth = max(growths.values()) if growths else None
        ok = (
            truth["collisions"] == 0
            and self.tally.all_answered()
            and self.reloads.all_answered()
            and (growth is None or growth <= 5.0)
            and unhandled == 0
        )
        return {
            "ok": ok,
            "seconds": round(seconds, 1),
            "faults_injected": len(self.tally.records),
            "faults": faults,
            "reloads": self.reloads.to_json(),
            "collisions": truth["collisions"],
            "min_clearance_m": truth["min_clearance_m"],
            "max_off_floor_m2": truth["max_off_floor_m2"],
            "watchdog_stops": truth["watchdog_stops"],
            "rss_growth_pct": growth,
            "rss_growths_pct": growths,
            "rss_reloaded_same_age_pct": self.reloaded_growth_pct(warmup_s),
            "unhandled_exceptions": unhandled,
            "frame_to_command_ms": {
                "p50": None if p50 is None else round(p50 * 1e3, 1),
                "p99": None if p99 is None else round(p99 * 1e3, 1),
                "over_top_bucket_pct": None if over is None else round(over, 2),
            },
            "gateway_starts": len(self.gateway.starts),
            "carries": self.carries,
            "faketime": faketime_library() is not None,
        }

    def rss_growths_pct(self, warmup_s: float) -> dict[str, float]:
        """RSS growth, percent, like with like: `world` (its last sample against its first
        after `warmup_s`), `gateway_same_age` (the largest RSS of later gateway
        incarnations at the same age, `warmup_s` or `_GATEWAY_AGE_S` after their start,
        against the first one's at that age; only incarnations that were asked no reload
        before that age: a reload holds two bundles for a moment, and the allocator keeps
        that high-water mark, so one that reloaded is not like the first) and
        `gateway_longest` (the longest incarnation's last sample against its own at that
        age, reloads and all). Only those with two samples or more."""
        growths: dict[str, float] = {}
        world = [kib for t, kib in self.rss["world"] if t >= self.t0 + warmup_s]
        if len(world) >= 2:
            growths["world"] = _pct(world[-1], world[0])
        age_s = min(warmup_s, _GATEWAY_AGE_S)
        aged, _ = self._at_age(age_s)
        if len(aged) >= 2:
            growths["gateway_same_age"] = _pct(max(aged[1:]), aged[0])
        longest = max(self.gateway_rss, key=len, default=[])
        late = [kib for age, kib in longest if age >= age_s]
        if len(late) >= 2:
            growths["gateway_longest"] = _pct(late[-1], late[0])
        return growths

    def reloaded_growth_pct(self, warmup_s: float) -> float | None:
        """How much more RSS, percent, the incarnations asked a reload before the comparison
        age held at that age than the first incarnation (reported, not judged: see
        `rss_growths_pct`); None without both."""
        clean, reloaded = self._at_age(min(warmup_s, _GATEWAY_AGE_S))
        return _pct(max(reloaded), clean[0]) if clean and reloaded else None

    def _at_age(self, age_s: float) -> tuple[list[int], list[int]]:
        """Each gateway incarnation's RSS (KiB) at `age_s` after its start, in start order:
        those asked no reload before then, and those that were."""
        asked = [r.t for r in self.reloads.records]
        clean: list[int] = []
        reloaded: list[int] = []
        for start, samples in zip(self.gateway.starts, self.gateway_rss, strict=False):
            kib = next((k for a, k in samples if a >= age_s), None)
            if kib is not None:
                early = any(start <= t < start + age_s for t in asked)
                (reloaded if early else clean).append(kib)
        return clean, reloaded


def _pct(now: int, then: int) -> float:
    return round(100.0 * (now - then) / then, 2)
