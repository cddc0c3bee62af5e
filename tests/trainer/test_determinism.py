"""The same answer twice: no stage is budgeted by wall-clock time, the same capture and
seed give byte-identical `poses.json` and `footprint.json` however fast the clock runs,
and the stages' metrics agree within 1e-3 on 1 and 2 threads.

A clock that runs an hour per reading stands for a machine too slow or too busy to
finish anything in time: any schedule or budget that reads the clock then changes the
result; the opt-in caps stop at the first check, with a warning.
"""

from __future__ import annotations

import hashlib
import itertools
import logging
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from nerfoot.formats.capture import load_capture, load_truth
from nerfoot.sim.capture import Placement, generate_capture
from tests.sim.conftest import painted_capture
from tests.trainer.nerf_scene import make_scene
from trainer.dataset.store import LoadedDataset
from trainer.nerf.config import NerfSettings
from trainer.nerf.train import Trainer, _batch_loss
from trainer.pipeline import registry
from trainer.pipeline.runner import RunSummary, run_pipeline
from trainer.pipeline.stage import PROFILES
from trainer.poses.sfm import run_sfm
from trainer.poses.stage import read_masks
from trainer.segmenter.model import ModelConfig
from trainer.segmenter.train import TrainSettings, train

pytestmark = pytest.mark.clockless

HOUR = 3600.0
TIME_CAPS = ("max_seconds", "max_minutes")
"""The settings that cap a training by wall time (opt-in: 0 is no cap)."""

FIELD = {
    "density_res": 32,
    "feature_res": 16,
    "batch_rays": 1024,
    "hull_views": 12,
    "test_pose_iterations": 10,
}
TINY = {
    "poses": {
        "views": 12,
        "refine_iters": 12,
        "photometric": {**FIELD, "iterations": 150, "holdout_every": 0, "eval_frames": 0},
    },
    "nerf": {"field": {**FIELD, "iterations": 400, "eval_frames": 1}},
}
"""Stages poses and nerf cut to a test's size (a 32-voxel field; 400 steps give stage nerf
an opaque floor contact), every schedule and budget as the profiles have them."""

OUTPUTS = ("poses.json", "field/poses.json", "footprint.json")
TIMINGS = ("seconds", "_per_s")
"""Metrics named so are durations or rates: the machine's, not the result's."""


@pytest.fixture
def slow_clock(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every reading of the clock is an hour after the last: nothing finishes in time."""
    ticks = itertools.count()
    start = time.perf_counter()

    def clock() -> float:
        return start + HOUR * next(ticks)

    for name in ("perf_counter", "monotonic", "process_time"):
        monkeypatch.setattr(time, name, clock)


@pytest.fixture
def torch_threads() -> Iterator[None]:
    """Stages set torch's threads (NERFOOT_THREADS); the next tests get theirs back."""
    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def capture(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cap") / "husky"
    generate_capture(out, frames=36, seed=7, placement=Placement(width=320, height=240))
    return out


@pytest.fixture(scope="module")
def first(capture: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, RunSummary]:
    """Masks to footprint on 2 threads, the clock as it is."""
    work = tmp_path_factory.mktemp("first")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("NERFOOT_THREADS", "2")
        threads = torch.get_num_threads()
        try:
            summary = run_pipeline(capture, work, until="footprint", overrides=TINY)
        finally:
            torch.set_num_threads(threads)
    return work, summary


def test_no_profile_caps_a_stage_by_wall_time() -> None:
    for name, target in registry.STAGES.items():
        stage = registry.load_stage(target)
        for profile in PROFILES:
            caps = dict(_caps(stage.profiles[profile].model_dump(mode="json")))
            assert all(v == 0 for v in caps.values()), (name, profile, caps)


def _caps(settings: dict[str, Any], prefix: str = "") -> Iterator[tuple[str, Any]]:
    for key, value in settings.items():
        if isinstance(value, dict):
            yield from _caps(value, f"{prefix}{key}.")
        elif key in TIME_CAPS:
            yield f"{prefix}{key}", value


@pytest.mark.slow
@pytest.mark.usefixtures("slow_clock", "torch_threads")
def test_the_same_capture_and_seed_give_the_same_poses_and_footprint(
    capture: Path,
    first: tuple[Path, RunSummary],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Byte for byte, on a clock that runs an hour a reading (the first run's ran true)."""
    monkeypatch.setenv("NERFOOT_THREADS", "2")
    again = run_pipeline(capture, tmp_path, until="footprint", overrides=TINY)
    work, summary = first
    for name in OUTPUTS:
        assert (tmp_path / name).read_bytes() == (work / name).read_bytes(), name
    assert _metrics(again) == _metrics(summary)


@pytest.mark.usefixtures("torch_threads")
def test_the_field_agrees_within_1e_3_on_one_thread_and_two() -> None:
    """Summed in another order (a reduction's chunks, `field.sample_grid`'s split), the
    floats of one thread and two differ in their last bits, the training not beyond 1e-3:
    the field's steps are where a stage's work depends on the thread count (masks and SfM
    give the same on any, `test_sfm_reconstructs_the_same_model_on_two_threads`).

    Over a whole run the footprint's outline is not always the same polygon: a column
    whose opacity sits at the threshold flips, a cell of the outline moves and its vertex
    count can change by one (83 and 84 on this file's tiny capture, IoU 0.9988 between
    them, every other metric within 1e-3: docs/lab/2026-12-24-budgets.md)."""
    views = make_scene(frames=12, width=48, height=36).views
    settings = NerfSettings(
        density_res=24, feature_res=12, iterations=30, batch_rays=2048, hull_views=12
    )
    runs = []
    for threads in (1, 2):
        torch.set_num_threads(threads)
        torch.manual_seed(0)
        trainer = Trainer(views, settings, torch.device("cpu"))
        losses = [trainer.step() for _ in range(settings.iterations)]
        runs.append((losses, [p.detach().clone() for p in trainer.poses.parameters()]))
    (one, poses_one), (two, poses_two) = runs
    np.testing.assert_allclose(one, two, rtol=1e-3, atol=1e-3)
    for a, b in zip(poses_one, poses_two, strict=True):
        np.testing.assert_allclose(a.numpy(), b.numpy(), rtol=1e-3, atol=1e-3)


def _metrics(summary: RunSummary) -> dict[str, Any]:
    """Every stage's numeric metrics by `stage.name[index]`, durations left out."""
    out: dict[str, Any] = {}
    for stage in summary.stages:
        for key, value in stage.metrics.items():
            if key.endswith(TIMINGS):
                continue
            values = value if isinstance(value, list) else [value]
            for i, v in enumerate(values):
                if isinstance(v, (int, float)) and not isinstance(v, bool):
                    out[f"{stage.name}.{key}[{i}]"] = v
    return out


@pytest.mark.slow
def test_sfm_reconstructs_the_same_model_on_two_threads(tmp_path: Path) -> None:
    """COLMAP numbers the images as its extraction threads finish them, and the mapper's
    choices follow the numbers: the frames are imported in order first."""
    capture = painted_capture(tmp_path)
    cap = load_capture(capture)
    frames = cap.load_frames()
    masks = read_masks(load_truth(capture).root / "masks", cap.camera, cap.frame_count)
    digests = set()
    for k in range(2):
        found = run_sfm(frames, masks, cap.camera, tmp_path / f"sfm{k}", threads=2)
        assert found is not None and len(found.frames) >= 36
        h = hashlib.sha256(found.points.tobytes())
        for f in found.frames:
            h.update(found.R[f].tobytes() + found.t[f].tobytes())
        digests.add(h.hexdigest())
    assert len(digests) == 1


@pytest.mark.usefixtures("slow_clock")
def test_the_field_trains_its_steps_on_any_clock_and_a_cap_warns(
    caplog: pytest.LogCaptureFixture,
) -> None:
    views = make_scene(frames=12, width=48, height=36).views
    base = NerfSettings(density_res=24, feature_res=12, iterations=4, batch_rays=256, hull_views=12)
    trainer = Trainer(views, base, torch.device("cpu"))
    trainer.fit(None)
    assert trainer.iteration == 4 and trainer.progress() == 1.0
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
    capped = Trainer(views, base.model_copy(update={"max_seconds": 60.0}), torch.device("cpu"))
    with caplog.at_level(logging.WARNING, logger="trainer.nerf.train"):
        capped.fit(None)
    assert capped.iteration == 1
    assert "time cap of 60 s stopped training at iteration 1 of 4" in caplog.text


@pytest.mark.usefixtures("torch_threads")
def test_a_batch_s_gradients_are_the_same_every_time_on_two_threads() -> None:
    """Thousands of rays gather one pose per view: summed back with CPU atomics (torch's
    parallel float index backward), their gradient would differ run to run in its last
    bits; `index_select` sums them in order."""
    views = make_scene(frames=12, width=48, height=36).views
    settings = NerfSettings(density_res=24, feature_res=12, batch_rays=4096, hull_views=12)
    trainer = Trainer(views, settings, torch.device("cpu"))
    idx = torch.randint(len(trainer.pool.view), (settings.batch_rays,))
    torch.set_num_threads(2)
    digests = set()
    for _ in range(4):
        trainer.optimizer.zero_grad(set_to_none=True)
        torch.manual_seed(0)  # the march's jitter
        loss, _ = _batch_loss(
            trainer.field,
            trainer.poses,
            trainer.pool,
            trainer.dirs,
            idx,
            settings=settings,
            gen=torch.Generator().manual_seed(1),
        )
        loss.backward()  # type: ignore[no-untyped-call]
        grads = [p.grad for p in [*trainer.poses.parameters(), *trainer.field.parameters()]]
        digests.add(b"".join(g.numpy().tobytes() for g in grads if g is not None))
    assert len(digests) == 1


def _dataset(n: int = 12, width: int = 32, height: int = 32) -> LoadedDataset:
    rng = np.random.default_rng(5)
    masks = np.zeros((n, height, width), np.uint8)
    masks[:, 8:20, 10:24] = 255
    return LoadedDataset(
        images=rng.integers(0, 256, (n, height, width, 3), dtype=np.uint8),
        masks=masks,
        headings=rng.uniform(-np.pi, np.pi, n).astype(np.float32),
        split=np.array(["train"] * (n - 4) + ["val"] * 4),
        source=np.array(["synthetic"] * n),
    )


@pytest.mark.usefixtures("torch_threads")
def test_the_segmenter_trains_its_epochs_on_any_clock_and_a_cap_warns(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    data, cfg = _dataset(), ModelConfig(width=32, height=32, channels=(4, 4, 8, 8))
    settings = TrainSettings(epochs=3, batch=4, threads=2)
    model, history = train(data, cfg, settings)
    ticks = itertools.count()
    monkeypatch.setattr(time, "perf_counter", lambda: HOUR * next(ticks))
    again, again_history = train(data, cfg, settings)
    assert len(history) == len(again_history) == 3
    for (key, a), b in zip(model.state_dict().items(), again.state_dict().values(), strict=True):
        assert torch.equal(a, b), key
    capped = settings.model_copy(update={"max_minutes": 1.0})
    with caplog.at_level(logging.WARNING, logger="trainer.segmenter.train"):
        _, capped_history = train(data, cfg, capped)
    assert len(capped_history) == 1
    assert "time cap of 1.0 min stopped training after epoch 1 of 3" in caplog.text
