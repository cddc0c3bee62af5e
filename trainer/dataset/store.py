"""The dataset folder: images/NNNNNN.jpg, masks/NNNNNN.png and labels.json.

labels.json: {"format": "nerfoot-dataset/1", "width", "height", "items": [{"image",
"mask", "heading_rad", "source": "synthetic" | "capture", "split": "train" | "val"}]}.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.atomic import write_json
from nerfoot.errors import InputError
from trainer.dataset.compose import Sample

log = logging.getLogger(__name__)

FORMAT = "nerfoot-dataset/1"
_JPEG_QUALITY = 95


class DatasetWriter:
    """Writes samples into a (temporary) dataset folder; `finish` writes labels.json."""

    def __init__(self, root: Path, width: int, height: int) -> None:
        self.root = root
        self.width, self.height = width, height
        (root / "images").mkdir(parents=True, exist_ok=True)
        (root / "masks").mkdir(parents=True, exist_ok=True)
        self.items: list[dict[str, Any]] = []

    def add(self, sample: Sample, source: str, split: str) -> None:
        """Write one sample's image and mask and record its labels."""
        i = len(self.items)
        image, mask = f"images/{i:06d}.jpg", f"masks/{i:06d}.png"
        cv2.imwrite(
            str(self.root / image),
            sample.image[..., ::-1],
            [cv2.IMWRITE_JPEG_QUALITY, _JPEG_QUALITY],
        )
        cv2.imwrite(str(self.root / mask), sample.mask)
        self.items.append(
            {
                "image": image,
                "mask": mask,
                "heading_rad": sample.heading,
                "source": source,
                "split": split,
            }
        )

    def finish(self, extra: dict[str, Any]) -> None:
        """Write labels.json (the folder is complete once it exists)."""
        write_json(
            self.root / "labels.json",
            {
                "format": FORMAT,
                "width": self.width,
                "height": self.height,
                **extra,
                "items": self.items,
            },
        )


@dataclass(frozen=True)
class LoadedDataset:
    """A dataset in memory at one size: images (N, H, W, 3) uint8 RGB, soft masks (N, H, W)
    uint8 (0..255, area-resampled), headings (N,), split and source per item."""

    images: npt.NDArray[np.uint8]
    masks: npt.NDArray[np.uint8]
    headings: npt.NDArray[np.float32]
    split: npt.NDArray[np.str_]
    source: npt.NDArray[np.str_]


def read_labels(root: Path) -> dict[str, Any]:
    """labels.json of a dataset folder, checked for its format."""
    path = root / "labels.json"
    try:
        meta: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"not a dataset ({exc})", path=path) from None
    if meta.get("format") != FORMAT:
        raise InputError(f"expected {FORMAT!r}", path=path, field="format")
    return meta


def load_dataset(root: Path, width: int, height: int) -> LoadedDataset:
    """Every item of a dataset folder, resized to `width` x `height`."""
    meta = read_labels(root)
    items = meta["items"]
    n = len(items)
    images = np.empty((n, height, width, 3), np.uint8)
    masks = np.empty((n, height, width), np.uint8)
    for i, item in enumerate(items):
        img = cv2.imread(str(root / item["image"]), cv2.IMREAD_COLOR)
        mask = cv2.imread(str(root / item["mask"]), cv2.IMREAD_GRAYSCALE)
        if img is None or mask is None:
            raise InputError("cannot read image or mask", path=root / item["image"])
        images[i] = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)[..., ::-1]
        masks[i] = cv2.resize(mask, (width, height), interpolation=cv2.INTER_AREA)
    return LoadedDataset(
        images=images,
        masks=masks,
        headings=np.array([it["heading_rad"] for it in items], np.float32),
        split=np.array([it["split"] for it in items]),
        source=np.array([it["source"] for it in items]),
    )
