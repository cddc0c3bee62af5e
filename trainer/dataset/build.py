"""Render, composite and write a whole dataset folder."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable

import numpy as np
from pydantic import Field

from nerfoot.geometry import Camera
from nerfoot.geometry.window import prism_corners
from trainer.dataset.backgrounds import Image, TextureBank, procedural_scene
from trainer.dataset.compose import Augment, Sample, Scene, compose, render_at
from trainer.dataset.renderer import Renderer
from trainer.dataset.sampling import ViewJitter, jitter_view, sample_pose
from trainer.dataset.store import DatasetWriter
from trainer.pipeline.settings import Settings

log = logging.getLogger(__name__)


class DatasetSettings(Settings):
    """How many images of which kinds (stage dataset's settings extend these)."""

    count: int = Field(default=1500, description="robot views rendered from the field")
    copies: int = Field(
        default=1,
        description=(
            "images composited from each rendered view (other backgrounds and changes): the "
            "field's renders are the costly part"
        ),
    )
    width: int = Field(
        default=320,
        description="image width of the dataset (height keeps the camera's aspect)",
    )
    generalise: float = Field(
        default=0.3,
        description=(
            "fraction of synthetic images from other camera heights, tilts and fields of view"
        ),
    )
    plate: float = Field(
        default=0.6,
        description=(
            "fraction composited over the capture's background plate (the rest: procedural)"
        ),
    )
    val_fraction: float = Field(
        default=0.1,
        description="fraction of synthetic images held out for validation",
    )
    min_box_px: float = Field(
        default=10.0,
        description="smallest robot (its box's height, dataset pixels) worth a sample",
    )
    seed: int = Field(default=0, description="random seed of the views and compositing")
    augment: Augment = Field(default_factory=Augment, description="the image changes")
    jitter: ViewJitter = Field(
        default_factory=ViewJitter, description="how far generalisation viewpoints stray"
    )


def dataset_size(camera: Camera, width: int) -> tuple[int, int]:
    """(width, height) of dataset images for a camera: its aspect at `width`."""
    return width, max(8, round(width * camera.height / camera.width))


def build_dataset(
    writer: DatasetWriter,
    renderer: Renderer,
    scene: Scene,
    *,
    plate: Image | None,
    capture: Iterable[Sample],
    capture_val: Iterable[Sample] = (),
    settings: DatasetSettings,
    track: Callable[[range], Iterable[int]] = lambda r: r,
) -> dict[str, float | int]:
    """Write `settings.count` x `settings.copies` synthetic samples, the `capture` samples
    as training data and the `capture_val` ones held out, to `writer`; `scene.camera` is
    the capture camera at the dataset's size."""
    camera, T_cam_floor = scene.camera, scene.T_cam_floor
    rng = np.random.default_rng(settings.seed)
    corners = prism_corners(scene.footprint, scene.height_m)
    bank = TextureBank(rng)
    t0 = time.perf_counter()
    n_val = round(settings.count * settings.val_fraction)
    skipped = 0
    for i in track(range(settings.count)):
        cam, T = camera, T_cam_floor
        if rng.random() < settings.generalise:
            cam, T = jitter_view(rng, camera, T_cam_floor, settings.jitter)
        pose = sample_pose(rng, cam, T, corners, min_box_px=settings.min_box_px)
        if pose is None:  # a jittered camera that sees too little floor: use the real one
            cam, T = camera, T_cam_floor
            pose = sample_pose(rng, cam, T, corners, min_box_px=settings.min_box_px)
        if pose is None:
            skipped += 1
            continue
        view = Scene(cam, T, scene.footprint, scene.height_m)
        rendered = render_at(renderer, view, pose)
        for _ in range(settings.copies):
            if plate is not None and cam is camera and rng.random() < settings.plate:
                background = plate
            else:
                background = procedural_scene(rng, bank, cam, T)
            sample = compose(
                rng, rendered, view, pose, background=background, aug=settings.augment, bank=bank
            )
            writer.add(sample, "synthetic", "val" if i < n_val else "train")
    render_s = time.perf_counter() - t0
    n_capture = 0
    for sample in capture:
        writer.add(sample, "capture", "train")
        n_capture += 1
    n_capture_val = 0
    for sample in capture_val:
        writer.add(sample, "capture", "val")
        n_capture_val += 1
    if skipped:
        log.warning("%d synthetic samples skipped: no robot pose in view", skipped)
    views = settings.count - skipped
    log.info(
        "dataset: %d views x %d (%.1f ms per view), %d capture frames",
        views,
        settings.copies,
        1000 * render_s / max(1, settings.count),
        n_capture,
    )
    return {
        "synthetic": views * settings.copies,
        "views": views,
        "capture_frames": n_capture,
        "capture_frames_val": n_capture_val,
        "val": n_val * settings.copies,
        "ms_per_view": 1000 * render_s / max(1, settings.count),
    }
