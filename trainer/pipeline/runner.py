"""Run the registered stages in order, skipping those whose inputs are unchanged."""

from __future__ import annotations

import json
import logging
import shutil
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from nerfoot import atomic
from nerfoot.errors import InputError
from nerfoot.formats.capture import Capture, load_capture
from trainer.pipeline import registry
from trainer.pipeline.hashing import hash_capture_inputs, hash_json, hash_paths
from trainer.pipeline.settings import Settings
from trainer.pipeline.stage import (
    PROFILES,
    Metrics,
    Progress,
    Stage,
    StageContext,
    progress_enabled,
)

log = logging.getLogger(__name__)

STATE_DIR = ".nerfoot"
"""Runner bookkeeping inside the work folder: state/<stage>.json (what the stage last ran
with and made: its key, settings, outputs' hash, metrics, notes) and scratch/<stage>/."""
LOG_FILE = "train.log"


@dataclass
class StageResult:
    """What happened to one stage in one run."""

    name: str
    status: str
    """"ran" or "skipped" (inputs and outputs unchanged)."""
    seconds: float
    metrics: Metrics = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    outputs: list[str] = field(default_factory=list)


@dataclass
class RunSummary:
    """The `nerfoot train --json` object."""

    capture: str
    work: str
    profile: str
    until: str
    seconds: float
    stages: list[StageResult]

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return asdict(self)


def run_pipeline(
    capture_dir: Path,
    work: Path,
    until: str = "bundle",
    profile: str = "quick",
    stages: dict[str, str] | None = None,
    *,
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
) -> RunSummary:
    """Run the stages up to `until` on the capture, in the work folder; see `trainer.pipeline`.

    `overrides` maps a stage's name to settings put on top of its profile's (`Stage.
    settings`); every one is checked before any stage runs. `stages` replaces the registry
    (an ordered name -> "module:Class" map), for tests.
    """
    if profile not in PROFILES:
        raise InputError(
            f"unknown profile {profile!r}; profiles: {', '.join(PROFILES)}", field="--profile"
        )
    names = registry.stages_until(until, stages)
    chosen = _chosen_settings(names, profile, overrides or {}, stages)
    capture = load_capture(capture_dir)
    work.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    results: list[StageResult] = []
    output_hashes: dict[str, str] = {}
    with _log_to(work / LOG_FILE):
        log.info("train %s -> %s (profile %s, until %s)", capture_dir, work, profile, until)
        for name in names:
            stage, settings = chosen[name]
            missing = [n for n in stage.needs if n not in output_hashes]
            if missing:
                raise InputError(
                    f"stage {name!r} needs {missing}, which this build does not provide",
                    field="--until",
                )
            result, out_hash = _run_stage(
                stage, settings, capture, work, profile=profile, upstream=output_hashes
            )
            output_hashes[name] = out_hash
            results.append(result)
        total = time.perf_counter() - started
        log.info("done in %.1f s", total)
    return RunSummary(str(capture_dir), str(work), profile, until, round(total, 3), results)


def _chosen_settings(
    names: list[str],
    profile: str,
    overrides: Mapping[str, Mapping[str, Any]],
    stages: dict[str, str] | None,
) -> dict[str, tuple[Stage[Any], Settings]]:
    """Each stage to run and its settings, and every override checked (also of a stage
    after `until`): an InputError before anything runs."""
    table = registry.STAGES if stages is None else stages
    unknown = [n for n in overrides if n not in table]
    if unknown:
        raise InputError(f"no stage {unknown[0]!r}; stages are: {', '.join(table)}", field="--set")
    chosen: dict[str, tuple[Stage[Any], Settings]] = {}
    for name in [*names, *(n for n in overrides if n not in names)]:
        stage = registry.load_stage(table[name])()
        chosen[name] = (stage, stage.settings(profile, overrides.get(name)))
    return chosen


def _stage_key(
    stage: Stage[Any], settings: Settings, capture_root: Path, upstream: dict[str, str]
) -> str:
    """The hash of everything `stage` reads: capture parts, upstream outputs, settings."""
    return hash_json(
        {
            "stage": stage.name,
            "version": stage.version,
            "settings": settings.model_dump(mode="json"),
            "capture": hash_capture_inputs(capture_root, stage.capture_inputs),
            "needs": {n: upstream[n] for n in stage.needs},
        }
    )


def _run_stage(
    stage: Stage[Any],
    settings: Settings,
    capture: Capture,
    work: Path,
    *,
    profile: str,
    upstream: dict[str, str],
) -> tuple[StageResult, str]:
    key = _stage_key(stage, settings, Path(capture.root), upstream)
    state_path = work / STATE_DIR / "state" / f"{stage.name}.json"
    state = _read_state(state_path)
    current = hash_paths(work, stage.outputs)
    if (
        state
        and state.get("key") == key
        and current is not None
        and current == state.get("outputs_hash")
    ):
        log.info("stage %s: unchanged, skipped", stage.name)
        return (
            StageResult(
                stage.name,
                "skipped",
                0.0,
                state.get("metrics", {}),
                state.get("notes", []),
                list(stage.outputs),
            ),
            current,
        )
    reason = (
        "first run"
        if not state
        else ("inputs changed" if state.get("key") != key else "outputs changed or missing")
    )
    log.info("stage %s: running (%s)", stage.name, reason)
    state_path.unlink(missing_ok=True)
    scratch = work / STATE_DIR / "scratch" / stage.name / key[:16]
    scratch.mkdir(parents=True, exist_ok=True)
    stage_log = logging.getLogger(f"trainer.stage.{stage.name}")
    ctx = StageContext(
        capture=capture,
        work=work,
        profile=profile,
        settings=settings,
        log=stage_log,
        progress=Progress(stage.name, progress_enabled()),
        scratch=scratch,
    )
    t0 = time.perf_counter()
    metrics = stage.run(ctx)
    seconds = time.perf_counter() - t0
    out_hash = hash_paths(work, stage.outputs)
    if out_hash is None:
        missing = [o for o in stage.outputs if not (work / o).exists()]
        raise RuntimeError(f"stage {stage.name} did not write its outputs {missing}")
    atomic.write_json(
        state_path,
        {
            "key": key,
            "settings": settings.model_dump(mode="json"),
            "outputs_hash": out_hash,
            "metrics": metrics,
            "notes": ctx.notes,
            "seconds": round(seconds, 3),
        },
    )
    shutil.rmtree(scratch.parent, ignore_errors=True)
    log.info("stage %s: done in %.1f s %s", stage.name, seconds, metrics)
    return (
        StageResult(stage.name, "ran", round(seconds, 3), metrics, ctx.notes, list(stage.outputs)),
        out_hash,
    )


def _read_state(path: Path) -> dict[str, Any] | None:
    try:
        state = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return state if isinstance(state, dict) else None


@contextmanager
def _log_to(path: Path) -> Iterator[None]:
    """Copy every log record of the run into `path` (appended), at INFO and above."""
    handler = logging.FileHandler(path, encoding="utf-8")
    handler.setLevel(logging.INFO)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname).1s %(name)s: %(message)s"))
    root = logging.getLogger()
    previous = root.level
    # The file always gets INFO; handlers already there keep what they showed before.
    kept = [h for h in root.handlers if h.level == logging.NOTSET]
    for h in kept:
        h.setLevel(previous)
    root.addHandler(handler)
    root.setLevel(min(previous or logging.WARNING, logging.INFO))
    try:
        yield
    finally:
        root.removeHandler(handler)
        root.setLevel(previous)
        for h in kept:
            h.setLevel(logging.NOTSET)
        handler.close()
