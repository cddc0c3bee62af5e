"""Reading the field's inputs from a work folder: frames, masks (stage masks) and poses."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.errors import InputError
from nerfoot.formats.capture import Capture
from nerfoot.formats.poses import read_poses
from nerfoot.geometry.types import Mat4
from trainer.nerf.training_views import Views

MASKS_DIR = "masks"
POSES_FILE = "poses.json"


def read_mask(path: Path, shape: tuple[int, int]) -> npt.NDArray[np.bool_]:
    """A 255 = robot mask PNG as booleans, checked against the image size."""
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise InputError("mask is missing or unreadable", path=path)
    if img.shape != shape:
        raise InputError(
            f"mask is {img.shape[1]}x{img.shape[0]}, frames are {shape[1]}x{shape[0]}", path=path
        )
    out: npt.NDArray[np.bool_] = img > 127
    return out


def load_views(capture: Capture, work: Path, max_views: int = 0) -> Views:
    """The posed frames of a capture with their masks, from a work folder.

    `max_views` > 0 keeps that many frames, evenly spread over the posed ones.
    """
    poses = read_poses(work / POSES_FILE)
    frames = sorted(f for f in poses if 0 <= f < capture.frame_count)
    if not frames:
        raise InputError("no posed frame of the capture", path=work / POSES_FILE)
    if 0 < max_views < len(frames):
        pick = np.linspace(0, len(frames) - 1, max_views).round().astype(int)
        frames = [frames[i] for i in pick]
    return frames_to_views(capture, frames, poses, lambda f: work / MASKS_DIR / f"{f:06d}.png")


def frames_to_views(
    capture: Capture,
    frames: list[int],
    poses: dict[int, Mat4],
    mask_path: Callable[[int], Path],
) -> Views:
    """Views of `frames` of a capture, with masks from `mask_path(frame)` and the given poses."""
    wanted = set(frames)
    cam = capture.camera
    images = np.empty((len(frames), cam.height, cam.width, 3), np.uint8)
    slot = {f: i for i, f in enumerate(frames)}
    for index, bgr in capture.read_frames():
        if index in wanted:
            images[slot[index]] = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    masks = np.stack([read_mask(mask_path(f), (cam.height, cam.width)) for f in frames])
    stack = np.stack([poses[f] for f in frames])
    return Views(cam, frames, images, masks, stack)
