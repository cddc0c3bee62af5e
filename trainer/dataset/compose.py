"""One labelled sample: the rendered robot composited over a background, degraded, and
labelled with its projected footprint and heading."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt
from pydantic import Field

from nerfoot.geometry import Camera, Footprint, Pose2D, heading_in_camera
from nerfoot.geometry.polygon import footprint_mask
from nerfoot.geometry.types import Mat4
from nerfoot.geometry.window import prism_corners
from trainer.dataset import augment
from trainer.dataset.backgrounds import Image, TextureBank
from trainer.dataset.renderer import (
    RGB,
    Alpha,
    Renderer,
    image_box,
    render_cropped,
)
from trainer.dataset.sampling import robot_transform
from trainer.pipeline.settings import Settings


class Augment(Settings):
    """Probabilities and strengths of the image changes (stage dataset's `augment`)."""

    shadow: float = Field(default=0.7, description="probability of a cast shadow on the background")
    occlusion: float = Field(default=0.2, description="probability of an occluder over the robot")
    person: float = Field(
        default=0.0,
        ge=0,
        le=1,
        description="probability of a person standing in front of the robot (hiding none "
        "to all of it; the label is still the whole footprint). Off by default: at 0.15 it "
        "raised the Husky's CCR where people hid over half of it from 0.35 to 0.49 but "
        "lowered it on clear views from 0.942 to 0.929 (docs/segmenter.md)",
    )
    lighting: float = Field(default=1.0, description="strength of the lighting changes")
    degrade: float = Field(
        default=1.0, description="strength of the camera degradations (blur, noise)"
    )


@dataclass(frozen=True)
class Scene:
    """A camera over a floor and the robot that stands on it."""

    camera: Camera
    T_cam_floor: Mat4
    footprint: Footprint
    height_m: float


@dataclass(frozen=True)
class Sample:
    """A labelled image: RGB uint8 (H, W, 3), footprint mask uint8 (H, W) 255 = footprint,
    heading (radians, SPEC: relative to the camera's forward on the floor)."""

    image: Image
    mask: npt.NDArray[np.uint8]
    heading: float


def render_at(renderer: Renderer, scene: Scene, pose: Pose2D) -> tuple[RGB, Alpha]:
    """The robot standing at `pose`, rendered for the scene's camera (its box only)."""
    T_cam_robot = scene.T_cam_floor @ robot_transform(pose)
    corners = prism_corners(scene.footprint, scene.height_m)
    return render_cropped(renderer, scene.camera, T_cam_robot, corners)


def compose(
    rng: np.random.Generator,
    rendered: tuple[RGB, Alpha],
    scene: Scene,
    pose: Pose2D,
    *,
    background: Image,
    aug: Augment,
    bank: TextureBank,
) -> Sample:
    """Composite the robot `rendered` at `pose` over `background` (same size as the
    camera) with a shadow, occlusion, lighting and degradation, and label it."""
    camera, T_cam_floor, footprint = scene.camera, scene.T_cam_floor, scene.footprint
    T_cam_robot = T_cam_floor @ robot_transform(pose)
    corners = prism_corners(footprint, scene.height_m)
    rgb, alpha = rendered
    label = footprint_mask(footprint, pose, camera, T_cam_floor)
    bg = background.astype(np.float32)
    if rng.random() < aug.shadow:
        bg = augment.cast_shadow(rng, bg, label)
    robot = augment.lighting(rng, rgb * 255.0, 0.4 * aug.lighting)
    a = alpha[..., None]
    img = bg * (1.0 - a) + robot * a
    box = image_box(camera, T_cam_robot, corners)
    if box is not None and rng.random() < aug.occlusion:
        img = augment.occlude(rng, bank, img, box)
    if box is not None and aug.person > 0 and rng.random() < aug.person:
        img = augment.occlude_by_person(rng, bank, img, box, scene.height_m)
    img = augment.lighting(rng, img, 0.6 * aug.lighting)
    out = augment.degrade(rng, img, aug.degrade)
    return Sample(out, label, heading_in_camera(T_cam_floor, pose.yaw))


def capture_sample(
    frame_rgb: Image, camera: Camera, T_cam_robot: Mat4, footprint: Footprint, size: tuple[int, int]
) -> Sample:
    """A capture frame labelled from its pose (the paper's other variant): the robot stands
    at the robot frame's origin, so the frame's floor frame is the robot frame itself."""
    width, height = size
    small = camera.resized(width, height)
    img = cv2.resize(frame_rgb, (width, height), interpolation=cv2.INTER_AREA)
    label = footprint_mask(footprint, Pose2D(0.0, 0.0, 0.0), small, T_cam_robot)
    return Sample(np.ascontiguousarray(img), label, heading_in_camera(T_cam_robot, 0.0))
