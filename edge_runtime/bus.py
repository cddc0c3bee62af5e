"""The daemon's zenoh session: robot state out, signed goals, e-stop requests and bundle
reloads in.

Key expressions (`nerfoot/<robot>/cmd` and `nerfoot/<robot>/status` belong to the
drivers' signed wire protocol):
- `nerfoot/<robot>/edge/status`: JSON robot state, published by the daemon;
- `nerfoot/<robot>/goal`: a goal frame signed under the operator key (drivers/operator.py)
  carrying JSON `{"camera": name, "waypoints": [[x, y], ...]}`;
- `nerfoot/<robot>/estop`: anything that is not a verified clear latches an e-stop (plain
  `stop`, a signed estop frame, junk: stopping is always allowed); only a verified, fresh
  clear frame signed after the latest e-stop arrived releases it;
- `nerfoot/<robot>/view/<gateway_id>`: the gateways' views of each robot, for the lease
  (edge_runtime/peers.py);
- `nerfoot/gateway/<gateway_id>/reload`: a queryable; a query carrying a reload frame signed
  under the operator key for this gateway's id loads, verifies and swaps in the bundle at
  `bundle.path` (as SIGHUP does) and is answered with JSON `{"result": "ok" | "refused" |
  "rejected", ...}` once that is done (`rejected`: the frame itself was refused);
- `nerfoot/gateway/<gateway_id>/status`: a queryable answering the daemon's /status JSON,
  built on the loop, and `nerfoot/gateway/<gateway_id>`, a liveliness token alive while
  the session is open: what `nerfoot fleet status` reads (edge_runtime/fleet.py). Anyone
  who may query it sees what /status shows: with an ACL, allow it to operators only.

Without `zenoh.operator_key_file` every goal, clear and reload is refused. Refusals are counted per
robot and reason (`EdgeBus.rejected`, metric `nerfoot_edge_operator_rejected_total`); the
last accepted counter per robot (and for the gateway's reloads, under `gateway/<id>`) is
kept in `<state_dir>/operator.json`, so a restarted daemon never accepts a message twice.

Threads: zenoh callbacks only look at a message's size and claimed kind; an e-stop is handed
to the loop at once (`call_soon_threadsafe`), goals, clears and reloads go to one worker thread
through a bounded queue, which verifies, persists the counter and then hands over. So an
e-stop never waits behind a verification or an fsync, and nothing blocks the loop.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import queue
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, NamedTuple, Protocol

from drivers import ConfigError, KeyFileError, load_key
from drivers.codec import INTERNAL, MALFORMED, Rejection
from drivers.operator import (
    MAX_FRAME,
    PLAIN_ESTOP,
    TOO_LARGE,
    OperatorCounters,
    OperatorKind,
    OperatorVerifier,
    parse_json,
    peek_kind,
    reload_key_expr,
)
from drivers.state import default_state_dir
from edge_runtime.config import ZenohConfig
from edge_runtime.fleet import gateway_token_key, status_key_expr
from edge_runtime.metrics import EdgeMetrics
from edge_runtime.peers import GATEWAY_TOKENS, PeerViews, view_key
from nerfoot.errors import InputError

log = logging.getLogger(__name__)

STATE_FILE = "operator.json"
GATEWAY = "gateway/"
"""prefix of the gateway's own entry among the robots' (counters, refusals): no robot id
holds a '/', so `gateway/<id>` never meets one"""
QUEUE_SIZE = 32
"""Goals, clears and reloads waiting for verification; operators send a few a minute, so a full
queue is a flood, and its newest messages are refused (`busy`)."""

NO_KEY = "no_key"
BUSY = "busy"
BEFORE_ESTOP = "before_estop"
STATE_ERROR = "state_error"


class Payload(Protocol):
    """What the bus reads of a zenoh sample's payload (zenoh.ZBytes)."""

    def __len__(self) -> int: ...

    def to_bytes(self) -> bytes: ...


class Sample(Protocol):
    """What the bus reads of a zenoh sample."""

    @property
    def payload(self) -> Payload: ...


class Query(Protocol):
    """What the bus reads of and does with a zenoh query (zenoh.Query)."""

    @property
    def payload(self) -> Payload | None: ...

    @property
    def key_expr(self) -> Any: ...

    def reply(self, key_expr: Any, payload: str) -> None: ...

    def drop(self) -> None: ...


Reply = Callable[[dict[str, Any]], None]
"""answers a reload or status query once, with a JSON object"""


def replier(query: Query, key_expr: str | None = None) -> Reply:
    """Answer `query` with a JSON object on `key_expr` (default: the query's own, which may
    hold wildcards), then finalise it, which ends the getter's wait (from any thread)."""

    def reply(answer: dict[str, Any]) -> None:
        import zenoh  # noqa: PLC0415  (only where a query came)

        try:
            query.reply(key_expr or query.key_expr, json.dumps(answer))
        except zenoh.ZError as exc:  # the session closing: the asker sees no answer
            log.warning("answer to %s not sent: %s", query.key_expr, exc)
        finally:
            query.drop()

    return reply


class _Pending(NamedTuple):
    robot: str
    """a robot id, or the gateway's own entry (GATEWAY + id) for a reload"""
    kind: OperatorKind
    frame: bytes
    reply: Reply | None = None


class OperatorInbox:
    """Verifies what arrives on the goal, e-stop and reload keys, and hands it to the loop.

    `on_goal(rid, obj)` gets the parsed JSON of a verified, fresh goal; `on_estop(rid, True)`
    every message on the e-stop key that is not a verified clear, `on_estop(rid, False)`
    a verified, fresh clear signed after the latest e-stop arrived; `on_reload(reply)` a
    verified, fresh reload for `gateway_id`, with the callable that answers its query. All
    three run on `loop`; a refused reload is answered here.
    """

    def __init__(
        self,
        robots: Iterable[str],
        loop: asyncio.AbstractEventLoop,
        on_goal: Callable[[str, Any], None],
        on_estop: Callable[[str, bool], None],
        *,
        on_reload: Callable[[Reply], None],
        gateway_id: str,
        key: bytes | None,
        state_path: Path,
        metrics: EdgeMetrics | None = None,
    ) -> None:
        self._robots = list(robots)
        self.gateway = GATEWAY + gateway_id
        self._loop = loop
        self._on_goal = on_goal
        self._on_estop = on_estop
        self._on_reload = on_reload
        self._metrics = metrics
        ids = {rid: rid for rid in self._robots} | {self.gateway: gateway_id}
        self._verifiers = (
            {entry: OperatorVerifier(key, i) for entry, i in ids.items()}
            if key is not None
            else None
        )
        try:
            self._counters = OperatorCounters(state_path)
        except ConfigError as exc:
            raise InputError(str(exc), field="state_dir") from None
        self._lock = threading.Lock()
        self._rejected: dict[str, Counter[str]] = {
            entry: Counter() for entry in [*self._robots, self.gateway]
        }
        self._logged: set[tuple[str, str]] = set()
        # a clear signed before this (wall clock) never releases: the latest e-stop's arrival,
        # at first the start, so a clear signed before a restart cannot release anything
        started = time.time()
        self._latched_at = dict.fromkeys(self._robots, started)
        self._latch_scheduled: set[str] = set()
        self._queue: queue.Queue[_Pending | None] = queue.Queue(QUEUE_SIZE)
        self._worker = threading.Thread(target=self._work, name="operator-inbox", daemon=True)
        self._worker.start()

    @property
    def rejected(self) -> dict[str, Counter[str]]:
        """Refused goals and clears so far, per robot and reason (a copy, for /status)."""
        with self._lock:
            return {rid: Counter(c) for rid, c in self._rejected.items()}

    def goal_callback(self, rid: str) -> Callable[[Sample], None]:
        """The zenoh callback of `nerfoot/<rid>/goal` (runs on a zenoh thread, never blocks)."""

        def cb(sample: Sample) -> None:
            if len(sample.payload) > MAX_FRAME:  # dropped before it is even copied
                self._reject(rid, Rejection(TOO_LARGE, f"{len(sample.payload)} bytes"))
                return
            self._enqueue(_Pending(rid, OperatorKind.GOAL, sample.payload.to_bytes()))

        return cb

    def estop_callback(self, rid: str) -> Callable[[Sample], None]:
        """The zenoh callback of `nerfoot/<rid>/estop`: latch now, unless it claims to be a
        clear, which the worker verifies (runs on a zenoh thread, never blocks)."""

        def cb(sample: Sample) -> None:
            if len(sample.payload) <= MAX_FRAME:
                frame = sample.payload.to_bytes()
                if peek_kind(frame) is OperatorKind.CLEAR:
                    self._enqueue(_Pending(rid, OperatorKind.CLEAR, frame))
                    return
            self._latch(rid)

        return cb

    def reload_callback(self) -> Callable[[Query], None]:
        """The zenoh queryable callback of `nerfoot/gateway/<id>/reload` (runs on a zenoh
        thread, never blocks); the query is answered once the reload is done or refused."""

        def cb(query: Query) -> None:
            item = _Pending(self.gateway, OperatorKind.RELOAD, b"", replier(query))
            payload = query.payload
            if payload is None:
                self._refuse(item, Rejection(MALFORMED, "no payload"))
            elif len(payload) > MAX_FRAME:
                self._refuse(item, Rejection(TOO_LARGE, f"{len(payload)} bytes"))
            else:
                self._enqueue(item._replace(frame=payload.to_bytes()))

        return cb

    def submit(self, rid: str, frame: bytes) -> OperatorKind | None:
        """A frame that came another way than zenoh (the operator page signs in the
        browser): a goal or a clear is queued for verification exactly as if it had come on
        `nerfoot/<rid>/goal` or `/estop` (a refused clear latches); anything else is not
        queued. The kind it claims, or None when not queued (any thread, never blocks)."""
        kind = peek_kind(frame) if len(frame) <= MAX_FRAME else None
        if kind is None or kind not in (OperatorKind.GOAL, OperatorKind.CLEAR):
            return None
        self._enqueue(_Pending(rid, kind, frame))
        return kind

    def drain(self, timeout: float = 5.0) -> bool:
        """Wait until every queued message has been handled; False on timeout (tests)."""
        done = self._queue.all_tasks_done
        with done:
            return done.wait_for(lambda: not self._queue.unfinished_tasks, timeout)

    def close(self) -> None:
        """Stop the worker (messages still queued are dropped)."""
        while True:
            try:
                self._queue.put_nowait(None)
                break
            except queue.Full:  # make room; the worker may have made some meanwhile
                with contextlib.suppress(queue.Empty):
                    self._queue.get_nowait()
                    self._queue.task_done()
        self._worker.join(timeout=2.0)

    # ---- zenoh threads ----------------------------------------------------------------------

    def _enqueue(self, item: _Pending) -> None:
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self._refuse(item, Rejection(BUSY, f"{QUEUE_SIZE} messages waiting"))

    def _latch(self, rid: str) -> None:
        with self._lock:
            self._latched_at[rid] = time.time()
            if rid in self._latch_scheduled:
                return  # one latch waiting on the loop is enough, however fast junk arrives
            self._latch_scheduled.add(rid)
            self._schedule(self._deliver_latch, rid)

    def _deliver_latch(self, rid: str) -> None:
        with self._lock:
            self._latch_scheduled.discard(rid)
        self._on_estop(rid, True)

    def _schedule(self, fn: Callable[..., None], *args: Any) -> None:
        try:
            self._loop.call_soon_threadsafe(fn, *args)
        except RuntimeError:  # the loop is closed: the daemon is shutting down
            log.debug("event loop closed; %s for robot %s dropped", fn.__name__, args[0])

    # ---- the worker -------------------------------------------------------------------------

    def _work(self) -> None:
        while (item := self._queue.get()) is not None:
            try:
                self._handle(item)
            except Exception:  # a bug must not end the inbox: refuse, and keep going
                log.exception("robot %s: operator message failed", item.robot)
                self._refuse(item, Rejection(INTERNAL))
            finally:
                self._queue.task_done()
        self._queue.task_done()

    def _handle(self, item: _Pending) -> None:
        if self._verifiers is None:
            self._refuse(item, Rejection(NO_KEY, "zenoh.operator_key_file is not set"))
            return
        result = self._verifiers[item.robot].decode(
            item.frame, frozenset({item.kind}), self._counters.last(item.robot), time.time()
        )
        if isinstance(result, Rejection):
            self._refuse(item, result)
            return
        goal = parse_json(result.payload) if item.kind is OperatorKind.GOAL else None
        if isinstance(goal, Rejection):
            self._refuse(item, goal)
            return
        try:  # an authentic message is used up even when refused below: it never comes back
            self._counters.commit(item.robot, result.seq)
        except OSError as exc:  # not recorded, not accepted: a restart could accept it again
            self._refuse(item, Rejection(STATE_ERROR, f"{self._counters.path}: {exc.strerror}"))
            return
        with self._lock:  # deciding and scheduling at once: an e-stop cannot slip between
            clear = item.kind is OperatorKind.CLEAR
            released = clear and result.t > self._latched_at[item.robot]
            if item.kind is OperatorKind.GOAL:
                self._schedule(self._on_goal, item.robot, goal)
            elif item.kind is OperatorKind.RELOAD:
                self._schedule(self._on_reload, item.reply)
            elif released:
                self._latch_scheduled.discard(item.robot)  # a later e-stop schedules anew
                self._schedule(self._on_estop, item.robot, False)
        if clear and not released:
            self._refuse(item, Rejection(BEFORE_ESTOP, "signed before the latest e-stop"))
            return
        if self._metrics is not None:
            self._metrics.operator_accepted.labels(item.robot, item.kind.name.lower()).inc()
        log.info("robot %s: operator %s accepted (seq %d)", item.robot, item.kind.name, result.seq)

    def _refuse(self, item: _Pending, rejection: Rejection) -> None:
        """Count a refused goal, clear or reload; a refused clear latches (it is not a
        verified one), a refused reload is answered."""
        self._reject(item.robot, rejection)
        if item.kind is OperatorKind.CLEAR:
            self._latch(item.robot)
        if item.reply is not None:
            item.reply(
                {"result": "rejected", "reason": rejection.reason, "detail": rejection.detail}
            )

    def _reject(self, rid: str, rejection: Rejection) -> None:
        with self._lock:
            self._rejected[rid][rejection.reason] += 1
            first = (rid, rejection.reason) not in self._logged
            self._logged.add((rid, rejection.reason))
        if self._metrics is not None:
            self._metrics.operator_rejected.labels(rid, rejection.reason).inc()
        log.log(
            logging.WARNING if first else logging.DEBUG,
            "robot %s: operator message refused: %s %s%s",
            rid,
            rejection.reason,
            rejection.detail,
            " (further ones logged at debug level)" if first else "",
            extra={"robot": rid, "reason": rejection.reason},
        )


def status_callback(
    gateway_id: str, loop: asyncio.AbstractEventLoop, on_status: Callable[[Reply], None]
) -> Callable[[Query], None]:
    """The zenoh queryable callback of `nerfoot/gateway/<gateway_id>/status` (runs on a
    zenoh thread, never blocks): `on_status(reply)` runs on `loop`, where the state it
    reads lives, and answers on the gateway's own key, which names it to a wildcard query.
    A closed loop leaves the query unanswered: the asker's wait ends at its timeout."""
    key_expr = status_key_expr(gateway_id)

    def cb(query: Query) -> None:
        try:
            loop.call_soon_threadsafe(on_status, replier(query, key_expr))
        except RuntimeError:  # the loop is closed: the daemon is shutting down
            query.drop()

    return cb


class EdgeBus:
    """The daemon's zenoh session: publishes robot state, subscribes to goals and e-stops,
    answers reload and status queries (callbacks as OperatorInbox's; `on_status(reply)`
    answers a status query with the /status document), holds the gateway's token."""

    def __init__(
        self,
        config: ZenohConfig,
        robots: Iterable[str],
        loop: asyncio.AbstractEventLoop,
        on_goal: Callable[[str, Any], None],
        on_estop: Callable[[str, bool], None],
        *,
        on_reload: Callable[[Reply], None],
        on_status: Callable[[Reply], None],
        state_dir: Path | None = None,
        metrics: EdgeMetrics | None = None,
    ) -> None:
        import zenoh  # noqa: PLC0415  (only when the daemon opens its session)

        from drivers.zenoh.transport import ZenohOptions, session_config  # noqa: PLC0415

        robots = list(robots)
        key = None
        if config.operator_key_file is not None:
            try:
                key = load_key(config.operator_key_file)
            except KeyFileError as exc:
                raise InputError(str(exc), field="zenoh.operator_key_file") from None
        else:
            log.warning(
                "zenoh.operator_key_file is not set: goals, e-stop releases and reloads refused"
            )
        self.inbox = OperatorInbox(
            robots,
            loop,
            on_goal,
            on_estop,
            on_reload=on_reload,
            gateway_id=config.gateway_id,
            key=key,
            state_path=(state_dir or default_state_dir()) / STATE_FILE,
            metrics=metrics,
        )
        options = ZenohOptions(
            mode=config.mode,
            connect=config.connect,
            listen=config.listen or None,
            config=config.config,
            multicast_scouting=config.multicast_scouting,
        )
        try:
            self._session = zenoh.open(session_config(options))
        except (zenoh.ZError, ConfigError) as exc:
            # no e-stop channel, no daemon: a config problem the operator must fix
            self.inbox.close()
            raise InputError(f"cannot open the zenoh session: {exc}", field="zenoh") from None
        self._declared: list[Any] = []
        self._publishers: dict[str, Any] = {}
        self._view_publishers: dict[str, Any] = {}
        self.peers = PeerViews(config.gateway_id)
        """the other gateways' views of our robots (edge_runtime.lease)"""
        self._declared.append(
            self._session.liveliness().declare_subscriber(
                GATEWAY_TOKENS, self.peers.on_alive, history=True
            )
        )
        for rid in robots:
            self._publishers[rid] = self._session.declare_publisher(f"nerfoot/{rid}/edge/status")
            self._view_publishers[rid] = self._session.declare_publisher(
                view_key(rid, config.gateway_id)
            )
            self._declared.append(
                self._session.declare_subscriber(view_key(rid, "*"), self.peers.on_view)
            )
            for suffix, cb in (
                ("goal", self.inbox.goal_callback(rid)),
                ("estop", self.inbox.estop_callback(rid)),
            ):
                self._declared.append(
                    self._session.declare_subscriber(f"nerfoot/{rid}/{suffix}", cb)
                )
        self._declared.append(
            self._session.declare_queryable(
                reload_key_expr(config.gateway_id), self.inbox.reload_callback()
            )
        )
        self._declared.append(
            self._session.declare_queryable(
                status_key_expr(config.gateway_id),
                status_callback(config.gateway_id, loop, on_status),
            )
        )
        self._declared.append(
            self._session.liveliness().declare_token(gateway_token_key(config.gateway_id))
        )

    @property
    def rejected(self) -> dict[str, Counter[str]]:
        """Refused goals, clears and reloads, per robot (the reloads under GATEWAY + id) and
        reason (for /status)."""
        return self.inbox.rejected

    def publish(self, rid: str, state: dict[str, Any]) -> None:
        """Put one robot's state (non-blocking)."""
        self._publishers[rid].put(json.dumps(state))

    def publish_view(self, rid: str, score: float) -> None:
        """Put this gateway's view score of one robot (non-blocking)."""
        self._view_publishers[rid].put(json.dumps({"score": score}))

    def spread_estop(self, rid: str) -> None:
        """Put a plain e-stop request on `nerfoot/<rid>/estop` for the other gateways that
        drive robot `rid` (this one latched already: the put is not delivered to it)."""
        import zenoh  # noqa: PLC0415

        try:
            self._session.put(
                f"nerfoot/{rid}/estop",
                PLAIN_ESTOP,
                express=True,
                priority=zenoh.Priority.INTERACTIVE_HIGH,
                # DROP: this runs on the loop, which must never wait on the network
                congestion_control=zenoh.CongestionControl.DROP,
                allowed_destination=zenoh.Locality.REMOTE,
            )
        except zenoh.ZError as exc:  # the session closing: this gateway latched anyway
            log.error("robot %s: e-stop request not spread to other gateways: %s", rid, exc)

    def close(self) -> None:
        """Undeclare everything, close the session, stop the inbox."""
        for d in self._declared:
            d.undeclare()
        for p in (*self._publishers.values(), *self._view_publishers.values()):
            p.undeclare()
        self._session.close()  # type: ignore[no-untyped-call]
        self.inbox.close()
