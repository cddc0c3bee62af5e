"""Stage segmenter of `nerfoot train`: fit the CNN on DIR/dataset, write DIR/segmenter."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch
from pydantic import Field

from nerfoot.atomic import write_json
from nerfoot.errors import InputError
from trainer.dataset.crops import CROPS_DIR
from trainer.dataset.store import load_dataset, read_labels
from trainer.pipeline.settings import Settings
from trainer.pipeline.stage import Metrics, Stage, StageContext
from trainer.segmenter.model import ModelConfig, Segmenter
from trainer.segmenter.plots import plot_history
from trainer.segmenter.train import TrainSettings, train

MODEL_FILE = "model.pt"
CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.json"


def save_segmenter(
    folder: Path, model: Segmenter, settings: TrainSettings, history: list[dict[str, Any]]
) -> dict[str, Any]:
    """Write the trained network, its config, its metrics and curves into `folder`."""
    torch.save(model.state_dict(), folder / MODEL_FILE)
    config = {
        "model": model.config.model_dump(mode="json"),
        "train": settings.model_dump(mode="json"),
    }
    write_json(folder / CONFIG_FILE, config)
    final = {k: v for k, v in history[-1].items()} if history else {}
    best = max(history, key=lambda h: h.get("val_ccr_mean", 0.0)) if history else {}
    metrics = {"best": best, "final": final, "history": history}
    write_json(folder / METRICS_FILE, metrics)
    if history:
        plot_history(history, folder / "curves.png")
    return metrics


def load_segmenter(folder: Path) -> Segmenter:
    """The trained network of a DIR/segmenter folder (eval mode, CPU)."""
    try:
        cfg = ModelConfig.model_validate(json.loads((folder / CONFIG_FILE).read_text())["model"])
        state = torch.load(folder / MODEL_FILE, map_location="cpu", weights_only=True)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"no trained segmenter ({exc})", path=folder) from None
    model = Segmenter(cfg)
    model.load_state_dict(state)
    return model.eval()


class SegmenterSettings(Settings):
    """Stage segmenter's settings: the network and its training."""

    model: ModelConfig = Field(
        default_factory=ModelConfig, description="The network's architecture and input."
    )
    train: TrainSettings = Field(default_factory=TrainSettings, description="Its training.")
    crops: TrainSettings = Field(
        default_factory=lambda: TrainSettings(crop=1.0),
        description="The crop model's training, where the dataset has crops (the network "
        "as `model`, its input the crops' square size; whole crops: a window is the robot "
        "and its surroundings already).",
    )


INPUT = ModelConfig(width=256, height=192)
"""Both profiles' network input."""
EPOCHS = TrainSettings(epochs=80)
"""Both profiles' training: 80 epochs (80 gave the evaluation set's CCR 0.935 against 40's
0.931, docs/segmenter.md), 7-13 minutes of `make demo` on 2 CPU cores, the 14 minutes
that capped them before on a loaded one (docs/lab/2026-12-24-budgets.md)."""
CROP_EPOCHS = 24
"""The quick profile's crop model epochs (139 s on 2 cores for 900 crops)."""
CROPS_SUBDIR = "crops"
"""The crop model's folder inside DIR/segmenter."""
PROFILES = {
    "quick": SegmenterSettings(
        model=INPUT, train=EPOCHS, crops=TrainSettings(epochs=CROP_EPOCHS, crop=1.0)
    ),
    "full": SegmenterSettings(
        model=INPUT, train=EPOCHS, crops=TrainSettings(epochs=2 * CROP_EPOCHS, crop=1.0)
    ),
}
"""Stage segmenter's settings per `nerfoot train --profile`."""


class SegmenterStage(Stage[SegmenterSettings]):
    """Trains the footprint segmenter on the dataset (CPU, or a GPU when present)."""

    name = "segmenter"
    needs = ("dataset",)
    outputs = ("segmenter",)
    version = 3
    settings_model = SegmenterSettings
    profiles = PROFILES

    def run(self, ctx: StageContext[SegmenterSettings]) -> Metrics:
        """Load the dataset at the input size, train, save."""
        cfg = ctx.settings.model
        settings = ctx.settings.train
        data = load_dataset(ctx.path("dataset"), cfg.width, cfg.height)
        model, history = train(
            data,
            cfg,
            settings,
            track=lambda it, n: ctx.progress.track(it, total=n, description="epochs"),
        )
        crops_root = ctx.path("dataset") / CROPS_DIR
        crop_run = None
        if crops_root.is_dir():
            side = int(read_labels(crops_root)["width"])
            crop_cfg = cfg.model_copy(update={"width": side, "height": side})
            crop_run = train(
                load_dataset(crops_root, side, side),
                crop_cfg,
                ctx.settings.crops,
                track=lambda it, n: ctx.progress.track(it, total=n, description="crop epochs"),
            )
        with ctx.output_dir("segmenter") as tmp:
            metrics = save_segmenter(tmp, model, settings, history)
            out = _summary(metrics, history)
            if crop_run is not None:
                (tmp / CROPS_SUBDIR).mkdir()
                crop_metrics = save_segmenter(
                    tmp / CROPS_SUBDIR, crop_run[0], ctx.settings.crops, crop_run[1]
                )
                out.update(
                    {f"crops_{k}": v for k, v in _summary(crop_metrics, crop_run[1]).items()}
                )
        return out


def _summary(metrics: dict[str, Any], history: list[dict[str, Any]]) -> Metrics:
    """The stage's figures of one trained model."""
    best = metrics["best"]
    return {
        "epochs": len(history),
        "val_ccr_mean": float(best.get("val_ccr_mean", 0.0)),
        "val_heading_err_deg_median": float(best.get("val_heading_err_deg_median", 0.0)),
        "train_seconds": float(history[-1]["seconds"]) if history else 0.0,
    }
