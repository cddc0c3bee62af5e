"""Latency of ONNX models, measured interleaved so that they see the same CPU load.

On a shared machine absolute figures drift with other work; running the models in turn,
call by call, keeps their comparison fair (fp32 vs int8 in the same run).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from edge_runtime.perception.segmenter import open_session
from trainer.segmenter.infer import DEFAULT_THREADS


def compare_latency(
    models: Mapping[str, Path],
    threads: int = DEFAULT_THREADS,
    runs: int = 200,
    warmup: int = 20,
    seed: int = 0,
) -> dict[str, dict[str, Any]]:
    """Median, p10 and p99 milliseconds per call of each model (batch 1, its own input
    shape). On a loaded machine p10 is the better estimate of the unloaded latency."""
    sessions = {name: open_session(path, threads) for name, path in models.items()}
    rng = np.random.default_rng(seed)
    inputs = {}
    for name, s in sessions.items():
        meta = s.get_inputs()[0]
        shape = [d if isinstance(d, int) else 1 for d in meta.shape]
        inputs[name] = {meta.name: rng.standard_normal(shape).astype(np.float32)}
    for name, s in sessions.items():
        for _ in range(warmup):
            s.run(None, inputs[name])
    times: dict[str, list[float]] = {name: [] for name in sessions}
    for _ in range(runs):
        for name, s in sessions.items():
            t0 = time.perf_counter()
            s.run(None, inputs[name])
            times[name].append(1000.0 * (time.perf_counter() - t0))
    return {
        name: {
            "ms_median": float(np.median(t)),
            "ms_p99": float(np.percentile(t, 99)),
            "ms_p10": float(np.percentile(t, 10)),
            "threads": threads,
            "runs": runs,
        }
        for name, t in times.items()
    }
