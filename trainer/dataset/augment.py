"""Image changes that make synthetic images look like any camera's: shadows, lighting and
colour, blur, noise, JPEG compression, and partial occlusion (the label is untouched)."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from trainer.dataset.backgrounds import Image, TextureBank

FloatImage = npt.NDArray[np.float32]
"""(H, W, 3) float32, 0..255"""


def cast_shadow(
    rng: np.random.Generator, background: FloatImage, footprint: npt.NDArray[np.uint8]
) -> FloatImage:
    """Darken the floor under and beside the robot: its footprint grown, shifted towards a
    random light direction and blurred (a soft contact shadow)."""
    h, w = footprint.shape
    area = int(np.count_nonzero(footprint))
    if area == 0:
        return background
    size = max(3, int(np.sqrt(area)))
    grow = int(size * rng.uniform(0.05, 0.3)) * 2 + 1
    blob = cv2.dilate(footprint, np.ones((grow, grow), np.uint8)).astype(np.float32) / 255.0
    dx, dy = rng.normal(0.0, 0.15 * size, size=2)
    shift = np.array([[1, 0, dx], [0, 1, dy]], np.float32)
    blob = np.asarray(cv2.warpAffine(blob, shift, (w, h)), np.float32)
    sigma = max(0.5, size * rng.uniform(0.05, 0.25))
    blob = np.asarray(cv2.GaussianBlur(blob, (0, 0), sigma), np.float32)
    strength = rng.uniform(0.15, 0.6)
    out: FloatImage = background * (1.0 - strength * blob[..., None])
    return out


def lighting(rng: np.random.Generator, img: FloatImage, amount: float = 1.0) -> FloatImage:
    """Brightness, contrast, gamma, white balance and saturation changes."""
    gain = rng.uniform(1 - 0.35 * amount, 1 + 0.35 * amount)
    wb = rng.uniform(1 - 0.12 * amount, 1 + 0.12 * amount, size=3).astype(np.float32)
    x = np.clip(img * gain * wb, 0, 255) / 255.0
    gamma = rng.uniform(1 - 0.3 * amount, 1 + 0.3 * amount)
    x = x**gamma
    mean = x.mean()
    x = (x - mean) * rng.uniform(1 - 0.3 * amount, 1 + 0.3 * amount) + mean
    grey = x.mean(axis=2, keepdims=True)
    x = grey + (x - grey) * rng.uniform(1 - 0.5 * amount, 1 + 0.3 * amount)
    out: FloatImage = np.clip(x * 255.0, 0, 255).astype(np.float32)
    return out


def occlude(
    rng: np.random.Generator, bank: TextureBank, img: FloatImage, box: tuple[int, int, int, int]
) -> FloatImage:
    """Cover part of the robot's box (x0, y0, x1, y1) with a textured shape (a chair leg,
    a person, a pillar): at most about a third of the box."""
    x0, y0, x1, y1 = box
    bw, bh = x1 - x0, y1 - y0
    if bw < 4 or bh < 4:
        return img
    h, w = img.shape[:2]
    tex = cv2.resize(bank.pick(rng), (w, h)).astype(np.float32)
    shape = np.zeros((h, w), np.uint8)
    if rng.random() < 0.5:  # a vertical bar (pillar, leg) across the box
        bar = int(bw * rng.uniform(0.1, 0.3))
        cx = int(rng.uniform(x0, x1))
        shape[max(0, y0 - bh) : y1, max(0, cx - bar // 2) : cx + bar // 2 + 1] = 1
    else:  # a blob entering from one side
        cx = int(rng.choice([x0, x1]))
        cy = int(rng.uniform(y0, y1))
        axes = (int(bw * rng.uniform(0.15, 0.4)), int(bh * rng.uniform(0.15, 0.5)))
        cv2.ellipse(shape, (cx, cy), axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    m = shape.astype(np.float32)[..., None]
    out: FloatImage = img * (1 - m) + tex * m
    return out


PERSON_HEIGHT_M = 1.7
"""A standing person, for the occluders that the site puts in front of a robot."""
PERSON_WIDTH_M = 0.45
PERSON_NEARER = (1.0, 1.6)
"""How much nearer the camera than the robot a person stands, as the growth of their image
(1: beside the robot; 1.6: well in front of it)."""


def occlude_by_person(
    rng: np.random.Generator,
    bank: TextureBank,
    img: FloatImage,
    box: tuple[int, int, int, int],
    robot_height_m: float,
) -> FloatImage:
    """Stand a person in front of the robot: legs, torso and head in textured clothing,
    sized from the robot's image box and height (a person is PERSON_HEIGHT_M tall) and
    placed anywhere from beside the box to across it, so from none to all of the robot is
    hidden. The label stays the whole footprint: the gateway needs the footprint of a
    robot someone walks past (`sim evalset --occluders` measures it)."""
    x0, y0, x1, y1 = box
    bw, bh = x1 - x0, y1 - y0
    if bw < 4 or bh < 4:
        return img
    h, w = img.shape[:2]
    px_per_m = bh / max(robot_height_m, 0.05) * float(rng.uniform(*PERSON_NEARER))
    tall, wide = PERSON_HEIGHT_M * px_per_m, PERSON_WIDTH_M * px_per_m
    cx = float(rng.uniform(x0 - wide / 2, x1 + wide / 2))
    feet = float(rng.uniform(y1, y1 + 0.5 * bh))  # nearer the camera: lower in the image
    parts = ((0.0, 0.5, 0.8), (0.5, 0.85, 1.0), (0.85, 1.0, 0.45))  # legs, torso, head
    colours = [cv2.resize(bank.pick(rng), (w, h)).astype(np.float32) for _ in parts]
    out = img.copy()
    for (lo, hi, width), tex in zip(parts, colours, strict=True):
        half = wide * width / 2
        # the part's rectangle, both ends' pixels included, clipped to the picture
        rows = slice(max(int(feet - hi * tall), 0), max(int(feet - lo * tall) + 1, 0))
        cols = slice(max(int(cx - half), 0), max(int(cx + half) + 1, 0))
        out[rows, cols] = tex[rows, cols]
    return out


def degrade(rng: np.random.Generator, img: FloatImage, amount: float = 1.0) -> Image:
    """Camera-like degradation: defocus or motion blur, sensor noise, JPEG compression."""
    x = img
    r = rng.random()
    if r < 0.35:
        x = np.asarray(
            cv2.GaussianBlur(x, (0, 0), rng.uniform(0.3, 1.2 * amount + 0.3)), np.float32
        )
    elif r < 0.5:
        k = int(rng.integers(3, 6))
        kernel = np.zeros((k, k), np.float32)
        kernel[k // 2, :] = 1.0 / k
        rot = cv2.getRotationMatrix2D((k / 2 - 0.5, k / 2 - 0.5), float(rng.uniform(0, 180)), 1.0)
        kernel = np.asarray(cv2.warpAffine(kernel, rot, (k, k)), np.float32)
        x = np.asarray(cv2.filter2D(x, -1, kernel / max(float(kernel.sum()), 1e-6)), np.float32)
    sigma = rng.uniform(0.0, 6.0 * amount)
    x = x + rng.normal(0.0, sigma, size=x.shape).astype(np.float32)
    out = np.clip(x, 0, 255).astype(np.uint8)
    quality = int(rng.uniform(35, 95))
    ok, buf = cv2.imencode(".jpg", out[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
    decoded = cv2.imdecode(buf, cv2.IMREAD_COLOR) if ok else None
    if decoded is not None:
        out = np.ascontiguousarray(np.asarray(decoded, np.uint8)[..., ::-1])
    return out
