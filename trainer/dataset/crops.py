"""The crop dataset: windows around the robot at the camera's own resolution.

The gateway's crop model sees a square window around each tracked robot
(`nerfoot.geometry.window`), so its training images are such windows: the robot rendered
from the field through the window's camera (a crop and a zoom of the capture camera, at
the model's input size, so the field renders the pixels the model sees), and capture
frames cut by the same windows. Each window is made by the bundle's rule from the robot's
prism box grown and shifted at random, as a moving robot and a track a few centimetres off
place it; the part of a window outside the camera image is black, as in the gateway.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable

import numpy as np
import numpy.typing as npt
from pydantic import Field

from nerfoot.geometry import Camera, Footprint, Pose2D, heading_in_camera
from nerfoot.geometry.polygon import footprint_mask
from nerfoot.geometry.types import Mat4
from nerfoot.geometry.window import Window, prism_box, prism_corners, robot_window
from trainer.dataset.backgrounds import Image, TextureBank, procedural_scene
from trainer.dataset.build import DatasetSettings
from trainer.dataset.compose import Sample, Scene, compose, render_at
from trainer.dataset.renderer import Renderer
from trainer.dataset.sampling import jitter_view, sample_pose
from trainer.dataset.store import DatasetWriter
from trainer.pipeline.settings import Settings

log = logging.getLogger(__name__)

CROPS_DIR = "crops"
"""The crop dataset's folder inside stage dataset's output."""


class CropSettings(Settings):
    """The crop dataset (stage dataset's `crops`) and the window rule the bundle keeps."""

    count: int = Field(
        default=0, ge=0, description="crop views rendered from the field (0: no crop model)"
    )
    size: int = Field(default=128, ge=16, description="the crop model's square input, px")
    margin: float = Field(
        default=0.25,
        ge=0,
        le=2,
        description="the window's margin around the robot's box, a fraction of its longer "
        "side on each side (bundle `model.roi.margin`)",
    )
    max_zoom: float = Field(
        default=2.0,
        ge=1,
        description="the most a window enlarges the camera image (its smallest side is "
        "`size / max_zoom` camera pixels, bundle `model.roi.min_side_px`): a far robot is "
        "seen at twice the camera's resolution, no more",
    )
    grow: tuple[float, float] = Field(
        default=(1.0, 1.8),
        description="the robot's box grown by a factor in this range before the window is "
        "made: the slack the gateway adds for a moving robot",
    )
    shift: float = Field(
        default=0.12,
        ge=0,
        description="the window moved by up to this fraction of its side each way: a track "
        "a few centimetres off",
    )

    @property
    def min_side_px(self) -> float:
        """The window rule's smallest side, camera pixels."""
        return self.size / self.max_zoom


def crop_window(
    rng: np.random.Generator,
    camera: Camera,
    T_cam_floor: Mat4,
    corners: npt.NDArray[np.float64],
    pose: Pose2D,
    *,
    settings: CropSettings,
) -> Window | None:
    """A window the gateway could cut around a robot at `pose`: the rule's window of its
    prism box grown and moved at random (None where the prism reaches behind the camera)."""
    box = prism_box(camera, T_cam_floor, corners, [pose])
    if box is None:
        return None
    u0, v0, u1, v1 = box
    g = 0.5 * rng.uniform(*settings.grow)
    cu, cv, hw, hh = 0.5 * (u0 + u1), 0.5 * (v0 + v1), g * (u1 - u0), g * (v1 - v0)
    window = robot_window(
        (cu - hw, cv - hh, cu + hw, cv + hh), settings.margin, settings.min_side_px
    )
    du, dv = rng.uniform(-settings.shift, settings.shift, 2) * window.side
    return Window(window.u0 + du, window.v0 + dv, window.side)


def _blacked(sample: Sample, window: Window, camera: Camera, size: int) -> Sample:
    """The sample with the window's part outside the camera image black and unlabelled."""
    inside = window.inside(camera.width, camera.height, size)
    image = np.where(inside[..., None], sample.image, 0).astype(np.uint8)
    mask = np.where(inside, sample.mask, 0).astype(np.uint8)
    return Sample(image, mask, sample.heading)


def capture_crops(
    rng: np.random.Generator,
    frames: Iterable[tuple[Image, Mat4]],
    camera: Camera,
    footprint: Footprint,
    height_m: float,
    *,
    settings: CropSettings,
) -> Iterable[Sample]:
    """Capture frames (RGB, `T_cam_robot`) cut by windows around the robot, labelled from
    their poses (the robot stands at the origin of each frame's robot frame)."""
    corners = prism_corners(footprint, height_m)
    origin = Pose2D(0.0, 0.0, 0.0)
    for rgb, T_cam_robot in frames:
        window = crop_window(rng, camera, T_cam_robot, corners, origin, settings=settings)
        if window is None:
            continue
        size = settings.size
        label = footprint_mask(footprint, origin, window.camera(camera, size), T_cam_robot)
        sample = Sample(window.cut(rgb, size), label, heading_in_camera(T_cam_robot, 0.0))
        yield _blacked(sample, window, camera, size)


def build_crops(
    writer: DatasetWriter,
    renderer: Renderer,
    scene: Scene,
    *,
    plate: Image | None,
    settings: CropSettings,
    dataset: DatasetSettings,
    min_box_px: float,
    track: Callable[[range], Iterable[int]] = lambda r: r,
) -> dict[str, float | int]:
    """Write `settings.count` rendered crops (the first `dataset.val_fraction` held out,
    views drawn as the full-frame dataset's: `generalise`, `jitter`, `plate`, `augment`)
    to `writer`; `scene.camera` is the capture camera at its own resolution, `plate` its
    background at that size, `min_box_px` the smallest robot in its pixels."""
    camera, T_cam_floor = scene.camera, scene.T_cam_floor
    rng = np.random.default_rng(dataset.seed + 1)
    corners = prism_corners(scene.footprint, scene.height_m)
    bank = TextureBank(rng)
    n_val = round(settings.count * dataset.val_fraction)
    size = settings.size
    written = 0
    for i in track(range(settings.count)):
        cam, T = camera, T_cam_floor
        if rng.random() < dataset.generalise:
            cam, T = jitter_view(rng, camera, T_cam_floor, dataset.jitter)
        pose = sample_pose(rng, cam, T, corners, min_box_px=min_box_px)
        window = (
            None if pose is None else crop_window(rng, cam, T, corners, pose, settings=settings)
        )
        if pose is None or window is None:
            continue
        view = Scene(window.camera(cam, size), T, scene.footprint, scene.height_m)
        if plate is not None and cam is camera and rng.random() < dataset.plate:
            background = window.cut(plate, size)
        else:
            background = procedural_scene(rng, bank, view.camera, T)
        sample = compose(
            rng,
            render_at(renderer, view, pose),
            view,
            pose,
            background=background,
            aug=dataset.augment,
            bank=bank,
        )
        writer.add(
            _blacked(sample, window, cam, size), "synthetic", "val" if i < n_val else "train"
        )
        written += 1
    log.info("crops: %d rendered at %d px", written, size)
    return {"crops": written, "crops_val": n_val}
