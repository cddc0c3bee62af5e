"""End to end, tiny: dataset (pybullet stand-in) -> stage segmenter -> stage bundle ->
`nerfoot eval segmenter --json`; and the written bundle refused once tampered with."""

import json
import logging
import shutil
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pytest

from nerfoot.cli import main
from nerfoot.errors import InputError
from nerfoot.formats.bundle import load_bundle
from nerfoot.formats.capture import Capture
from nerfoot.formats.evalset import EvalSetWriter
from nerfoot.geometry import Camera, look_at
from nerfoot.geometry.window import prism_corners
from trainer.bundle.stage import BundleSettings, BundleStage
from trainer.dataset.backgrounds import TextureBank, procedural_scene
from trainer.dataset.build import DatasetSettings, build_dataset
from trainer.dataset.compose import Augment, Scene, compose, render_at
from trainer.dataset.crops import CROPS_DIR, CropSettings, build_crops
from trainer.dataset.pybullet_renderer import PybulletRenderer
from trainer.dataset.sampling import sample_pose
from trainer.dataset.store import DatasetWriter
from trainer.pipeline.settings import Settings
from trainer.pipeline.stage import Progress, StageContext
from trainer.segmenter.model import ModelConfig
from trainer.segmenter.stage import SegmenterSettings, SegmenterStage
from trainer.segmenter.train import TrainSettings

pytestmark = [pytest.mark.slow, pytest.mark.cpu]  # pure CPU, times nothing

S = TypeVar("S", bound=Settings)

CAMERA = Camera(320, 240, 228.5, 228.5, 159.5, 119.5)
T_CAM_FLOOR = look_at([-3.5, 0.5, 2.2], [0.0, 0.0, 0.0])


def _scene(renderer: PybulletRenderer) -> Scene:
    return Scene(CAMERA, T_CAM_FLOOR, renderer.footprint, renderer.height_m)


def _ctx(work: Path, stage: str, settings: S) -> StageContext[S]:
    capture = Capture(
        root=work,
        name="cam0",
        camera=CAMERA,
        fps=10.0,
        frame_count=0,
        boxes={},
        camera_height_m=2.2,
        robot_length_m=None,
        facing_camera_frame=None,
        video=None,
        frames_pattern=None,
    )
    scratch = work / ".scratch" / stage
    scratch.mkdir(parents=True, exist_ok=True)
    return StageContext(
        capture, work, "quick", settings, logging.getLogger(stage), Progress(stage, False), scratch
    )


def _evalset(root: Path, renderer: PybulletRenderer, n: int) -> None:
    rng = np.random.default_rng(99)
    bank = TextureBank(rng, count=4, size=128)
    corners = prism_corners(renderer.footprint, renderer.height_m)
    writer = EvalSetWriter(root, CAMERA, T_CAM_FLOOR)
    for _ in range(n):
        pose = sample_pose(rng, CAMERA, T_CAM_FLOOR, corners, min_box_px=25.0)
        assert pose is not None
        bg = procedural_scene(rng, bank, CAMERA, T_CAM_FLOOR)
        scene = _scene(renderer)
        rendered = render_at(renderer, scene, pose)
        s = compose(rng, rendered, scene, pose, background=bg, aug=Augment(), bank=bank)
        visible = float(rng.choice([1.0, 0.6, 0.3]))  # what an occluded set's items carry
        writer.add(s.image[..., ::-1], s.mask, pose.x, pose.y, pose.yaw, visible_fraction=visible)
    writer.close()


def _check_size_figures(scores: dict[str, Any], n: int) -> None:
    """The SPEC's area ratio and size buckets, every image in one bucket."""
    assert scores["area_ratio_median"] > 0.3
    assert set(scores["by_size"]) <= {"<2000", "2000-5000", "5000-10000", ">10000"}
    assert sum(b["n"] for b in scores["by_size"].values()) == n
    assert set(scores["by_visibility"]) <= {"<0.5", "0.5-0.75", "0.75-0.99", ">=0.99"}
    assert sum(b["n"] for b in scores["by_visibility"].values()) == n


def test_tiny_training_to_bundle_and_eval(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    work = tmp_path / "work"
    renderer = PybulletRenderer()
    writer = DatasetWriter(work / "dataset", 320, 240)
    build_dataset(
        writer,
        renderer,
        _scene(renderer),
        plate=None,
        capture=[],
        settings=DatasetSettings(count=60, copies=2, min_box_px=25.0, generalise=0.0),
    )
    writer.finish({})
    crop_rule = CropSettings(count=60, size=64)
    crops = DatasetWriter(work / "dataset" / CROPS_DIR, 64, 64)
    build_crops(
        crops,
        renderer,
        _scene(renderer),
        plate=None,
        settings=crop_rule,
        dataset=DatasetSettings(generalise=0.0),
        min_box_px=25.0,
    )
    crops.finish({"roi": {"margin": crop_rule.margin, "min_side_px": crop_rule.min_side_px}})
    (work / "footprint.json").write_text(
        json.dumps({"polygon_m": renderer.footprint.to_json(), "height_m": renderer.height_m})
    )
    (work / "poses.json").write_text(
        json.dumps([{"frame": 0, "T_cam_robot": T_CAM_FLOOR.tolist()}])
    )
    seg = SegmenterSettings(
        model=ModelConfig(width=96, height=64),
        train=TrainSettings(epochs=5, batch=16, lr=5e-3),
        crops=TrainSettings(epochs=5, batch=16, lr=5e-3, crop=1.0),
    )
    m = SegmenterStage().run(_ctx(work, "segmenter", seg))
    assert m["epochs"] == 5 and m["crops_epochs"] == 5
    m = BundleStage().run(_ctx(work, "bundle", BundleSettings(calibration=24, latency_runs=10)))
    assert m["int8_ccr"] > 0.4 and abs(m["int8_ccr"] - m["fp32_ccr"]) < 0.05
    assert float(m["crops_int8_ccr"]) > 0.4
    bundle = work / "bundle"
    assert (bundle / "report" / "index.html").is_file()
    spec = load_bundle(bundle).spec
    assert spec.model.input.width == 96
    assert spec.model.roi is not None and spec.model.roi.input.width == 64

    _evalset(tmp_path / "evalset", renderer, 6)
    assert main(["eval", "segmenter", str(bundle), str(tmp_path / "evalset"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n"] == 6
    for p in ("fp32", "int8"):
        assert set(out[p]) >= {"ccr_mean", "iou_mean", "failures", "ms_median"}
        assert out[p]["ccr_mean"] > 0.3
        _check_size_figures(out[p], 6)
    assert 0.0 < out["box_baseline"]["ccr_mean"] < 1.0
    assert out["crops"]["int8"]["ccr_mean"] > 0.3 and out["crops"]["slack_m"] > 0

    # tampered copies are refused with a clear error, and eval exits 2 with one line
    bad = tmp_path / "bad_hash"
    shutil.copytree(bundle, bad)
    data = bytearray((bad / "model.int8.onnx").read_bytes())
    data[-1] ^= 0xFF
    (bad / "model.int8.onnx").write_bytes(bytes(data))
    with pytest.raises(InputError, match="sha256 mismatch"):
        load_bundle(bad)
    assert main(["eval", "segmenter", str(bad), str(tmp_path / "evalset"), "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "files.model.int8.onnx" in err[0]

    bad = tmp_path / "bad_shape"
    shutil.copytree(bundle, bad)
    meta = json.loads((bad / "bundle.json").read_text())
    meta["model"]["input"]["width"] = 128
    (bad / "bundle.json").write_text(json.dumps(meta))
    with pytest.raises(InputError, match=r"model\.input"):
        load_bundle(bad)
    renderer.close()
