"""The soak's reading of the gateway's /metrics: histogram buckets and their quantiles."""

from __future__ import annotations

import math

import pytest

from nerfoot.site.soak.scrape import add_buckets, over_top_pct, quantile, stage_buckets

_METRICS = """\
nerfoot_edge_stage_seconds_bucket{le="0.01",stage="frame_to_command"} 50.0
nerfoot_edge_stage_seconds_bucket{le="0.02",stage="frame_to_command"} 90.0
nerfoot_edge_stage_seconds_bucket{le="0.1",stage="frame_to_command"} 98.0
nerfoot_edge_stage_seconds_bucket{le="+Inf",stage="frame_to_command"} 100.0
nerfoot_edge_stage_seconds_bucket{le="0.01",stage="plan"} 7.0
"""


def test_a_stage_histogram_is_read_and_interpolated() -> None:
    buckets = stage_buckets(_METRICS, "frame_to_command")
    assert buckets == {0.01: 50.0, 0.02: 90.0, 0.1: 98.0, math.inf: 100.0}
    assert quantile(buckets, 0.5) == pytest.approx(0.01)
    assert quantile(buckets, 0.7) == pytest.approx(0.015)
    assert quantile(buckets, 0.99) == pytest.approx(0.1)  # above the top bound: the bound
    assert over_top_pct(buckets) == pytest.approx(2.0)


def test_incarnations_add_up_and_nothing_observed_has_no_quantile() -> None:
    one = stage_buckets(_METRICS, "frame_to_command")
    assert add_buckets(one, one)[0.02] == 180.0
    assert quantile({}, 0.5) is None
    assert over_top_pct({}) is None
