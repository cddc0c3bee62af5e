"""`nerfoot calibrate`: a tiny capture of the bundle's robot in another camera adds that
camera; every refusal (another robot, an unposeable capture, a bad or taken name, bad
input) leaves the bundle byte-identical."""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pytest

from edge_runtime.synthetic.model import make_synthetic_bundle
from nerfoot.cli import main
from nerfoot.errors import InputError
from nerfoot.formats.bundle import load_bundle
from nerfoot.formats.capture import load_capture, load_truth
from nerfoot.geometry import Footprint, floor_homography
from nerfoot.sim.capture import Placement, generate_capture
from trainer.calibrate import CalibrateOptions, calibrate
from trainer.calibrate.evaluate import evaluate_calibration
from trainer.pipeline import registry
from trainer.poses.stage import PosesSettings, PosesStage

ROBOT_SCALE_OTHER = 0.6
"""The "other robot" bundle: the capture's robot shrunk to 60 % (beyond the 30 % check)."""


class FastPoses(PosesStage):
    """Stage poses without the photometric and scene-line refinements: seconds, not minutes,
    on a tiny capture (the silhouettes alone pose it)."""

    profiles: Mapping[str, PosesSettings] = {
        "quick": PosesStage.profiles["quick"].model_copy(
            update={"views": 12, "refine_iters": 10, "photometric": None, "scene_lines": False}
        )
    }


FAST_STAGES = {"masks": "trainer.masks.stage:MasksStage", "poses": f"{__name__}:FastPoses"}


@pytest.fixture(scope="module")
def capture(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("calcap") / "cam2"
    generate_capture(
        out, camera="cam2", frames=36, seed=5, placement=Placement(width=320, height=240)
    )
    return out


def _robot(capture: Path) -> tuple[Footprint, float]:
    obj = json.loads((capture / "truth" / "footprint.json").read_text())
    return Footprint.from_json(obj["polygon_m"]), float(obj["height_m"])


def _bundle(root: Path, capture: Path, scale: float = 1.0) -> Path:
    """A bundle of the capture's robot (its truth footprint and height, times `scale`)
    with one camera, `cam1`, somewhere else."""
    footprint, height = _robot(capture)
    cam = load_capture(capture).camera
    T = np.asarray(load_truth(capture / "truth").T_cam_floor)
    shrunk = Footprint(footprint.points * scale)
    make_synthetic_bundle(root, {"cam1": (cam, T)}, shrunk, height_m=height * scale)
    return root


def _snapshot(root: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(root.iterdir()) if p.is_file()}


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory, capture: Path) -> Path:
    """One work folder for the module: masks and poses run once, later calls skip them."""
    return tmp_path_factory.mktemp("calwork")


def _options(work: Path, **over: object) -> CalibrateOptions:
    return CalibrateOptions(work=work, stages=FAST_STAGES, **over)  # type: ignore[arg-type]


def test_calibrate_adds_the_camera(capture: Path, work: Path, tmp_path: Path) -> None:
    root = _bundle(tmp_path / "bundle", capture)
    result = calibrate(capture, root, _options(work))
    bundle = load_bundle(root)  # hashes and models verify
    assert set(bundle.cameras) == {"cam1", "cam2"} and result.name == "cam2"
    cam = bundle.camera("cam2")
    np.testing.assert_allclose(cam.H_img_floor, floor_homography(cam.camera.K, cam.T_cam_floor))
    figures = bundle.spec.metrics["calibration"]["cam2"]
    assert figures["prism_iou_mean"] > 0.6
    # every posed frame went through the daemon's segmenter and fit: found, or missed
    seen = figures["perception"]
    assert seen["frames"] + seen["missed"] == figures["frames_posed"]
    assert cam.pose_error_px == seen["pose_error_px"]
    scores = evaluate_calibration(root, "cam2", capture / "truth")
    assert scores["camera_height_error_pct"] < 1.0  # the capture states the camera height
    # Silhouettes alone (no scene lines, no photometric refinement) on 36 frames of 320x240:
    # 3.0 deg; the real stage's figures are in docs/calibrate.md.
    assert scores["tilt_error_deg"] < 5.0
    assert scores["footprint_ccr_mean"] > 0.85  # 0.92 here


def test_cli_json_and_force(
    capture: Path,
    work: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(registry.STAGES, "poses", FAST_STAGES["poses"])
    root = _bundle(tmp_path / "bundle", capture)
    args = ["calibrate", str(capture), "--bundle", str(root), "--work", str(work)]
    assert main([*args, "--name", "side", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["name"] == "side" and set(out["camera"]) >= {"K", "dist", "T_cam_floor"}
    before = _snapshot(root)
    assert main([*args, "--name", "side"]) == 2
    assert "already in the bundle" in capsys.readouterr().err
    assert _snapshot(root) == before
    # Without --work, masks and poses run in a temporary folder that is gone afterwards.
    temp = set(Path(tempfile.gettempdir()).glob("nerfoot-calibrate-*"))
    assert (
        main(["calibrate", str(capture), "--bundle", str(root), "--name", "side", "--force"]) == 0
    )
    assert set(load_bundle(root).cameras) == {"cam1", "side"}
    assert set(Path(tempfile.gettempdir()).glob("nerfoot-calibrate-*")) == temp
    assert (
        main(
            ["eval", "calibration", str(root), "--camera", "side", str(capture / "truth"), "--json"]
        )
        == 0
    )
    assert json.loads(capsys.readouterr().out)["frames"] == 36


@pytest.mark.parametrize("name", ["", "a/b", "..", "x" * 65])
def test_bad_names_are_refused(
    capture: Path, work: Path, tmp_path: Path, name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    root = _bundle(tmp_path / "bundle", capture)
    before = _snapshot(root)
    args = ["calibrate", str(capture), "--bundle", str(root), "--name", name]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "--name" in err and len(err.splitlines()) == 1
    assert _snapshot(root) == before


def test_another_robot_is_refused(capture: Path, work: Path, tmp_path: Path) -> None:
    root = _bundle(tmp_path / "bundle", capture, scale=ROBOT_SCALE_OTHER)
    before = _snapshot(root)
    with pytest.raises(InputError, match="another robot") as info:
        calibrate(capture, root, _options(work))
    assert str(capture) in str(info.value) and "\n" not in str(info.value)
    assert _snapshot(root) == before


def test_unposeable_capture_is_refused(capture: Path, tmp_path: Path) -> None:
    """Every box a few pixels of the image's corner, away from the robot: no silhouette
    to pose."""
    blind = tmp_path / "blind"
    shutil.copytree(capture, blind, ignore=shutil.ignore_patterns("truth"))
    boxes = blind / "boxes.csv"
    header, *rows = boxes.read_text().splitlines()
    corner = [f"{row.split(',')[0]},0,0,4,4" for row in rows]
    boxes.write_text("\n".join([header, *corner]) + "\n")
    root = _bundle(tmp_path / "bundle", capture)
    before = _snapshot(root)
    with pytest.raises(InputError, match="cannot be posed") as info:
        calibrate(blind, root, _options(tmp_path / "work"))
    assert str(blind) in str(info.value)
    assert _snapshot(root) == before


def test_bad_input_is_refused(
    capture: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = _bundle(tmp_path / "bundle", capture)
    before = _snapshot(root)
    assert main(["calibrate", str(tmp_path / "nothing"), "--bundle", str(root)]) == 2
    assert "capture folder is missing" in capsys.readouterr().err
    assert main(["calibrate", str(capture), "--bundle", str(tmp_path / "none")]) == 2
    assert "bundle.json" in capsys.readouterr().err
    assert _snapshot(root) == before


def test_a_tampered_bundle_is_not_extended(capture: Path, work: Path, tmp_path: Path) -> None:
    """add_camera verifies the hashes first: a swapped model file stops it, nothing written."""
    root = _bundle(tmp_path / "bundle", capture)
    (root / "model.int8.onnx").write_bytes(b"not the model")
    before = _snapshot(root)
    with pytest.raises(InputError, match="sha256 mismatch"):
        calibrate(capture, root, _options(work, name="side"))
    assert _snapshot(root) == before
