"""Procedural textures (wood, tiles, concrete, ...) made with numpy, deterministic by seed.

Hand-written on purpose: a few lines of noise per material keep the package free of image
assets and give structure-from-motion and the segmenter real texture to look at.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

log = logging.getLogger(__name__)

SIZE = 512
Gray = npt.NDArray[np.float64]


def _noise(rng: np.random.Generator, size: int, cells: int) -> Gray:
    """Smooth value noise in [-1, 1]: a random grid of `cells` x `cells`, bicubic upsampled."""
    grid = rng.uniform(-1.0, 1.0, (cells + 3, cells + 3))
    big = cv2.resize(grid, (size + 3 * size // cells,) * 2, interpolation=cv2.INTER_CUBIC)
    off = size // cells
    out: Gray = np.asarray(big, dtype=np.float64)[off : off + size, off : off + size]
    return out


def _fractal(rng: np.random.Generator, size: int, octaves: tuple[int, ...]) -> Gray:
    total = np.zeros((size, size))
    for i, cells in enumerate(octaves):
        total += _noise(rng, size, cells) / (2.0**i)
    out: Gray = total / np.abs(total).max()
    return out


def _wood(rng: np.random.Generator, n: int) -> Gray:
    planks = 6
    rows = np.arange(n) * planks // n
    tone = rng.uniform(-0.25, 0.25, planks)[rows][:, None]
    grain = 0.12 * np.sin(np.linspace(0, 60, n)[None, :] + 4.0 * _noise(rng, n, 4))
    grain = grain + 0.08 * _noise(rng, n, 64)
    img = tone + grain
    img[(np.arange(n) % (n // planks)) < 2] = -0.6  # gaps between planks
    offsets = rng.integers(0, n, planks)
    for k in range(planks):  # plank ends, staggered
        band = rows == k
        img[band, offsets[k] : offsets[k] + 2] = -0.6
    return img


def _tiles(rng: np.random.Generator, n: int) -> Gray:
    count = 4
    idx = np.arange(n) * count // n
    tone = rng.uniform(-0.15, 0.15, (count, count))[idx[:, None], idx[None, :]]
    img = tone + 0.08 * _fractal(rng, n, (16, 64))
    grout = (np.arange(n) % (n // count)) < 4
    img[grout, :] = -0.5
    img[:, grout] = -0.5
    return img


def _concrete(rng: np.random.Generator, n: int) -> Gray:
    img = 0.3 * _fractal(rng, n, (4, 16, 64, 128))
    speckle = rng.random((n, n)) < 0.01
    img[speckle] -= 0.5
    return img


def _carpet(rng: np.random.Generator, n: int) -> Gray:
    return 0.15 * _fractal(rng, n, (8, 32)) + 0.15 * rng.uniform(-1, 1, (n, n))


def _plaster(rng: np.random.Generator, n: int) -> Gray:
    return 0.07 * _fractal(rng, n, (8, 32, 128))


def _fabric(rng: np.random.Generator, n: int) -> Gray:
    x = np.arange(n)
    weave: Gray = 0.1 * np.sign(np.sin(x[:, None] * 0.8) * np.sin(x[None, :] * 0.8))
    return weave + 0.1 * _fractal(rng, n, (16, 64))


def _plain(rng: np.random.Generator, n: int) -> Gray:
    return 0.03 * _fractal(rng, n, (8, 64))


_PATTERNS: dict[str, Callable[[np.random.Generator, int], Gray]] = {
    "wood": _wood,
    "tiles": _tiles,
    "concrete": _concrete,
    "carpet": _carpet,
    "plaster": _plaster,
    "fabric": _fabric,
    "plain": _plain,
}


def make_texture(
    name: str, color: tuple[float, float, float], seed: int, size: int = SIZE
) -> npt.NDArray[np.uint8]:
    """An RGB uint8 texture of material `name` tinted by `color` (RGB 0..1)."""
    rng = np.random.default_rng(seed)
    shade: Gray = 1.0 + _PATTERNS[name](rng, size)
    rgb = np.clip(shade[:, :, None] * np.asarray(color)[None, None, :], 0.0, 1.0)
    out: npt.NDArray[np.uint8] = (rgb * 255.0 + 0.5).astype(np.uint8)
    return out


def write_texture(folder: Path, name: str, color: tuple[float, float, float], seed: int) -> Path:
    """Write the texture as PNG into `folder` (pybullet loads textures from files)."""
    path = folder / f"{name}-{seed}-{'-'.join(f'{c:.3f}' for c in color)}.png"
    if not path.exists():
        rgb = make_texture(name, color, seed)
        cv2.imwrite(str(path), rgb[:, :, ::-1])
    return path
