"""Prometheus metrics of the daemon, in a registry of its own (one per daemon instance)."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, Info
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily
from prometheus_client.registry import Collector

from edge_runtime.sources.reader import CameraReader

LATENCY_BUCKETS = (
    0.001,
    0.002,
    0.003,
    0.005,
    0.0075,
    0.01,
    0.015,
    0.02,
    0.03,
    0.04,
    0.05,
    0.06,
    0.08,
    0.1,
)
"""Seconds: a gateway stage takes 1-100 ms."""


class _ReaderCollector(Collector):
    """Camera reader counters, read at scrape time (the readers own them)."""

    def __init__(self, readers: Callable[[], Mapping[str, CameraReader]]) -> None:
        self._readers = readers

    def collect(self) -> Iterator[CounterMetricFamily | GaugeMetricFamily]:
        families = {
            name: CounterMetricFamily(f"nerfoot_edge_camera_{name}", help_, labels=["camera"])
            for name, help_ in (
                ("frames", "frames decoded"),
                ("drops", "frames replaced before they were processed"),
                ("reconnects", "source reopened"),
                ("stalls", "streams that stopped delivering frames"),
                ("errors", "open or read errors"),
            )
        }
        connected = GaugeMetricFamily(
            "nerfoot_edge_camera_connected", "1 while the source is open", labels=["camera"]
        )
        for cam, reader in self._readers().items():
            for name, family in families.items():
                family.add_metric([cam], getattr(reader.counters, name))
            connected.add_metric([cam], 1.0 if reader.connected else 0.0)
        yield from families.values()
        yield connected


class EdgeMetrics:
    """Every metric the daemon exports."""

    def __init__(self, readers: Callable[[], Mapping[str, CameraReader]]) -> None:
        self.registry = CollectorRegistry()
        r = self.registry
        self.stage = Histogram(
            "nerfoot_edge_stage_seconds",
            "per-stage latency (decode wait, inference, fit, plan, send, frame_to_command)",
            ["stage"],
            buckets=LATENCY_BUCKETS,
            registry=r,
        )
        self.fps = Gauge(
            "nerfoot_edge_camera_fps", "processed frames per second", ["camera"], registry=r
        )
        self.stops = Counter(
            "nerfoot_edge_stops", "stops started, by reason", ["robot", "reason"], registry=r
        )
        self.commands = Counter(
            "nerfoot_edge_commands", "commands sent", ["robot", "kind"], registry=r
        )
        self.handovers = Counter(
            "nerfoot_edge_handovers", "control handed between cameras", ["robot"], registry=r
        )
        self.reloads = Counter(
            "nerfoot_edge_bundle_reloads",
            "bundle reloads, by result (ok, refused)",
            ["result"],
            registry=r,
        )
        self.operator_accepted = Counter(
            "nerfoot_edge_operator_accepted",
            "verified operator messages delivered (goal, clear)",
            ["robot", "kind"],
            registry=r,
        )
        self.operator_rejected = Counter(
            "nerfoot_edge_operator_rejected",
            "operator messages refused, by reason (unsigned, replayed, stale, too large, ...)",
            ["robot", "reason"],
            registry=r,
        )
        self.ready = Gauge("nerfoot_edge_ready", "1 once the model is warmed up", registry=r)
        self.bundle = Info(
            "nerfoot_edge_bundle",
            "the bundle in use: robot, sha256 of bundle.json, when it was written, the "
            "verified signer",
            registry=r,
        )
        r.register(_ReaderCollector(readers))
