"""The live view's overlay: drivable floor, footprint, candidate arcs, goals, robot state."""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np
import numpy.typing as npt
import shapely

from nerfoot.geometry import floor_to_image
from nerfoot.geometry.polygon import footprint_pixels

if TYPE_CHECKING:
    from edge_runtime.daemon import EdgeDaemon

_GREEN, _CYAN, _MAGENTA = (0, 200, 0), (230, 230, 0), (230, 0, 230)
_GREY, _RED, _BLUE = (170, 170, 170), (0, 0, 230), (255, 80, 0)
_YELLOW = (0, 220, 255)


def _poly(
    img: npt.NDArray[np.uint8],
    px: npt.NDArray[np.float64],
    colour: tuple[int, int, int],
    closed: bool,
    width: int = 1,
) -> None:
    px = px[np.all(np.isfinite(px), axis=1)]
    if len(px) >= 2:
        pts = np.clip(np.round(px), -1e5, 1e5).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(img, [pts], closed, colour, width, cv2.LINE_AA)


def draw(daemon: EdgeDaemon, camera: str) -> npt.NDArray[np.uint8]:
    """The camera's newest frame with everything the daemon knows drawn on it."""
    pipe = daemon.pipelines.get(camera)
    frame = pipe.reader.latest() if pipe else None
    if pipe is None or frame is None:
        img = np.zeros((240, 320, 3), np.uint8)
        text = daemon.bundle_error or "no frame yet"
        cv2.putText(img, text[:40], (8, 120), cv2.FONT_HERSHEY_SIMPLEX, 0.45, _RED, 1)
        return img
    img = frame.image.copy()
    h, w = img.shape[:2]
    cam = pipe.model.fitter.for_size(w, h)
    T = pipe.model.calibration.T_cam_floor
    for poly in getattr(pipe.model.floor.region, "geoms", []):
        ring = np.asarray(shapely.segmentize(poly.exterior, 0.05).coords)
        _poly(img, floor_to_image(cam, T, ring), _GREEN, True, 2)
    per = pipe.latest
    if per is not None:
        for obs in per.observations:
            _poly(img, obs.outline_px, _CYAN, True)
    y = 18
    for rid, tracker in pipe.trackers.items():
        status = daemon.robot_status(rid, frame.t)
        if tracker.track is not None and daemon.bundle is not None:
            px = footprint_pixels(daemon.bundle.footprint, tracker.track.pose, cam, T, 0.02)
            _poly(img, px, _MAGENTA, True, 2)
        goal = daemon.planning.goal_json(rid, camera) if daemon.planning else None
        if goal is not None:  # the waypoints, the last one ringed
            px = floor_to_image(cam, T, np.asarray(goal["waypoints"], float))
            _poly(img, px, _YELLOW, False, 1)
            if np.all(np.isfinite(px[-1])):
                centre = np.clip(np.round(px[-1]), -1e5, 1e5).astype(int)
                cv2.circle(img, (int(centre[0]), int(centre[1])), 6, _YELLOW, 2, cv2.LINE_AA)
        plan = pipe.plans.get(rid)
        if plan is not None and daemon.planning is not None:
            for path, safe, chosen in daemon.planning.arcs(plan):
                colour = _BLUE if chosen else (_GREY if safe else _RED)
                _poly(img, floor_to_image(cam, T, path), colour, False, 3 if chosen else 1)
        cmd = status["command"]
        text = f"{rid}: v={cmd['v']:+.2f} w={cmd['w']:+.2f} " + (
            f"STOP {status['stopped']}" if status["stopped"] else "driving"
        )
        cv2.putText(
            img, text, (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA
        )
        y += 18
    return img


def render_jpeg(daemon: EdgeDaemon, camera: str, quality: int = 80) -> bytes:
    """`draw` encoded as JPEG."""
    ok, buf = cv2.imencode(".jpg", draw(daemon, camera), [cv2.IMWRITE_JPEG_QUALITY, quality])
    return buf.tobytes() if ok else b""
