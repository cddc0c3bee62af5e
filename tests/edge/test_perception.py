"""A real bundle in onnxruntime: footprint mask -> floor -> fitted pose; tracker; handover."""

from __future__ import annotations

import math

import pytest

from edge_runtime.perception.handover import Handover
from edge_runtime.perception.pose import PoseFitter
from edge_runtime.perception.segmenter import Segmenter
from edge_runtime.perception.tracker import Tracker
from edge_runtime.synthetic.scene import SyntheticScene
from nerfoot.formats.bundle import Bundle
from nerfoot.geometry import Pose2D

pytestmark = pytest.mark.gateway


def _err(a: float, b: float) -> float:
    return abs(math.atan2(math.sin(a - b), math.cos(a - b)))


@pytest.mark.parametrize("precision", ["int8", "fp32"])
def test_pose_from_a_real_model(bundle: Bundle, scene: SyntheticScene, precision: str) -> None:
    seg = Segmenter(bundle, precision, threads=1)  # type: ignore[arg-type]
    seg.warm_up()
    assert seg.ready
    cal = bundle.camera("cam0")
    fitter = PoseFitter("cam0", cal.camera, cal.T_cam_floor, bundle.footprint)
    # the same outline facing both ways: only the heading output tells them apart
    for truth in (Pose2D(1.2, 0.3, 0.4), Pose2D(1.2, 0.3, 0.4 + math.pi), Pose2D(0.8, -0.6, -1.6)):
        out = seg.infer(scene.render([truth]))
        obs = fitter.observe(out, 0.0)
        assert len(obs) == 1
        pose = obs[0].pose
        assert math.hypot(pose.x - truth.x, pose.y - truth.y) < 0.04
        assert _err(pose.yaw, truth.yaw) < math.radians(6)
        assert obs[0].confidence > 0.8


def test_no_robot_no_observation(bundle: Bundle, scene: SyntheticScene) -> None:
    seg = Segmenter(bundle, "int8", threads=1)
    cal = bundle.camera("cam0")
    out = seg.infer(scene.render([]))
    fitter = PoseFitter("cam0", cal.camera, cal.T_cam_floor, bundle.footprint)
    assert fitter.observe(out, 0.0) == []
    assert not out.full_mask().any()


def test_roi_matches_a_full_resize(bundle: Bundle, scene: SyntheticScene) -> None:
    import cv2
    import numpy as np

    out = Segmenter(bundle, "fp32", threads=1).infer(scene.render([Pose2D(1.0, 0.0, 0.3)]))
    full = cv2.resize(out.logits, out.image_size, interpolation=cv2.INTER_LINEAR)
    tol = 0.02 * float(np.abs(full).max())
    np.testing.assert_allclose(out.roi(0, 0, 640, 480), full, atol=tol)
    np.testing.assert_allclose(out.roi(100, 50, 300, 200), full[50:200, 100:300], atol=tol)


def _tracker(confirm_hits: int = 1) -> Tracker:
    return Tracker(0.3, 0.5, confirm_hits=confirm_hits)


def test_tracker_gates_and_loses() -> None:
    tr = _tracker()
    for i in range(5):
        assert tr.update(Pose2D(0.1 * i, 0.0, 0.0), t=0.1 * i, confidence=0.9)
    assert tr.track is not None and tr.track.vx == pytest.approx(1.0, abs=0.3)
    assert not tr.update(Pose2D(3.0, 0.0, 0.0), t=0.5, confidence=0.9)  # a jump: gated out
    assert tr.alive(0.8) and not tr.alive(1.0)
    assert tr.update(Pose2D(3.0, 0.0, 0.0), t=1.5, confidence=0.9)  # lost, then re-acquired


@pytest.mark.parametrize(
    "bad",
    [
        {"pose": Pose2D(math.nan, 0.0, 0.0)},
        {"pose": Pose2D(0.5, math.inf, 0.0)},
        {"pose": Pose2D(0.5, 0.0, math.nan)},
        {"confidence": math.nan},
    ],
    ids=["nan_x", "inf_y", "nan_yaw", "nan_confidence"],
)
def test_tracker_refuses_non_finite_measurements(bad: dict[str, object]) -> None:
    """NaN fails every gate comparison: without the check it would pass and keep the track
    alive for ever (issue 25, finding 8)."""
    tr = _tracker()
    assert not tr.update(**{"pose": Pose2D(0.5, 0.0, 0.0), "t": 0.0, "confidence": 0.9, **bad})  # type: ignore[arg-type]
    assert tr.track is None  # a first measurement that is not finite starts no track
    assert tr.update(Pose2D(0.5, 0.0, 0.0), t=0.1, confidence=0.9)
    for i in range(2, 20):  # only non-finite measurements from now on
        assert not tr.update(
            **{"pose": Pose2D(0.5, 0.0, 0.0), "t": 0.1 * i, "confidence": 0.9, **bad}
        )  # type: ignore[arg-type]
    track = tr.track
    assert track is not None and track.rejected == 18
    assert all(math.isfinite(v) for v in (track.pose.x, track.pose.y, track.pose.yaw, track.vx))
    assert not tr.alive(1.9)  # the track times out: lost_track follows


def test_a_new_track_confirms_on_agreeing_frames_without_a_heading_hint() -> None:
    tr = _tracker(confirm_hits=3)
    assert tr.update(Pose2D(1.0, 0.0, 0.0), t=0.0, confidence=0.9)
    assert not tr.confirmed() and tr.predicted_yaw(0.05) is None  # the fit takes its own
    assert tr.update(Pose2D(1.0, 0.0, math.pi), t=0.1, confidence=0.9)  # a half-turn flip
    assert tr.track is not None and tr.track.hits == 1  # started afresh from the flip
    assert tr.track.pose.yaw == pytest.approx(math.pi)
    for i in (2, 3):
        assert tr.update(Pose2D(1.0, 0.0, math.pi), t=0.1 * i, confidence=0.9)
    assert tr.confirmed() and tr.predicted_yaw(0.35) == pytest.approx(math.pi)
    assert not tr.update(Pose2D(1.0, 0.0, 0.0), t=0.4, confidence=0.9)  # confirmed: gated


def test_a_suspended_track_stands_still_and_confirms_afresh() -> None:
    """Issue 31's soak: the camera dropped while the robot drove at 0.5 m/s; the gateway
    stopped it, but the old velocity would have carried the track on past the robot."""
    tr = _tracker(confirm_hits=3)
    for i in range(6):
        assert tr.update(Pose2D(0.05 * i, 0.0, 0.0), t=0.1 * i, confidence=0.9)
    assert tr.confirmed() and tr.track is not None and tr.track.vx > 0.3
    tr.suspend()
    assert not tr.confirmed() and tr.predicted_yaw(0.6) is None
    for i in range(3):
        assert tr.update(Pose2D(0.27, 0.0, 0.0), t=0.9 + 0.1 * i, confidence=0.9)
    assert tr.confirmed() and tr.track.pose.x == pytest.approx(0.27, abs=0.005)


def test_handover_with_hysteresis() -> None:
    a, b = _tracker(), _tracker()
    a.update(Pose2D(0, 0, 0), 0.0, 0.9)
    b.update(Pose2D(0, 0, 0), 0.0, 0.9)
    h = Handover("r1")
    assert h.choose({"a": a, "b": b}, {"a": 100.0, "b": 90.0}, 0.1) == "a"
    assert h.choose({"a": a, "b": b}, {"a": 100.0, "b": 120.0}, 0.1) == "a"  # not clearly better
    assert h.choose({"a": a, "b": b}, {"a": 100.0, "b": 200.0}, 0.1) == "b"
    b.update(Pose2D(0, 0, 0), 0.4, 0.9)
    assert h.choose({"a": a, "b": b}, {"a": 100.0, "b": 10.0}, 0.7) == "b"  # a is lost
    assert h.handovers == 1


@pytest.fixture(scope="module")
def crop_bundle(tmp_path_factory: pytest.TempPathFactory) -> Bundle:
    from edge_runtime.synthetic.model import make_synthetic_bundle
    from edge_runtime.synthetic.scene import default_camera
    from tests.edge.conftest import FOOTPRINT

    root = tmp_path_factory.mktemp("crops") / "bundle"
    return make_synthetic_bundle(root, {"cam0": default_camera()}, FOOTPRINT, crop_size=96)


def test_a_robot_fitted_in_its_crop_window_where_the_full_frame_put_it(
    crop_bundle: Bundle, scene: SyntheticScene
) -> None:
    from edge_runtime.perception.crops import robot_window_at
    from nerfoot.geometry.window import prism_corners

    seg = Segmenter(crop_bundle, "int8", threads=1)
    assert seg.roi is not None and seg.crop_size == 96
    cal = crop_bundle.camera("cam0")
    fitter = PoseFitter("cam0", cal.camera, cal.T_cam_floor, crop_bundle.footprint)
    prism = prism_corners(crop_bundle.footprint, crop_bundle.spec.robot.height_m)
    for truth in (Pose2D(1.2, 0.3, 0.4), Pose2D(2.5, -0.8, 2.0)):
        image = scene.render([truth])
        full = fitter.observe(seg.infer(image), 0.0)[0].pose
        # predicted 5 cm off: the window holds the robot anyway
        guess = Pose2D(truth.x + 0.05, truth.y - 0.05, truth.yaw)
        window = robot_window_at(
            fitter.camera, cal.T_cam_floor, prism, guess, slack_m=0.1, rule=seg.roi
        )
        assert window is not None
        out = seg.infer_window(image, window)
        crop = fitter.observe(out, 0.0, yaw_hints=[truth.yaw])[0].pose
        assert math.hypot(crop.x - truth.x, crop.y - truth.y) < 0.03
        assert math.hypot(crop.x - full.x, crop.y - full.y) < 0.03
        # nothing outside the window is footprint
        mask = out.full_mask()
        u1, v1 = window.u0 + window.side, window.v0 + window.side
        assert not mask[:, : max(0, int(window.u0) - 1)].any()
        assert not mask[int(v1) + 2 :, :].any() and not mask[:, int(u1) + 2 :].any()


def test_the_pipeline_crops_a_tracked_robot_and_checks_the_full_frame(
    crop_bundle: Bundle, scene: SyntheticScene
) -> None:
    from concurrent.futures import ThreadPoolExecutor

    from edge_runtime.config import CropsConfig
    from edge_runtime.loaded import CameraModel
    from edge_runtime.pipeline import CameraPipeline
    from edge_runtime.sources.base import Frame
    from nerfoot.geometry.window import prism_corners

    seg = Segmenter(crop_bundle, "int8", threads=1)
    cal = crop_bundle.camera("cam0")
    model = CameraModel(
        cal,
        PoseFitter("cam0", cal.camera, cal.T_cam_floor, crop_bundle.footprint),
        None,  # type: ignore[arg-type]  (perception needs no floor)
        prism_corners(crop_bundle.footprint, crop_bundle.spec.robot.height_m),
    )
    tracker = _tracker(confirm_hits=3)
    pipe = CameraPipeline(
        name="cam0",
        config=None,  # type: ignore[arg-type]
        reader=None,  # type: ignore[arg-type]
        model=model,
        trackers={"r": tracker},
        pool=ThreadPoolExecutor(1),
        crops=CropsConfig(enabled=True, full_frame_every=5),
    )
    windowed = []
    for k in range(15):
        t = 0.1 * k
        truth = Pose2D(1.0 + 0.05 * k, 0.2, 0.3)  # 0.5 m/s along x
        per = pipe.perceive(seg, Frame("cam0", scene.render([truth]), t, k), {"r": None})
        windowed.append(per.segmentations[0].window is not None)
        obs = per.observations[0]
        assert math.hypot(obs.pose.x - truth.x, obs.pose.y - truth.y) < 0.03
        tracker.update(obs.pose, t, obs.confidence)
    pipe.pool.shutdown()
    # full frames until the track is confirmed (3 hits), then crops with a check every 5th
    assert windowed[:3] == [False] * 3
    assert windowed[3:] == [True, True, True, True, False] * 2 + [True, True]


def test_a_window_only_for_a_confirmed_track_and_wider_for_a_faster_robot(
    crop_bundle: Bundle,
) -> None:
    from edge_runtime.perception.crops import tracked_window
    from nerfoot.geometry.window import prism_corners

    cal = crop_bundle.camera("cam0")
    rule = crop_bundle.spec.model.roi
    assert rule is not None
    prism = prism_corners(crop_bundle.footprint, crop_bundle.spec.robot.height_m)

    def window(tracker: Tracker, t: float) -> float | None:
        w = tracked_window(
            tracker,
            t,
            camera=cal.camera,
            T_cam_floor=cal.T_cam_floor,
            corners=prism,
            rule=rule,
            slack_m=0.1,
            slack_s=0.2,
        )
        return None if w is None else w.side

    slow, fast = _tracker(confirm_hits=2), _tracker(confirm_hits=2)
    slow.update(Pose2D(1.5, 0.0, 0.0), 0.0, 0.9)
    assert window(slow, 0.05) is None  # tentative: the full frame finds it
    for k in range(1, 4):
        slow.update(Pose2D(1.5 + 0.01 * k, 0.0, 0.0), 0.1 * k, 0.9)
        fast.update(Pose2D(1.5 + 0.1 * k, 0.0, 0.0), 0.1 * k, 0.9)
    a, b = window(slow, 0.35), window(fast, 0.35)
    assert a is not None and b is not None and b > a
    assert window(slow, 10.0) is None  # lost
