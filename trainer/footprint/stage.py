"""Stage footprint of `nerfoot train`: the robot's outline on the floor, from the field.

Writes `DIR/footprint.json` (SPEC: `polygon_m` in the robot frame, plus `area_m2`,
`height_m` and how it was read) and `DIR/footprint.png` (the footprint drawn over the
downward view of the field).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from nerfoot import atomic
from nerfoot.formats.poses import read_poses
from nerfoot.geometry.types import Mat4
from trainer.footprint.extract import FootprintResult, FootprintSettings, extract_footprint
from trainer.nerf import load_field
from trainer.nerf.plane import fit_plane
from trainer.nerf.store import set_threads
from trainer.pipeline.stage import Metrics, Stage, StageContext

FOOTPRINT_JSON = "footprint.json"
FOOTPRINT_PNG = "footprint.png"


def footprint_json(
    result: FootprintResult, settings: FootprintSettings, T_cam_floor: Mat4 | None
) -> dict[str, Any]:
    """The `footprint.json` object (with the camera over the floor frame when known)."""
    obj: dict[str, Any] = {
        "polygon_m": result.footprint.to_json(),
        "area_m2": result.footprint.area,
        "height_m": result.height_m,
        "source": "field",
        "settings": settings.model_dump(mode="json"),
    }
    if T_cam_floor is not None:
        obj["T_cam_floor"] = np.asarray(T_cam_floor).tolist()
    return obj


def footprint_png(result: FootprintResult) -> bytes:
    """The downward view (x up, y left) with the footprint outline and opaque columns."""
    img = (np.clip(result.colour, 0, 1) * 255).astype(np.uint8)
    solid = result.solid
    img[solid] = (0.7 * img[solid] + 0.3 * np.array([0, 90, 255])).astype(np.uint8)
    scale = 2
    big = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    px = result.to_pixels(result.footprint.points) * scale + (scale - 1) / 2
    cv2.polylines(big, [np.round(px).astype(np.int32).reshape(-1, 1, 2)], True, (0, 255, 0), 1)
    ok, png = cv2.imencode(".png", cv2.cvtColor(big, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("cannot encode footprint.png")
    return bytes(png.tobytes())


def camera_over_floor(work: Path) -> Mat4 | None:
    """The camera over the floor frame (SPEC: the robot frame at the first posed frame),
    fitted to the field's refined poses (or stage poses'): the spin model's shared pose."""
    for path in (work / "field" / "poses.json", work / "poses.json"):
        if path.exists():
            poses = read_poses(path)
            T_cf, _ = fit_plane(np.stack([poses[f] for f in sorted(poses)]))
            return T_cf
    return None


def write_footprint(work: Path, result: FootprintResult, settings: FootprintSettings) -> None:
    """Write footprint.json and footprint.png into a work folder, atomically."""
    atomic.write_bytes(work / FOOTPRINT_PNG, footprint_png(result))
    obj = footprint_json(result, settings, camera_over_floor(work))
    atomic.write_json(work / FOOTPRINT_JSON, obj)


PROFILES = {"quick": FootprintSettings(), "full": FootprintSettings(cell_m=0.002)}
"""Stage footprint's settings per `nerfoot train --profile`."""


class FootprintStage(Stage[FootprintSettings]):
    """Read the footprint and height off the trained field."""

    name = "footprint"
    needs = ("nerf",)
    outputs = (FOOTPRINT_JSON, FOOTPRINT_PNG)
    version = 3
    settings_model = FootprintSettings
    profiles = PROFILES

    def run(self, ctx: StageContext[FootprintSettings]) -> Metrics:
        """Load the field, extract the footprint, write it."""
        settings = ctx.settings
        set_threads()
        result = extract_footprint(load_field(ctx.path("field")), settings)
        write_footprint(ctx.work, result, settings)
        ctx.note(
            f"footprint: {len(result.footprint.points)} vertices, "
            f"{result.footprint.area:.4f} m2, height {result.height_m:.3f} m"
        )
        return {
            "area_m2": round(result.footprint.area, 5),
            "height_m": round(result.height_m, 4),
            "vertices": len(result.footprint.points),
        }
