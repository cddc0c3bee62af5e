"""Footprint quality of a bundle's models on an evaluation set (SPEC `eval segmenter`).

Runs in onnxruntime only (no torch). For each image: the predicted mask at the image's
size against the ground-truth footprint mask (CCR, IoU, failure = no component of at
least 0.1 % of the image), the heading error, and the network's latency. The
bounding-box baseline rasterises the robot's image box (its 3D box, footprint box x
height, projected) as the mask, which is what box-based control uses.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from edge_runtime.config import CropsConfig
from edge_runtime.perception.crops import robot_window_at
from edge_runtime.perception.segmenter import Segmenter
from nerfoot.formats.bundle import Bundle, Precision
from nerfoot.formats.evalset import EvalSet
from nerfoot.geometry import Pose2D, ccr, has_footprint, heading_in_camera, mask_iou
from nerfoot.geometry.polygon import rasterize
from nerfoot.geometry.window import prism_corners
from trainer.dataset.renderer import image_box
from trainer.dataset.sampling import robot_transform
from trainer.segmenter.infer import DEFAULT_THREADS, InputContract, OnnxSegmenter

log = logging.getLogger(__name__)

SIZE_BUCKETS_PX: tuple[tuple[str, float, float], ...] = (
    ("<2000", 0.0, 2000.0),
    ("2000-5000", 2000.0, 5000.0),
    ("5000-10000", 5000.0, 10000.0),
    (">10000", 10000.0, float("inf")),
)
"""The SPEC's footprint-size buckets, in camera pixels of the true footprint: small robots
far away are where a segmenter's outline is guessed more than seen."""
VISIBILITY_BUCKETS: tuple[tuple[str, float, float], ...] = (
    ("<0.5", 0.0, 0.5),
    ("0.5-0.75", 0.5, 0.75),
    ("0.75-0.99", 0.75, 0.99),
    (">=0.99", 0.99, float("inf")),
)
"""Buckets of an item's `visible_fraction` (of the robot's silhouette no occluder hides),
where the evaluation set gives one: the label is the whole footprint either way."""


def segmenters(
    bundle: Bundle, precisions: Sequence[Precision], threads: int
) -> dict[str, OnnxSegmenter]:
    """One onnxruntime segmenter per precision of the bundle."""
    spec = bundle.spec.model
    contract = InputContract(
        spec.input.width, spec.input.height, spec.input.mean, spec.input.std, spec.input.order
    )
    outputs = (spec.outputs.footprint_logits, spec.outputs.heading)
    return {
        p: OnnxSegmenter(bundle.model_path(p), contract, outputs, spec.threshold, threads)
        for p in precisions
    }


def box_mask(bundle: Bundle, evalset: EvalSet, pose: Pose2D) -> np.ndarray[Any, Any]:
    """The robot's image bounding box (its projected 3D box) filled as a mask."""
    cam = evalset.camera
    corners = prism_corners(bundle.footprint, bundle.spec.robot.height_m)
    box = image_box(cam, evalset.T_cam_world @ robot_transform(pose), corners)
    if box is None:
        return np.zeros((cam.height, cam.width), np.uint8)
    x0, y0, x1, y1 = box
    return rasterize(
        np.array([[x0, y0], [x1 - 1, y0], [x1 - 1, y1 - 1], [x0, y1 - 1]], float),
        cam.width,
        cam.height,
    )


@dataclass
class _Scores:
    """One model's per-image figures on an evaluation set, and their summary."""

    ccr: list[float] = field(default_factory=list)
    iou: list[float] = field(default_factory=list)
    failures: int = 0
    ms: list[float] = field(default_factory=list)
    heading_err_deg: list[float] = field(default_factory=list)
    truth_px: list[int] = field(default_factory=list)
    visible: list[float] = field(default_factory=list)
    """each image's visible fraction (NaN where the set gives none)"""
    area_ratio: list[float] = field(default_factory=list)
    """predicted / true footprint area per image (the fat bias when above 1)"""

    def add(
        self,
        pred: npt.NDArray[np.bool_],
        truth: npt.NDArray[np.bool_],
        *,
        heading: float,
        true_heading: float,
        ms: float,
        visible: float | None = None,
    ) -> float:
        """Score one prediction; its CCR (0 where no footprint was found: a failure)."""
        found = has_footprint(pred)
        c = ccr(pred, truth) if found else 0.0
        self.ccr.append(c)
        self.iou.append(mask_iou(pred, truth))
        self.failures += int(not found)
        self.ms.append(ms)
        truth_px = int(np.count_nonzero(truth))
        self.truth_px.append(truth_px)
        self.visible.append(float("nan") if visible is None else visible)
        if truth_px:
            self.area_ratio.append(float(np.count_nonzero(pred)) / truth_px)
        d = heading - true_heading
        self.heading_err_deg.append(abs(np.degrees(np.arctan2(np.sin(d), np.cos(d)))))
        return c

    def summary(self) -> dict[str, Any]:
        """SPEC's per-model figures."""
        ccrs, ms, herr = self.ccr, self.ms, self.heading_err_deg
        return {
            "ccr_mean": float(np.mean(ccrs)) if ccrs else 0.0,
            "ccr_min": float(np.min(ccrs)) if ccrs else 0.0,
            "iou_mean": float(np.mean(self.iou)) if self.iou else 0.0,
            "failures": self.failures,
            "ms_median": float(np.median(ms)) if ms else 0.0,
            "ms_p99": float(np.percentile(ms, 99)) if ms else 0.0,
            "ms_p10": float(np.percentile(ms, 10)) if ms else 0.0,
            "heading_err_deg_median": float(np.median(herr)) if herr else 0.0,
            "area_ratio_median": float(np.median(self.area_ratio)) if self.area_ratio else 0.0,
            "by_size": self._by(self.truth_px, SIZE_BUCKETS_PX),
            **(
                {"by_visibility": self._by(self.visible, VISIBILITY_BUCKETS)}
                if not np.all(np.isnan(self.visible))
                else {}
            ),
        }

    def _by(
        self, values: list[float] | list[int], buckets: tuple[tuple[str, float, float], ...]
    ) -> dict[str, dict[str, float | int]]:
        """CCR and IoU per bucket of `values` (only the buckets that hold an image)."""
        px = np.asarray(values, dtype=np.float64)
        ccrs, ious = np.asarray(self.ccr), np.asarray(self.iou)
        out: dict[str, dict[str, float | int]] = {}
        for name, lo, hi in buckets:
            inside = (px >= lo) & (px < hi)
            if inside.any():
                out[name] = {
                    "n": int(inside.sum()),
                    "ccr_mean": float(ccrs[inside].mean()),
                    "iou_mean": float(ious[inside].mean()),
                }
        return out


def crop_quality(
    bundle: Bundle,
    evalset: EvalSet,
    precisions: Sequence[Precision],
    *,
    threads: int = DEFAULT_THREADS,
    track: Callable[[Iterable[int]], Iterable[int]] = lambda it: it,
) -> dict[str, Any]:
    """The crop model's quality per precision as the gateway runs it on a tracked robot:
    each image's window around the robot's true pose, give or take the gateway's default
    slack (`CropsConfig.slack_m`), the mask in camera pixels against the truth."""
    rule = bundle.spec.model.roi
    assert rule is not None
    prism = prism_corners(bundle.footprint, bundle.spec.robot.height_m)
    slack = CropsConfig().slack_m
    models = {p: Segmenter(bundle, p, threads) for p in precisions}
    for m in models.values():
        m.warm_up()
    scores = {p: _Scores() for p in models}
    for i in track(range(len(evalset))):
        item = evalset.items[i]
        bgr = np.ascontiguousarray(evalset.image(i))
        truth = evalset.mask(i) > 0
        pose = Pose2D(item.x, item.y, item.yaw_rad)
        window = robot_window_at(
            evalset.camera, evalset.T_cam_world, prism, pose, slack_m=slack, rule=rule
        )
        true_heading = heading_in_camera(evalset.T_cam_world, item.yaw_rad)
        for p, m in models.items():
            if window is None:
                scores[p].failures += 1
                continue
            seg = m.infer_window(bgr, window)
            scores[p].add(
                seg.full_mask(),
                truth,
                heading=seg.heading,
                true_heading=true_heading,
                ms=1e3 * seg.seconds,
                visible=item.extra.get("visible_fraction"),
            )
    return {**{p: a.summary() for p, a in scores.items()}, "slack_m": slack}


def evaluate_bundle(
    bundle: Bundle,
    evalset: EvalSet,
    precisions: Sequence[Precision] = ("fp32", "int8"),
    *,
    threads: int = DEFAULT_THREADS,
    warmup: int = 10,
    track: Callable[[Iterable[int]], Iterable[int]] = lambda it: it,
    keep: int = 0,
) -> dict[str, Any]:
    """SPEC's `eval segmenter` object: n, and per precision CCR/IoU/failures/latency;
    plus `box_baseline`, the crop model's figures (`crops`, `crop_quality`) where the
    bundle has one, and, with `keep`, the first `keep` predictions for figures."""
    models = segmenters(bundle, precisions, threads)
    first = evalset.image(0)[..., ::-1]
    for m in models.values():  # warm-up: first runs allocate and are not representative
        for _ in range(warmup):
            m.predict(np.ascontiguousarray(first))
    scores = {p: _Scores() for p in models}
    box_ccr, box_iou, per_image, kept = [], [], [], []
    for i in track(range(len(evalset))):
        item = evalset.items[i]
        rgb = np.ascontiguousarray(evalset.image(i)[..., ::-1])
        truth = evalset.mask(i) > 0
        pose = Pose2D(item.x, item.y, item.yaw_rad)
        true_heading = heading_in_camera(evalset.T_cam_world, item.yaw_rad)
        row: dict[str, Any] = {"image": item.image}
        for p, m in models.items():
            pred, heading, ms = m.predict(rgb)
            row[p] = scores[p].add(
                pred,
                truth,
                heading=heading,
                true_heading=true_heading,
                ms=ms,
                visible=item.extra.get("visible_fraction"),
            )
            if i < keep and p == precisions[-1]:
                kept.append((rgb, truth, pred))
        box = box_mask(bundle, evalset, pose) > 0
        box_ccr.append(ccr(box, truth))
        box_iou.append(mask_iou(box, truth))
        per_image.append(row)
    out: dict[str, Any] = {"n": len(evalset)}
    out.update({p: a.summary() for p, a in scores.items()})
    out["box_baseline"] = {"ccr_mean": float(np.mean(box_ccr)), "iou_mean": float(np.mean(box_iou))}
    if bundle.spec.model.roi is not None:
        out["crops"] = crop_quality(bundle, evalset, precisions, threads=threads, track=track)
    out["threads"] = threads
    out["per_image"] = per_image
    if keep:
        out["_samples"] = kept
    return out
