"""The evaluation image set `nerfoot-evalset/1`: images, footprint masks and `meta.json`.

`load_evalset` validates meta.json and that every listed image and mask exists, so an
evaluation fails before it starts rather than halfway. `EvalSetWriter` builds a set in a
temporary folder and renames it into place when complete (nothing half-written).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Iterator
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from nerfoot.atomic import atomic_path, write_json
from nerfoot.errors import InputError
from nerfoot.formats.capture import parse_camera, parse_matrix, read_json
from nerfoot.geometry import Camera
from nerfoot.geometry.types import Mat4

log = logging.getLogger(__name__)

FORMAT = "nerfoot-evalset/1"
META_JSON = "meta.json"


@dataclass(frozen=True)
class EvalItem:
    """One image of the set: file names and the robot's floor pose (world frame of meta)."""

    image: str
    x: float
    y: float
    yaw_rad: float
    extra: dict[str, Any]


@dataclass(frozen=True, eq=False)
class EvalSet:
    """A validated evaluation set."""

    root: Path
    camera: Camera
    T_cam_world: Mat4
    items: list[EvalItem]
    meta: dict[str, Any]

    def __len__(self) -> int:
        return len(self.items)

    def image(self, index: int) -> npt.NDArray[np.uint8]:
        """Colour image `index`, BGR uint8."""
        path = self.root / "images" / self.items[index].image
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise InputError("cannot read image", path=path)
        return np.asarray(img, dtype=np.uint8)

    def mask(self, index: int) -> npt.NDArray[np.uint8]:
        """Footprint mask `index`, uint8, 255 = footprint."""
        path = self.root / "masks" / self.items[index].image
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise InputError("cannot read mask", path=path)
        return np.asarray(img, dtype=np.uint8)

    def __iter__(self) -> Iterator[tuple[EvalItem, npt.NDArray[np.uint8], npt.NDArray[np.uint8]]]:
        """(item, image, mask) for every item, in order."""
        for i, item in enumerate(self.items):
            yield item, self.image(i), self.mask(i)


def load_evalset(folder: str | Path) -> EvalSet:
    """Load and validate a `nerfoot-evalset/1` folder."""
    root = Path(folder)
    path = root / META_JSON
    meta = read_json(path)
    if not isinstance(meta, dict):
        raise InputError("must be a JSON object", path=path)
    if meta.get("format", FORMAT) != FORMAT:
        raise InputError(f"unknown format {meta.get('format')!r}", path=path, field="format")
    camera = parse_camera(meta.get("camera"), path)
    T = parse_matrix(meta.get("T_cam_world"), (4, 4), path, "T_cam_world")
    raw_items = meta.get("items")
    if not isinstance(raw_items, list) or not raw_items:
        raise InputError("needs a non-empty list", path=path, field="items")
    items = []
    for i, it in enumerate(raw_items):
        try:
            known = {"image", "x", "y", "yaw_rad"}
            item = EvalItem(
                image=str(it["image"]),
                x=float(it["x"]),
                y=float(it["y"]),
                yaw_rad=float(it["yaw_rad"]),
                extra={k: v for k, v in it.items() if k not in known},
            )
        except (KeyError, TypeError, ValueError):
            raise InputError("needs image, x, y, yaw_rad", path=path, field=f"items[{i}]") from None
        for sub in ("images", "masks"):
            if not (root / sub / item.image).is_file():
                raise InputError("file is missing", path=root / sub / item.image)
        items.append(item)
    return EvalSet(root=root, camera=camera, T_cam_world=T, items=items, meta=meta)


class EvalSetWriter:
    """Writes an evaluation set item by item; the folder appears complete on `close()`."""

    def __init__(self, folder: str | Path, camera: Camera, T_cam_world: Mat4, **meta: Any) -> None:
        self._stack = ExitStack()
        self._tmp = self._stack.enter_context(atomic_path(folder))
        (self._tmp / "images").mkdir(parents=True)
        (self._tmp / "masks").mkdir()
        self._meta: dict[str, Any] = {
            "format": FORMAT,
            "camera": camera.to_dict(),
            "T_cam_world": np.asarray(T_cam_world).tolist(),
            **meta,
            "items": [],
        }

    def add(
        self,
        image: npt.NDArray[np.uint8],
        mask: npt.NDArray[np.uint8],
        x: float,
        y: float,
        yaw_rad: float,
        **extra: Any,
    ) -> None:
        """Add one image, its footprint mask and the robot's pose."""
        name = f"{len(self._meta['items']):04d}.png"
        for sub, pixels in (("images", image), ("masks", mask)):
            if not cv2.imwrite(str(self._tmp / sub / name), pixels):
                raise OSError(f"OpenCV cannot write {sub}/{name} (shape {pixels.shape})")
        self._meta["items"].append({"image": name, "x": x, "y": y, "yaw_rad": yaw_rad, **extra})

    def close(self) -> None:
        """Write meta.json and move the set into place."""
        write_json(self._tmp / META_JSON, self._meta)
        self._stack.close()

    def __enter__(self) -> EvalSetWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self._stack.__exit__(exc_type, exc, tb)


def write_evalset(
    folder: str | Path,
    camera: Camera,
    T_cam_world: Mat4,
    items: Iterable[tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint8], float, float, float]],
    **meta: Any,
) -> int:
    """Write a whole set from (image, mask, x, y, yaw_rad) tuples; returns how many."""
    n = 0
    with EvalSetWriter(folder, camera, T_cam_world, **meta) as writer:
        for image, mask, x, y, yaw in items:
            writer.add(image, mask, x, y, yaw)
            n += 1
    return n
