"""Stage bundle of `nerfoot train`: export, quantise, evaluate, report, write the bundle."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from pydantic import Field

from edge_runtime.perception.segmenter import logit
from nerfoot.formats.bundle import RoiModel, write_bundle
from nerfoot.formats.poses import read_poses
from nerfoot.geometry import Footprint, ccr, has_footprint, mask_iou
from trainer.bundle.report import Overlay, write_report
from trainer.bundle.views import downward_view
from trainer.calibrate.perception import record_pose_error
from trainer.dataset.crops import CROPS_DIR
from trainer.dataset.nerf_renderer import NerfRenderer
from trainer.dataset.stage import floor_pose, read_footprint
from trainer.dataset.store import LoadedDataset, load_dataset, read_labels
from trainer.pipeline.settings import Settings
from trainer.pipeline.stage import Metrics, Stage, StageContext
from trainer.segmenter.bench import compare_latency
from trainer.segmenter.export import HEADING_NAME, LOGITS_NAME, PARITY_ATOL, export_onnx, parity
from trainer.segmenter.infer import InputContract, OnnxSegmenter
from trainer.segmenter.model import ModelConfig, Segmenter
from trainer.segmenter.quantize import QuantSettings, quantize
from trainer.segmenter.stage import CROPS_SUBDIR, METRICS_FILE, load_segmenter

log = logging.getLogger(__name__)

INT8_MIN_AGREEMENT = 0.99
"""int8 vs fp32: least fraction of held-out pixels on which both masks agree."""


def normalised(
    data: LoadedDataset, idx: npt.NDArray[np.int64], model: Segmenter
) -> npt.NDArray[np.float32]:
    """Dataset images `idx` (already at the input size) as the network's float input."""
    cfg = model.config
    mean = np.asarray(cfg.mean, np.float32) * 255.0
    std = np.asarray(cfg.std, np.float32) * 255.0
    x = (data.images[idx].astype(np.float32) - mean) / std
    out: npt.NDArray[np.float32] = np.ascontiguousarray(x.transpose(0, 3, 1, 2), np.float32)
    return out


def evaluate_models(
    models: dict[str, OnnxSegmenter], data: LoadedDataset, idx: npt.NDArray[np.int64], keep: int
) -> tuple[dict[str, dict[str, Any]], dict[str, list[float]], list[Overlay], float]:
    """CCR, IoU and failures of each model on dataset items `idx` (at the dataset's size);
    the per-image CCRs, `keep` overlays of the last model, and the int8/fp32 pixel agreement."""
    out: dict[str, dict[str, Any]] = {}
    ccrs: dict[str, list[float]] = {}
    samples: list[Overlay] = []
    preds: dict[str, list[npt.NDArray[np.bool_]]] = {}
    for name, m in models.items():
        c, iou, fails, ms = [], [], 0, []
        preds[name] = []
        for k, i in enumerate(idx):
            truth = data.masks[i] > 127
            pred, _, t = m.predict(data.images[i])
            found = has_footprint(pred)
            c.append(ccr(pred, truth) if found else 0.0)
            iou.append(mask_iou(pred, truth))
            fails += int(not found)
            ms.append(t)
            preds[name].append(pred)
            if name == list(models)[-1] and k < keep:
                samples.append((data.images[i], truth, pred))
        ccrs[name] = c
        out[name] = {
            "ccr_mean": float(np.mean(c)),
            "iou_mean": float(np.mean(iou)),
            "failures": fails,
        }
    agreement = 1.0
    if "fp32" in preds and "int8" in preds:
        agreement = float(
            np.mean([np.mean(a == b) for a, b in zip(preds["fp32"], preds["int8"], strict=True)])
        )
    return out, ccrs, samples, agreement


THRESHOLDS = tuple(round(0.3 + 0.05 * i, 2) for i in range(11))
"""Candidate `model.threshold` values tried on the held-out images (0.3 ... 0.8)."""


def choose_threshold(
    model: OnnxSegmenter, data: LoadedDataset, idx: npt.NDArray[np.int64]
) -> tuple[float, dict[str, float]]:
    """The sigmoid threshold with the best mean CCR on items `idx`, and the CCR of each:
    a network trained with Dice and soft labels tends to draw slightly fat masks, and the
    threshold is the bundle's own knob for that (SPEC `model.threshold`).

    The stage passes the held-out capture frames where the dataset has them: they are
    the only labelled camera images, and on camera images the network drew masks 3.5 %
    larger than their labels, on renders 1 % (docs/segmenter.md, Threshold)."""
    logits = [model.logits(data.images[i])[0] for i in idx]
    truths = [data.masks[i] > 127 for i in idx]
    scores = {}
    for t in THRESHOLDS:
        cut = logit(t)
        scores[str(t)] = float(
            np.mean([ccr(lg > cut, g) for lg, g in zip(logits, truths, strict=True)])
        )
    best = max(THRESHOLDS, key=lambda t: (round(scores[str(t)], 4), -abs(t - 0.5)))
    return best, scores


class BundleSettings(Settings):
    """Stage bundle's settings: quantisation, its calibration, the checks."""

    calibration: int = Field(
        default=96, description="Training images that calibrate the int8 quantisation."
    )
    latency_runs: int = Field(default=200, description="Timed runs of each model.")
    quant: QuantSettings = Field(
        default_factory=QuantSettings, description="The int8 quantisation."
    )
    flip_average: bool = Field(
        default=False,
        description="The exported models average each image's output with its mirror's.",
    )


PROFILES = {
    "quick": BundleSettings(flip_average=True),
    "full": BundleSettings(calibration=256, latency_runs=500, flip_average=True),
}
"""Stage bundle's settings per `nerfoot train --profile`."""

BundleContext = StageContext[BundleSettings]


@dataclass(frozen=True)
class _Onnx:
    """The exported fp32 model, its int8 quantisation, and how they were made."""

    fp32: Path
    int8: Path
    flip: bool
    parity: float
    """largest |ONNX - PyTorch| of the fp32 model's outputs on the checked images"""
    quant: QuantSettings


def _export(
    ctx: BundleContext,
    model: Segmenter,
    data: LoadedDataset,
    checked: npt.NDArray[np.int64],
    calib: npt.NDArray[np.int64],
    *,
    stem: str = "model",
) -> _Onnx:
    """fp32 ONNX checked against PyTorch on items `checked`, then int8 calibrated on `calib`
    (files `stem`.onnx and `stem`.int8.onnx in scratch)."""
    fp32, int8 = ctx.scratch / f"{stem}.onnx", ctx.scratch / f"{stem}.int8.onnx"
    flip = ctx.settings.flip_average
    export_onnx(model, fp32, flip)
    worst = parity(model, fp32, normalised(data, checked, model), flip)
    if worst > PARITY_ATOL:
        raise RuntimeError(f"fp32 ONNX differs from PyTorch by {worst:.2e} > {PARITY_ATOL}")
    quant = ctx.settings.quant
    quantize(fp32, int8, normalised(data, calib, model), quant)
    return _Onnx(fp32, int8, flip, worst, quant)


@dataclass(frozen=True)
class _HeldOut:
    """The threshold chosen and both models' quality and latency on the held-out images."""

    n: int
    threshold: float
    tuned_from: str
    by_threshold: dict[str, float]
    quality: dict[str, dict[str, Any]]
    ccrs: dict[str, list[float]]
    samples: list[Overlay]
    agreement: float
    latency: dict[str, dict[str, Any]]


def _held_out(
    ctx: BundleContext,
    onnx: _Onnx,
    cfg: ModelConfig,
    *,
    at_input: LoadedDataset,
    at_size: LoadedDataset,
    idx: npt.NDArray[np.int64],
) -> _HeldOut:
    """Tune the threshold, evaluate and time both models on `idx`; raise if int8 drifts."""
    contract = InputContract(cfg.width, cfg.height, cfg.mean, cfg.std)
    outputs = (LOGITS_NAME, HEADING_NAME)
    real = np.flatnonzero((at_input.split == "val") & (at_input.source == "capture"))
    tuned_on, tuned_from = (real, "capture frames") if len(real) else (idx, "dataset images")
    threshold, by_threshold = choose_threshold(
        OnnxSegmenter(onnx.fp32, contract, outputs), at_size, tuned_on
    )
    log.info(
        "threshold %.2f from %d held-out %s (CCR by threshold: %s)",
        threshold,
        len(tuned_on),
        tuned_from,
        by_threshold,
    )
    models = {
        p: OnnxSegmenter(path, contract, outputs, threshold)
        for p, path in (("fp32", onnx.fp32), ("int8", onnx.int8))
    }
    quality, ccrs, samples, agreement = evaluate_models(models, at_size, idx, keep=12)
    if agreement < INT8_MIN_AGREEMENT:
        raise RuntimeError(f"int8 masks agree with fp32 on only {agreement:.4f} of pixels")
    latency = compare_latency(
        {"fp32": onnx.fp32, "int8": onnx.int8}, runs=ctx.settings.latency_runs
    )
    return _HeldOut(
        n=len(idx),
        threshold=threshold,
        tuned_from=tuned_from,
        by_threshold=by_threshold,
        quality=quality,
        ccrs=ccrs,
        samples=samples,
        agreement=agreement,
        latency=latency,
    )


def _metrics(
    ctx: BundleContext, onnx: _Onnx, held_out: _HeldOut, subdir: str = ""
) -> dict[str, Any]:
    """The bundle's `metrics` of one model: held-out figures, the checks, the segmenter's
    best epoch (of the network in DIR/segmenter/`subdir`)."""
    seg_metrics = json.loads((ctx.path("segmenter") / subdir / METRICS_FILE).read_text())
    return {
        "held_out": {p: {**held_out.quality[p], **held_out.latency[p]} for p in held_out.quality},
        "held_out_n": held_out.n,
        "int8_pixel_agreement": held_out.agreement,
        "threshold": held_out.threshold,
        "threshold_from": held_out.tuned_from,
        "held_out_ccr_by_threshold": held_out.by_threshold,
        "onnx_parity_max_abs": onnx.parity,
        "flip_average": onnx.flip,
        "segmenter": {k: v for k, v in seg_metrics["best"].items()},
        "quantisation": {
            "format": onnx.quant.fmt,
            "per_channel": onnx.quant.per_channel,
            "op_types": list(onnx.quant.op_types),
        },
    }


def _report(
    ctx: BundleContext,
    *,
    metrics: dict[str, Any],
    field_metrics: dict[str, Any] | None,
    held_out: _HeldOut,
    footprint: Footprint,
    height_m: float,
) -> Path:
    """Write the report (figures, metrics) to scratch/report, which the bundle copies in."""
    try:
        downward = downward_view(NerfRenderer(ctx.path("field")), footprint, height_m)
    except Exception as exc:  # a figure only: the bundle does not depend on it
        log.warning("no downward view for the report: %s", exc)
        downward = None
    report = ctx.scratch / "report"
    report.mkdir(exist_ok=True)
    write_report(
        report,
        metrics=metrics,
        field_metrics=field_metrics,
        curves=ctx.path("segmenter") / "curves.png",
        downward=downward,
        samples=held_out.samples,
        ccrs=held_out.ccrs,
    )
    return report


def _input_spec(cfg: ModelConfig) -> dict[str, Any]:
    """bundle.json's `input` object of a network."""
    return {
        "width": cfg.width,
        "height": cfg.height,
        "order": "RGB",
        "layout": "NCHW",
        "mean": list(cfg.mean),
        "std": list(cfg.std),
    }


def _crop_model(ctx: BundleContext) -> tuple[RoiModel, dict[str, Any]] | None:
    """The crop model exported, quantised, its threshold tuned and both precisions
    evaluated on the held-out crops, with its figures (None: the dataset has no crops)."""
    root = ctx.path("dataset") / CROPS_DIR
    if not root.is_dir():
        return None
    model = load_segmenter(ctx.path("segmenter") / CROPS_SUBDIR)
    cfg = model.config
    data = load_dataset(root, cfg.width, cfg.height)
    rng = np.random.default_rng(0)
    val = np.flatnonzero(data.split == "val")
    train = np.flatnonzero(data.split == "train")
    calib = rng.choice(train, size=min(len(train), ctx.settings.calibration), replace=False)
    onnx = _export(ctx, model, data, val[:8] if len(val) else calib[:8], calib, stem="model.roi")
    held_out = _held_out(
        ctx, onnx, cfg, at_input=data, at_size=data, idx=val if len(val) else calib
    )
    rule = read_labels(root)["roi"]
    roi = RoiModel(
        onnx.fp32,
        onnx.int8,
        _input_spec(cfg),
        threshold=held_out.threshold,
        margin=float(rule["margin"]),
        min_side_px=float(rule["min_side_px"]),
    )
    return roi, _metrics(ctx, onnx, held_out, CROPS_SUBDIR)


class BundleStage(Stage[BundleSettings]):
    """fp32 + int8 ONNX models, held-out metrics, the report, and bundle.json."""

    name = "bundle"
    needs = ("poses", "nerf", "footprint", "dataset", "segmenter")
    capture_inputs = ("camera",)
    outputs = ("bundle",)
    version = 4
    settings_model = BundleSettings
    profiles = PROFILES

    def run(self, ctx: StageContext[BundleSettings]) -> Metrics:
        """Export, check, quantise, evaluate, report and write DIR/bundle."""
        model = load_segmenter(ctx.path("segmenter"))
        cfg = model.config
        root = ctx.path("dataset")
        at_input = load_dataset(root, cfg.width, cfg.height)
        meta = read_labels(root)
        at_size = load_dataset(root, int(meta["width"]), int(meta["height"]))
        rng = np.random.default_rng(0)
        val = np.flatnonzero(at_input.split == "val")
        train = np.flatnonzero(at_input.split == "train")
        calib = rng.choice(train, size=min(len(train), ctx.settings.calibration), replace=False)
        onnx = _export(ctx, model, at_input, val[:8] if len(val) else calib[:8], calib)
        held_out = _held_out(
            ctx, onnx, cfg, at_input=at_input, at_size=at_size, idx=val if len(val) else calib
        )
        footprint, height_m, fp_obj = read_footprint(ctx.path("footprint.json"))
        poses = read_poses(ctx.path("poses.json"))
        T_cam_floor = floor_pose(poses, fp_obj)
        metrics = _metrics(ctx, onnx, held_out)
        crop = _crop_model(ctx)
        if crop is not None:
            metrics["crops"] = crop[1]
        report = _report(
            ctx,
            metrics=metrics,
            field_metrics=self._field_metrics(ctx.path("field")),
            held_out=held_out,
            footprint=footprint,
            height_m=height_m,
        )
        write_bundle(
            ctx.path("bundle"),
            robot_name=str(fp_obj.get("robot", "robot")),
            footprint=footprint,
            height_m=height_m,
            cameras={ctx.capture.name: (ctx.capture.camera, T_cam_floor)},
            fp32_model=onnx.fp32,
            int8_model=onnx.int8,
            input_spec=_input_spec(cfg),
            outputs={"footprint_logits": LOGITS_NAME, "heading": HEADING_NAME},
            threshold=held_out.threshold,
            metrics=metrics,
            report_dir=report,
            roi=None if crop is None else crop[0],
        )
        # the written bundle's own pose error on the capture's posed frames, kept as the
        # training camera's pose_error_px (frames it also trained on: a floor of the error)
        perception = record_pose_error(
            ctx.path("bundle"), ctx.capture.name, poses, ctx.capture.read_frames()
        )
        quality, latency = held_out.quality, held_out.latency
        out: Metrics = {
            "pose_error_px": perception["pose_error_px"],
            "fp32_ccr": quality["fp32"]["ccr_mean"],
            "int8_ccr": quality["int8"]["ccr_mean"],
            "int8_failures": quality["int8"]["failures"],
            "fp32_ms": latency["fp32"]["ms_median"],
            "int8_ms": latency["int8"]["ms_median"],
        }
        if crop is not None:
            crops = crop[1]["held_out"]
            out.update(
                crops_int8_ccr=crops["int8"]["ccr_mean"], crops_int8_ms=crops["int8"]["ms_median"]
            )
        return out

    @staticmethod
    def _field_metrics(field: Path) -> dict[str, Any] | None:
        path = field / "metrics.json"
        if not path.is_file():
            return None
        obj = json.loads(path.read_text())
        return obj if isinstance(obj, dict) else None
