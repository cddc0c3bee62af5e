"""Stage masks: boxes, background model, shadows, temporal repair, backends, on a sim capture."""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np
import numpy.typing as npt
import pytest

from nerfoot.errors import InputError
from nerfoot.formats.capture import Box, load_capture, load_truth, write_boxes
from nerfoot.geometry import mask_iou
from nerfoot.sim.capture import Placement, generate_capture
from nerfoot.sim.noise import DetectorNoise
from trainer.masks import classic
from trainer.masks.backends import make_backend
from trainer.masks.background import Background, masked_median
from trainer.masks.boxes import complete_boxes
from trainer.masks.edges import refine_edges
from trainer.masks.sam import SamOptions
from trainer.masks.shadows import ShadowModel, evidence
from trainer.masks.stage import PROFILES
from trainer.masks.temporal import repair_outliers
from trainer.masks.thin_parts import fill_unseen_holes, recover_thin_parts
from trainer.pipeline.runner import run_pipeline
from trainer.pipeline.stage import Progress


def test_missing_boxes_are_interpolated() -> None:
    boxes = {0: Box(0, 0, 10, 10), 4: Box(4, 8, 14, 18), 5: Box(5, 8, 15, 18)}
    out, given = complete_boxes(boxes, 7)
    assert given.tolist() == [True, False, False, False, True, True, False]
    np.testing.assert_allclose(out[2], [2, 4, 12, 14])
    np.testing.assert_allclose(out[6], out[5])


def test_blurred_edges_are_decided_at_half_blend() -> None:
    # A dark disk on a bright floor, blurred like a lens: a low difference threshold grows
    # the mask by about a pixel all round; the blend test puts the edge back.
    yy, xx = np.mgrid[0:80, 0:80]
    truth = (yy - 40.3) ** 2 + (xx - 39.6) ** 2 < 20.0**2
    sharp = np.where(truth[..., None], [40.0, 50.0, 60.0], [150.0, 190.0, 230.0])
    frame = cv2.GaussianBlur(sharp.astype(np.float32), (0, 0), 0.8)
    grown = np.linalg.norm(frame - [150.0, 190.0, 230.0], axis=2) > 15.0
    refined = refine_edges(frame, grown)
    assert mask_iou(grown, truth) < 0.93
    assert mask_iou(refined, truth) > 0.98


def test_masked_median_matches_nanmedian() -> None:
    rng = np.random.default_rng(0)
    stack = rng.integers(0, 256, (9, 5, 7, 3), dtype=np.uint8)
    valid = rng.random((9, 5, 7)) > 0.4
    valid[:, 0, 0] = False
    median, count = masked_median(stack, valid)
    ref = np.where(valid[..., None], stack.astype(float), np.nan)
    with np.errstate(all="ignore"), pytest.warns(RuntimeWarning):
        expected = np.nanmedian(ref, axis=0)
    ok = count > 0
    np.testing.assert_allclose(median[ok], expected[ok])
    assert count[0, 0] == 0 and not median[0, 0].any()


def test_a_shadow_darkens_but_keeps_chroma() -> None:
    background = np.full((4, 4, 3), (90.0, 140.0, 180.0), np.float32)
    frame = background.copy()
    frame[0] = background[0] * 0.7  # shadow: darker, same chromaticity
    frame[1] = (20.0, 200.0, 220.0)  # robot: another colour
    frame[2] = (15.0, 20.0, 25.0)  # dark robot part: far darker than a shadow
    diff, (shadow,) = evidence(frame, background, noise=5.0, shadows=(ShadowModel(),))
    assert shadow[0].all() and not shadow[1:].any()
    assert (diff[:3] > 4).all() and (diff[3] == 0).all()


def test_a_grey_wheel_over_never_seen_floor_is_robot(monkeypatch: pytest.MonkeyPatch) -> None:
    """Under the robot's near side the floor is never seen, and the later passes inpaint
    it from the shadowed ring around it: a grey wheel hardly differs from that, but its
    chromaticity is not the floor's; shadowed floor there keeps the floor's."""
    rng = np.random.default_rng(0)
    floor = np.full((60, 60, 3), (90.0, 140.0, 180.0), np.float32)
    seen = np.ones((60, 60), bool)
    seen[30:50, 10:50] = False
    inpainted = np.where(seen[..., None], floor, 0.45 * floor).astype(np.float32)
    frames_seen = seen.astype(np.int64)
    model = Background(image=inpainted, frames_seen=frames_seen, gains=np.ones((1, 3), np.float32))
    frame = floor.copy()
    frame[10:32, 10:50] = (20.0, 200.0, 220.0)  # the robot's body
    frame[32:46, 14:28] = 55.0  # a grey wheel, never-seen floor behind it
    frame[32:46, 34:48] = 0.5 * floor[0, 0]  # shadowed floor, never seen either
    frame = (frame + rng.normal(0.0, 3.0, frame.shape)).astype(np.float32)
    in_box = np.zeros((60, 60), bool)
    in_box[5:55, 5:55] = True
    backend = classic.ClassicBackend(classic.ClassicOptions(grabcut_iters=0))
    mask = backend._difference(frame, model, in_box, ~in_box, floor=floor, thin=False)
    assert mask[34:44, 16:26].all()
    assert not mask[34:44, 36:46].any()
    monkeypatch.setattr(classic, "UNSEEN_CHROMA_TOL", 1.0)
    before = backend._difference(frame, model, in_box, ~in_box, floor=floor, thin=False)
    assert before[34:44, 16:26].mean() < 0.1


def _scene(frames_seen: int, total: int, behind: tuple[float, float, float]) -> Background:
    """A 60x60 lit floor whose rows 30-50 (columns 10-50) were seen as floor in
    `frames_seen` of `total` frames, with background colour `behind` there."""
    floor = np.full((60, 60, 3), (90.0, 140.0, 180.0), np.float32)
    count = np.full((60, 60), total, np.int64)
    count[30:50, 10:50] = frames_seen
    image = floor.copy()
    image[30:50, 10:50] = behind
    return Background(image=image, frames_seen=count, gains=np.ones((total, 3), np.float32))


Region = tuple[slice, slice]


def _segment_scene(
    model: Background, parts: list[tuple[Region, tuple[float, float, float]]]
) -> npt.NDArray[np.bool_]:
    """The final pass's mask of a frame with a yellow body and `parts` painted over the
    lit floor, with noise; the robot may be anywhere in rows 5-55."""
    rng = np.random.default_rng(0)
    floor = np.full((60, 60, 3), (90.0, 140.0, 180.0), np.float32)
    frame = floor.copy()
    frame[10:30, 10:50] = (20.0, 200.0, 220.0)
    for region, colour in parts:
        frame[region] = colour
    frame = (frame + rng.normal(0.0, 3.0, frame.shape)).astype(np.float32)
    in_box = np.zeros((60, 60), bool)
    in_box[5:55, 5:55] = True
    backend = classic.ClassicBackend(classic.ClassicOptions(grabcut_iters=0))
    return backend._difference(frame, model, in_box, ~in_box, floor=floor, thin=False)


WHEEL: Region = (slice(32, 46), slice(14, 28))
BESIDE: Region = (slice(32, 46), slice(34, 48))
INSIDE: tuple[Region, Region] = (slice(34, 44), slice(16, 26)), (slice(34, 44), slice(36, 46))


class RarelySeen(NamedTuple):
    """A tyre and shadowed floor over floor seen in `frames_seen` of 30 frames (background
    `behind` there), and the rule without which the mask goes wrong."""

    frames_seen: int
    behind: tuple[float, float, float]
    tyre: tuple[float, float, float]
    beside: tuple[float, float, float]
    rule: tuple[str, float]
    without_it_loses_the_tyre: bool


@pytest.mark.parametrize(
    "case",
    [
        # Floor seen in a few frames, mostly in the robot's shadow, has a shadowed median: a
        # dark grey tyre is too close to it in brightness for the threshold, not in
        # chromaticity; up close too (cam1 seed 14 lost its near wheels' lower halves,
        # Session 17).
        RarelySeen(5, (63, 98, 126), (70, 75, 78), (63, 98, 126), ("RARELY_SEEN", 0.0), True),
        # Where no frame saw the floor its inpainted brightness is a guess: a shadow at 0.4
        # of it keeps the floor's chromaticity and is not robot; a dark grey tyre there
        # still is. With the usual shadow floor the shadow is taken for robot.
        RarelySeen(
            0, (90, 140, 180), (40, 45, 48), (36, 56, 72), ("UNSEEN_SHADOW_RATIO", 0.55), False
        ),
    ],
    ids=["rarely-seen-tyre", "never-seen-deep-shadow"],
)
def test_a_tyre_is_robot_and_shadowed_floor_is_not_where_the_floor_was_rarely_seen(
    monkeypatch: pytest.MonkeyPatch, case: RarelySeen
) -> None:
    model = _scene(case.frames_seen, 30, case.behind)
    parts = [(WHEEL, case.tyre), (BESIDE, case.beside)]
    mask = _segment_scene(model, parts)
    assert mask[INSIDE[0]].all()
    assert not mask[INSIDE[1]].any()
    monkeypatch.setattr(classic, *case.rule)
    without = _segment_scene(model, parts)
    if case.without_it_loses_the_tyre:
        assert without[INSIDE[0]].mean() < 0.1
    else:
        assert without[INSIDE[1]].all()


def test_a_thin_bar_next_to_the_robot_is_recovered() -> None:
    # A 1-px bumper along the body's edge differs from the floor but was dropped; a
    # differing speck 3 px away is not the robot's.
    mask = np.zeros((30, 30), dtype=bool)
    mask[10:20, 10:20] = True
    difference = mask.copy()
    difference[20, 10:20] = True
    difference[23, 15] = True
    out = recover_thin_parts(mask, difference)
    assert out[20, 10:20].all()
    assert not out[23, 15]
    assert (out & ~difference).sum() == 0


def test_holes_over_never_seen_background_are_filled() -> None:
    mask = np.zeros((30, 30), dtype=bool)
    mask[5:25, 5:25] = True
    mask[8:12, 8:12] = False  # over background no frame saw: a robot part read as floor
    mask[15:19, 15:19] = False  # over seen background: a real gap
    mask[0:25, 20:23] = False  # open to the edge: not a hole
    seen = np.ones_like(mask)
    seen[0:14, 0:14] = False
    seen[0:25, 20:23] = False
    out = fill_unseen_holes(mask, seen)
    assert out[8:12, 8:12].all()
    assert not out[15:19, 15:19].any()
    assert not out[0:25, 20:23].any()


def test_temporal_repair_replaces_an_outlier_frame() -> None:
    masks = np.zeros((5, 20, 20), dtype=bool)
    masks[:, 5:15, 5:15] = True
    masks[2] = False
    masks[2, 0:3, 0:3] = True
    out, repaired = repair_outliers(masks)
    assert repaired == [2]
    assert mask_iou(out[2], masks[1]) == 1.0


def test_sam_backend_needs_a_checkpoint_on_disk(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="NERFOOT_SAM_CHECKPOINT"):
        make_backend("sam", SamOptions())
    with pytest.raises(InputError, match="checkpoint file is missing"):
        make_backend("sam", SamOptions(checkpoint=str(tmp_path / "sam_vit_b.pth")))
    with pytest.raises(InputError, match="unknown mask backend"):
        make_backend("nope", SamOptions())


@pytest.fixture(scope="module")
def sparse_capture(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small simulated capture with 10 % of its boxes missing (two of them in a row)."""
    out = tmp_path_factory.mktemp("cap") / "husky"
    generate_capture(
        out,
        frames=40,
        seed=5,
        placement=Placement(width=320, height=240),
        detector=DetectorNoise(missing_prob=0.0),
    )
    boxes = load_capture(out).boxes
    write_boxes(out / "boxes.csv", {f: b for f, b in boxes.items() if f not in {3, 17, 18, 31}})
    return out


@pytest.mark.slow
def test_masks_with_ten_percent_of_boxes_missing(sparse_capture: Path, tmp_path: Path) -> None:
    rows = (sparse_capture / "boxes.csv").read_text().strip().splitlines()[1:]
    assert len(rows) == 36
    summary = run_pipeline(sparse_capture, tmp_path / "work", until="masks")
    stage = summary.stages[0]
    assert stage.metrics["boxes_missing"] == 40 - len(rows)
    assert any("no box: interpolated" in n for n in stage.notes)
    truth = load_truth(sparse_capture)
    ious = [
        mask_iou(
            cv2.imread(str(tmp_path / "work" / "masks" / f"{f:06d}.png"), 0) > 0, truth.mask(f) > 0
        )
        for f in range(40)
    ]
    # 320x240: a 1-pixel boundary error costs more IoU than at 640x480 (0.98 there).
    assert np.mean(ious) > 0.8 and min(ious) > 0.6
    state = json.loads((tmp_path / "work" / ".nerfoot" / "state" / "masks.json").read_text())
    assert state["metrics"] == stage.metrics
    assert state["settings"] == PROFILES["quick"].model_dump(mode="json")
    assert state["settings"]["classic"]["grabcut_iters"] == 2


@pytest.mark.slow
def test_masks_do_not_depend_on_the_threads(
    sparse_capture: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Frames are segmented in a thread pool; each must come out as it would alone.
    capture = load_capture(sparse_capture)
    frames = capture.load_frames()[:12]
    boxes, _ = complete_boxes(capture.boxes, 12)
    out = []
    for threads in ("1", "3"):
        monkeypatch.setenv("NERFOOT_THREADS", threads)
        out.append(
            classic.ClassicBackend().segment(frames, boxes, Progress("masks", enabled=False))
        )
    np.testing.assert_array_equal(out[0], out[1])
