"""The stage runner: skip when unchanged, re-run what depends on a change, resume, errors,
and each stage's typed settings: profiles, overrides, the record of what a stage ran with."""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from pydantic import Field

from nerfoot.cli import main
from nerfoot.errors import InputError
from nerfoot.formats.capture import Box, write_boxes, write_capture_json
from nerfoot.geometry import Camera
from trainer.pipeline import registry
from trainer.pipeline.runner import STATE_DIR, run_pipeline
from trainer.pipeline.settings import Settings
from trainer.pipeline.stage import PROFILES, Metrics, Stage, StageContext
from trainer.pipeline.threads import thread_map

RUNS: list[str] = []
FAIL: set[str] = set()


class NoSettings(Settings):
    """A test stage without settings."""


class Factor(Settings):
    """The settings of test stage `Scaled`."""

    k: int = Field(default=1, description="the factor")


class BoxCount(Stage[NoSettings]):
    """Test stage reading the boxes: writes how many there are."""

    name = "masks"
    capture_inputs = ("boxes",)
    outputs = ("a.json",)
    settings_model = NoSettings
    profiles: Mapping[str, NoSettings] = {"quick": NoSettings(), "full": NoSettings()}

    def run(self, ctx: StageContext[NoSettings]) -> Metrics:
        RUNS.append(self.name)
        ctx.write_json("a.json", {"boxes": len(ctx.capture.boxes)})
        return {"boxes": len(ctx.capture.boxes)}


class Scaled(Stage[Factor]):
    """Test stage reading the first stage's output and the scale; can be made to fail midway."""

    name = "poses"
    needs = ("masks",)
    capture_inputs = ("scale",)
    outputs = ("b.json", "b")
    settings_model = Factor
    profiles: Mapping[str, Factor] = {"quick": Factor(), "full": Factor(k=2)}

    def run(self, ctx: StageContext[Factor]) -> Metrics:
        RUNS.append(self.name)
        n = json.loads(ctx.path("a.json").read_text())["boxes"]
        with ctx.output_dir("b") as tmp:
            for i in ctx.progress.track(range(3), total=3, description="parts"):
                if i == 1 and self.name in FAIL:
                    raise KeyboardInterrupt
                (tmp / f"{i}.txt").write_text(str(i))
        ctx.note("ran the only path")
        ctx.write_json("b.json", {"v": n * ctx.settings.k * ctx.capture.camera_height_m})
        return {"k": ctx.settings.k}


TEST_STAGES = {
    "masks": f"{__name__}:BoxCount",
    "poses": f"{__name__}:Scaled",
}


def make_capture(root: Path, frames: int = 4, height_m: float = 2.0) -> Path:
    """A tiny valid capture: a few PNG frames and one box per frame."""
    camera = Camera(width=64, height=48, fx=50.0, fy=50.0, cx=32.0, cy=24.0)
    (root / "frames").mkdir(parents=True)
    for i in range(frames):
        img = np.full((48, 64, 3), 40 * i, np.uint8)
        cv2.imwrite(str(root / "frames" / f"{i:06d}.png"), img)
    write_capture_json(root, camera, 10.0, frames="frames/%06d.png", camera_height_m=height_m)
    write_boxes(root / "boxes.csv", {i: Box(10, 10, 30, 30) for i in range(frames)})
    return root


@pytest.fixture
def capture(tmp_path: Path) -> Path:
    RUNS.clear()
    FAIL.clear()
    return make_capture(tmp_path / "cap")


def _statuses(capture: Path, work: Path, **kw: Any) -> dict[str, str]:
    summary = run_pipeline(capture, work, until="poses", stages=TEST_STAGES, **kw)
    return {s.name: s.status for s in summary.stages}


def test_second_run_skips_everything(capture: Path, tmp_path: Path) -> None:
    work = tmp_path / "work"
    assert _statuses(capture, work) == {"masks": "ran", "poses": "ran"}
    assert _statuses(capture, work) == {"masks": "skipped", "poses": "skipped"}
    assert RUNS == ["masks", "poses"]
    assert (work / "train.log").read_text().count("unchanged, skipped") == 2


def test_changed_input_reruns_only_its_dependants(capture: Path, tmp_path: Path) -> None:
    work = tmp_path / "work"
    _statuses(capture, work)
    raw = json.loads((capture / "capture.json").read_text())
    raw["scale"] = {"camera_height_m": 3.0}
    (capture / "capture.json").write_text(json.dumps(raw))
    assert _statuses(capture, work) == {"masks": "skipped", "poses": "ran"}
    write_boxes(capture / "boxes.csv", {0: Box(1, 1, 5, 5)})
    assert _statuses(capture, work) == {"masks": "ran", "poses": "ran"}
    assert _statuses(capture, work, profile="full") == {"masks": "skipped", "poses": "ran"}


def test_resume_after_interrupted_stage(capture: Path, tmp_path: Path) -> None:
    work = tmp_path / "work"
    FAIL.add("poses")
    with pytest.raises(KeyboardInterrupt):
        _statuses(capture, work)
    assert not (work / "b").exists() and not (work / "b.json").exists()
    assert not list(work.glob(".b*")), "no temporary left behind"
    FAIL.clear()
    assert _statuses(capture, work) == {"masks": "skipped", "poses": "ran"}
    assert sorted(p.name for p in (work / "b").iterdir()) == ["0.txt", "1.txt", "2.txt"]


def test_deleted_output_reruns_the_stage(capture: Path, tmp_path: Path) -> None:
    work = tmp_path / "work"
    _statuses(capture, work)
    (work / "b" / "1.txt").unlink()
    assert _statuses(capture, work) == {"masks": "skipped", "poses": "ran"}


def test_until_names_a_stage_not_built_yet(capture: Path, tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not available"):
        run_pipeline(capture, tmp_path / "w", until="segmenter", stages=TEST_STAGES)
    with pytest.raises(InputError, match="unknown stage"):
        run_pipeline(capture, tmp_path / "w", until="masksx", stages=TEST_STAGES)
    with pytest.raises(InputError, match="unknown profile"):
        run_pipeline(capture, tmp_path / "w", until="masks", profile="x", stages=TEST_STAGES)


def test_cli_bad_input_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = str(tmp_path / "missing")
    assert main(["train", missing, "--work", str(tmp_path / "w"), "--until", "masks"]) == 2
    assert "capture folder is missing" in capsys.readouterr().err
    cap = make_capture(tmp_path / "cap")
    assert main(["train", str(cap), "--work", str(tmp_path / "w"), "--until", "nope"]) == 2
    assert "unknown stage" in capsys.readouterr().err


def test_every_stage_s_profiles_are_instances_of_its_settings_model() -> None:
    for target in registry.STAGES.values():
        stage = registry.load_stage(target)
        for profile in PROFILES:
            assert isinstance(stage.profiles[profile], stage.settings_model), (target, profile)


def test_an_unknown_or_mistyped_override_is_refused_before_anything_runs(
    capture: Path, tmp_path: Path
) -> None:
    work = tmp_path / "work"
    bad = [
        ({"poses": {"kk": 3}}, "settings: poses.kk: Extra inputs"),
        ({"poses": {"k": "x"}}, "settings: poses.k: Input should be a valid integer"),
    ]
    for overrides, message in bad:
        with pytest.raises(InputError) as err:
            _statuses(capture, work, overrides=overrides)
        assert str(err.value).startswith(message) and "\n" not in str(err.value)
    with pytest.raises(InputError, match="--set: no stage 'nerf'"):
        _statuses(capture, work, overrides={"nerf": {"k": 3}})
    assert RUNS == [] and not work.exists()


def test_an_override_is_hashed_and_recorded_with_the_settings_a_stage_ran_with(
    capture: Path, tmp_path: Path
) -> None:
    work = tmp_path / "work"
    state = work / STATE_DIR / "state"
    _statuses(capture, work)
    assert json.loads((state / "masks.json").read_text())["settings"] == {}
    assert json.loads((state / "poses.json").read_text())["settings"] == {"k": 1}
    over = {"poses": {"k": 3}}
    assert _statuses(capture, work, overrides=over) == {"masks": "skipped", "poses": "ran"}
    assert json.loads((state / "poses.json").read_text())["settings"] == {"k": 3}
    assert json.loads((work / "b.json").read_text())["v"] == 4 * 3 * 2.0  # boxes, k, height
    assert _statuses(capture, work, overrides=over) == {"masks": "skipped", "poses": "skipped"}


def test_cli_set_overrides_a_stage_s_settings(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cap, work = str(make_capture(tmp_path / "cap")), str(tmp_path / "w")
    args = ["train", cap, "--work", work, "--until", "masks", "--set"]
    assert main([*args, 'masks={"backend": "classic", "classic": {"passes": "many"}}']) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "nerfoot: error: settings: masks.classic.passes: Input should be a valid integer, "
        "unable to parse string as an integer"
    )
    assert len(err.splitlines()) == 1
    assert main([*args, "masks={nope"]) == 2
    assert "--set" in capsys.readouterr().err
    assert main([*args, "masks"]) == 2
    assert "STAGE=JSON" in capsys.readouterr().err


def test_thread_map_keeps_the_order_of_its_items(monkeypatch: pytest.MonkeyPatch) -> None:
    """Results come in the items' order whatever finishes first, on any thread count."""
    monkeypatch.setenv("NERFOOT_THREADS", "3")

    def slow_square(x: int) -> int:
        time.sleep(0.02 * (5 - x))
        return x * x

    assert list(thread_map(slow_square, range(6))) == [0, 1, 4, 9, 16, 25]
