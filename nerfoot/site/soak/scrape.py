"""The gateway's /metrics and /status, read over HTTP, and quantiles of its histograms."""

from __future__ import annotations

import json
import math
import re
import urllib.request
from collections.abc import Mapping
from typing import Any

FRAME_TO_COMMAND = "frame_to_command"
_BUCKET = re.compile(
    r'^nerfoot_edge_stage_seconds_bucket\{le="([^"]+)",stage="([^"]+)"\} ([0-9.e+]+)$'
)
HTTP_TIMEOUT_S = 1.0
"""A gateway that does not answer in a second is being killed, restarting or starved."""


def get(port: int, path: str) -> str | None:
    """The body of GET http://127.0.0.1:PORT/PATH, or None if the gateway does not answer."""
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=HTTP_TIMEOUT_S) as r:
            return str(r.read().decode())
    except (OSError, ValueError):
        return None


def robot_status(port: int, robot: str) -> dict[str, Any] | None:
    """The robot's entry of /status (None while the gateway is down)."""
    body = get(port, "/status")
    if body is None:
        return None
    entry = json.loads(body).get("robots", {}).get(robot)
    return entry if isinstance(entry, dict) else None


def stage_buckets(metrics: str, stage: str) -> dict[float, float]:
    """A stage histogram's cumulative bucket counts, upper bound (s) -> count."""
    out = {}
    for line in metrics.splitlines():
        match = _BUCKET.match(line)
        if match and match.group(2) == stage:
            out[float(match.group(1))] = float(match.group(3))
    return out


def add_buckets(a: Mapping[float, float], b: Mapping[float, float]) -> dict[float, float]:
    """Two incarnations' cumulative counts together."""
    return {le: a.get(le, 0.0) + b.get(le, 0.0) for le in set(a) | set(b)}


def over_top_pct(buckets: Mapping[float, float]) -> float | None:
    """Percent of the observations above the largest finite bucket bound (where `quantile`
    can only answer that bound)."""
    finite = [le for le in buckets if not math.isinf(le)]
    total = buckets.get(math.inf, 0.0)
    if not finite or total <= 0:
        return None
    return 100.0 * (total - buckets[max(finite)]) / total


def quantile(buckets: Mapping[float, float], q: float) -> float | None:
    """The q-quantile of cumulative buckets, linear within a bucket (as Prometheus's
    `histogram_quantile`); the largest finite bound where it lies above it (see
    `over_top_pct`); None with no observations."""
    bounds = sorted(buckets)
    if not bounds or buckets[bounds[-1]] <= 0:
        return None
    rank = q * buckets[bounds[-1]]
    lower, below = 0.0, 0.0
    for le in bounds:
        count = buckets[le]
        if count >= rank:
            if math.isinf(le):
                return lower
            return lower + (le - lower) * (rank - below) / max(count - below, 1e-12)
        lower, below = le, count
    return lower
