"""Stage dataset of `nerfoot train`: synthetic images from the field, plus capture frames."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
import numpy.typing as npt
from pydantic import Field

from nerfoot.errors import InputError
from nerfoot.formats.poses import read_poses
from nerfoot.geometry import Camera, Footprint
from nerfoot.geometry.types import Mat4
from trainer.dataset.backgrounds import Image, background_plate
from trainer.dataset.build import DatasetSettings, build_dataset, dataset_size
from trainer.dataset.compose import Sample, Scene, capture_sample
from trainer.dataset.crops import CROPS_DIR, CropSettings, build_crops, capture_crops
from trainer.dataset.renderer import Renderer, make_renderer
from trainer.dataset.store import DatasetWriter
from trainer.nerf.store import POSES_FILE, load_refined_poses
from trainer.pipeline.stage import Metrics, Stage, StageContext


def read_footprint(path: Path) -> tuple[Footprint, float, dict[str, Any]]:
    """footprint.json: the polygon, the robot's height and the whole object."""
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
        return Footprint.from_json(obj["polygon_m"]), float(obj["height_m"]), obj
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"unreadable footprint ({exc})", path=path) from None


def floor_pose(poses: dict[int, Mat4], footprint_obj: dict[str, Any]) -> Mat4:
    """The capture camera over its floor frame: footprint.json's `T_cam_floor` when the
    footprint stage wrote one, else the first posed frame's `T_cam_robot` (SPEC: the floor
    frame is the robot frame at the capture's first frame)."""
    if "T_cam_floor" in footprint_obj:
        return np.asarray(footprint_obj["T_cam_floor"], dtype=np.float64)
    return poses[min(poses)]


Frame = tuple[int, Image, npt.NDArray[np.uint8]]
"""(index, RGB frame, robot mask) of a capture frame"""


def _labelled(
    frames: list[Frame],
    labels: dict[int, Mat4],
    camera: Camera,
    footprint: Footprint,
    size: tuple[int, int],
) -> Iterator[Sample]:
    """The capture samples of `frames` that have a pose."""
    for i, img, _ in frames:
        if i in labels:
            yield capture_sample(img, camera, labels[i], footprint, size)


class DatasetStageSettings(DatasetSettings):
    """Stage dataset's settings: the dataset's, which renderer, and which capture frames."""

    renderer: Literal["nerf", "pybullet"] = Field(
        default="nerf", description="What renders the robot's views (`make_renderer`)."
    )
    capture_every: int = Field(
        default=1,
        description=(
            "Every k-th capture frame is a training image; those halfway between are held out "
            "(they set the bundle's threshold)."
        ),
    )
    crops: CropSettings = Field(
        default_factory=CropSettings,
        description="The crop model's dataset, in DIR/dataset/crops (`count` 0: none).",
    )


PROFILES = {
    "quick": DatasetStageSettings(
        count=900, copies=2, capture_every=2, crops=CropSettings(count=900)
    ),
    "full": DatasetStageSettings(count=4000, copies=2, crops=CropSettings(count=3000)),
}
"""Stage dataset's settings per `nerfoot train --profile`."""


class DatasetStage(Stage[DatasetStageSettings]):
    """Labelled synthetic images rendered from the field, and the labelled capture frames."""

    name = "dataset"
    needs = ("masks", "poses", "nerf", "footprint")
    capture_inputs = ("camera", "video")
    outputs = ("dataset",)
    version = 4
    settings_model = DatasetStageSettings
    profiles = PROFILES

    def run(self, ctx: StageContext[DatasetStageSettings]) -> Metrics:
        """Render, composite and write DIR/dataset."""
        ds = ctx.settings
        capture_every = ds.capture_every
        renderer = make_renderer(ds.renderer, ctx.work)
        poses = read_poses(ctx.path("poses.json"))
        # capture frames are labelled with the field's jointly refined poses when it has them
        refined = ctx.path("field") / POSES_FILE
        labels = load_refined_poses(ctx.path("field")) if refined.is_file() else poses
        footprint, height_m, fp_obj = read_footprint(ctx.path("footprint.json"))
        camera = ctx.capture.camera
        size = dataset_size(camera, ds.width)
        small = camera.resized(*size)
        frames = list(self._frames(ctx))
        T_floor = floor_pose(poses, fp_obj)
        # one plate: at the camera's own resolution where the crops need it, shrunk for the
        # full-frame images
        crops = ds.crops.count > 0
        plate_size = (camera.width, camera.height) if crops else size
        native = background_plate(((img, m) for _, img, m in frames), *plate_size)
        plate: Image = (
            np.asarray(cv2.resize(native, size, interpolation=cv2.INTER_AREA), np.uint8)
            if crops
            else native
        )
        # the frames between the training ones are the only real images with labels that
        # no network saw: held out, they set the bundle's threshold (docs/segmenter.md)
        held = frames[capture_every // 2 :: capture_every] if capture_every > 1 else []
        with ctx.output_dir("dataset") as tmp:
            writer = DatasetWriter(tmp, *size)
            cv2.imwrite(str(tmp / "plate.png"), plate[..., ::-1])
            metrics = build_dataset(
                writer,
                renderer,
                Scene(small, T_floor, footprint, height_m),
                plate=plate,
                capture=_labelled(frames[::capture_every], labels, camera, footprint, size),
                capture_val=_labelled(held, labels, camera, footprint, size),
                settings=ds,
                track=lambda r: ctx.progress.track(r, total=len(r), description="rendering"),
            )
            writer.finish({"camera": small.to_dict()})
            if crops:
                metrics.update(
                    self._crops(
                        ctx,
                        tmp / CROPS_DIR,
                        renderer,
                        Scene(camera, T_floor, footprint, height_m),
                        plate=native,
                        frames=frames,
                        held=held,
                        labels=labels,
                        scale=camera.width / size[0],
                    )
                )
        return dict(metrics)

    @staticmethod
    def _crops(
        ctx: StageContext[DatasetStageSettings],
        root: Path,
        renderer: Renderer,
        scene: Scene,
        *,
        plate: Image,
        frames: list[Frame],
        held: list[Frame],
        labels: dict[int, Mat4],
        scale: float,
    ) -> dict[str, float | int]:
        """The crop dataset in `root`: rendered crops over `plate` (the background at the
        capture camera's own resolution) and others, then the capture frames' crops (those
        `held` out for validation); `scale` is camera pixels per full-frame dataset pixel."""
        ds = ctx.settings
        crops = ds.crops
        camera = scene.camera
        writer = DatasetWriter(root, crops.size, crops.size)
        metrics = build_crops(
            writer,
            renderer,
            scene,
            plate=plate,
            settings=crops,
            dataset=ds,
            min_box_px=ds.min_box_px * scale,
            track=lambda r: ctx.progress.track(r, total=len(r), description="crops"),
        )
        rng = np.random.default_rng(ds.seed + 2)
        for split, chosen in (("train", frames[:: ds.capture_every]), ("val", held)):
            posed = ((img, labels[i]) for i, img, _ in chosen if i in labels)
            for sample in capture_crops(
                rng, posed, camera, scene.footprint, scene.height_m, settings=crops
            ):
                writer.add(sample, "capture", split)
        writer.finish(
            {
                "camera": camera.to_dict(),
                "roi": {"margin": crops.margin, "min_side_px": crops.min_side_px},
            }
        )
        return metrics

    @staticmethod
    def _frames(ctx: StageContext[DatasetStageSettings]) -> Iterator[Frame]:
        """(index, RGB frame, robot mask) for every frame with a mask."""
        for i, bgr in ctx.capture.read_frames():
            mask = cv2.imread(str(ctx.path(f"masks/{i:06d}.png")), cv2.IMREAD_GRAYSCALE)
            if mask is not None:
                yield i, np.ascontiguousarray(bgr[..., ::-1]), np.asarray(mask, np.uint8)
