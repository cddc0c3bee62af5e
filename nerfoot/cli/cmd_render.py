"""`nerfoot render DIR --poses POSES.json --out IMGDIR`: the trained field at given cameras."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from nerfoot.cli.tree import CommandTree, emit_json
from nerfoot.errors import InputError

_NAME = re.compile(r"^[A-Za-z0-9._-]+$")


def register(tree: CommandTree) -> None:
    """Add `nerfoot render`."""
    parser = tree.command(
        "render",
        _render,
        help="render the trained field at given cameras (robot alone, on black)",
        description=(
            "Render the radiance field of a work folder at each camera of a JSON list "
            '[{"name", "K": 3x3, "width", "height", "T_cam_robot": 4x4}] (robot frame of the '
            "work folder's poses.json). Writes NAME.png (RGB on black) and NAME_alpha.png."
        ),
    )
    parser.add_argument("dir", type=Path, help="work folder of `nerfoot train` (or its field/)")
    parser.add_argument("--poses", type=Path, required=True, help="JSON list of cameras")
    parser.add_argument("--out", type=Path, required=True, help="folder for the images")
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")


def _cameras(path: Path) -> list[dict[str, Any]]:
    """Parse and check the camera list up front, so nothing is rendered from half a file."""
    try:
        items = json.loads(path.read_text(encoding="utf-8"))
    except OSError:
        raise InputError("missing or unreadable", path=path) from None
    except ValueError as exc:
        raise InputError(f"not JSON ({exc})", path=path) from None
    if not isinstance(items, list) or not items:
        raise InputError("must be a non-empty JSON list of cameras", path=path)
    out = []
    for i, item in enumerate(items):
        where = f"[{i}]"
        if not isinstance(item, dict):
            raise InputError("must be an object", path=path, field=where)
        name = str(item.get("name", ""))
        if not _NAME.match(name):
            raise InputError("name must be a plain file name", path=path, field=f"{where}.name")
        try:
            K = np.asarray(item["K"], dtype=np.float64)
            T = np.asarray(item["T_cam_robot"], dtype=np.float64)
            width, height = int(item["width"]), int(item["height"])
        except (KeyError, TypeError, ValueError) as exc:
            msg = f"needs K, width, height, T_cam_robot ({exc})"
            raise InputError(msg, path=path, field=where) from None
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise InputError("not a valid 3x3 intrinsic matrix", path=path, field=f"{where}.K")
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise InputError("not a finite 4x4 matrix", path=path, field=f"{where}.T_cam_robot")
        if not (0 < width <= 8192 and 0 < height <= 8192):
            raise InputError("width/height out of range", path=path, field=where)
        out.append({"name": name, "K": K, "T": T, "width": width, "height": height})
    return out


def _render(args: argparse.Namespace) -> int:
    import cv2  # noqa: PLC0415

    from nerfoot import atomic  # noqa: PLC0415
    from nerfoot.geometry import Camera  # noqa: PLC0415
    from trainer.nerf import load_field, render_view  # noqa: PLC0415 (import-light CLI)
    from trainer.nerf.store import set_threads  # noqa: PLC0415

    cameras = _cameras(args.poses)
    set_threads()
    fld = load_field(args.dir)
    written = []
    for cam in cameras:
        camera = Camera.from_K(cam["K"], cam["width"], cam["height"])
        rgb, alpha = render_view(fld, camera, cam["T"])
        bgr = cv2.cvtColor((rgb * 255).round().astype(np.uint8), cv2.COLOR_RGB2BGR)
        for suffix, img in (("", bgr), ("_alpha", (alpha * 255).round().astype(np.uint8))):
            ok, png = cv2.imencode(".png", img)
            if not ok:
                raise RuntimeError("cannot encode PNG")
            target = args.out / f"{cam['name']}{suffix}.png"
            atomic.write_bytes(target, png.tobytes())
        written.append(str(args.out / f"{cam['name']}.png"))
    if args.json:
        emit_json({"images": written})
    return 0
