"""Metrics of the safety checks, read at scrape time from the daemon's own state.

Camera repeats (a frozen picture), and per robot what its signed status says: whether it
refuses this gateway's frames, how long our frames have waited for an acknowledgement,
and its own rejected count. Registered into the daemon's `EdgeMetrics.registry`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping

from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily
from prometheus_client.registry import Collector

from edge_runtime.acks import AckVerdict
from edge_runtime.safety import StopReason
from edge_runtime.sources.reader import CameraReader


class SafetyCollector(Collector):
    """Exports camera repeats and the robots' acknowledgement state."""

    def __init__(
        self,
        readers: Callable[[], Mapping[str, CameraReader]],
        acks: Callable[[], Mapping[str, AckVerdict]],
    ) -> None:
        self._readers = readers
        self._acks = acks

    def collect(self) -> Iterator[CounterMetricFamily | GaugeMetricFamily]:
        """The current values (called by the registry on each scrape)."""
        repeats = CounterMetricFamily(
            "nerfoot_edge_camera_repeats",
            "pictures refused as repeats of the previous one (a frozen camera)",
            labels=["camera"],
        )
        for cam, reader in self._readers().items():
            repeats.add_metric([cam], reader.counters.repeats)
        rejects = GaugeMetricFamily(
            "nerfoot_edge_robot_rejects",
            "1 while the robot's signed status shows it refusing this gateway's frames",
            labels=["robot"],
        )
        unacked = GaugeMetricFamily(
            "nerfoot_edge_robot_unacked_seconds",
            "age of the oldest frame the robot has not acknowledged",
            labels=["robot"],
        )
        rejected = GaugeMetricFamily(
            "nerfoot_edge_robot_rejected",
            "frames the robot reports it rejected (its own count, from its signed status)",
            labels=["robot"],
        )
        for rid, verdict in self._acks().items():
            rejects.add_metric([rid], float(verdict.reason is StopReason.ROBOT_REJECTS))
            unacked.add_metric([rid], verdict.unacked_s)
            if verdict.rejected is not None:
                rejected.add_metric([rid], float(verdict.rejected))
        yield from (repeats, rejects, unacked, rejected)
