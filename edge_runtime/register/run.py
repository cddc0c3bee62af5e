"""`nerfoot site register` on a gateway config: the cameras it names registered from track
logs or from marker pictures, merged into the site file beside it (entries registered
now replace those of the same camera; the others stay)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from edge_runtime.config import EdgeConfig, load_config
from edge_runtime.register import markers as marker_fit
from edge_runtime.register import tracks as track_fit
from nerfoot.errors import InputError
from nerfoot.formats.bundle import load_bundle
from nerfoot.formats.markers import load_markers
from nerfoot.formats.site import Site, SiteCamera, load_site, site_path, write_site
from nerfoot.formats.tracks import read_track_logs


@dataclass(frozen=True)
class Registration:
    """A registration's outcome: the site file to write and what to tell people."""

    site: Site
    path: Path
    registered: dict[str, SiteCamera]
    unregistered: dict[str, str]
    """camera -> why it was not registered"""
    details: dict[str, Any] = field(default_factory=dict)
    """the method's own figures (overlaps, markers found)"""

    def write(self) -> None:
        """Write the site file (atomically), where anything was registered."""
        if self.registered:
            write_site(self.path, self.site)

    def report(self) -> dict[str, Any]:
        """The `--json` object."""
        return {
            "site": str(self.path),
            "registered": {
                name: entry.model_dump(exclude_none=True) for name, entry in self.registered.items()
            },
            "unregistered": self.unregistered,
            **self.details,
        }


def _existing(path: Path) -> Site:
    """The site file at `path`, or an empty site where there is none yet."""
    return load_site(path) if path.is_file() else Site()


def _check_cameras(names: Sequence[str], config: EdgeConfig, path: Path, where: str) -> None:
    for name in names:
        if name not in config.cameras:
            known = ", ".join(config.cameras)
            raise InputError(
                f"no camera {name!r} in the config (has: {known})", path=path, field=where
            )


def from_tracks(
    config_path: Path,
    logs: Sequence[Path],
    *,
    reference: str | None = None,
    out: Path | None = None,
    threshold_m: float = track_fit.INLIER_M,
) -> Registration:
    """Register the config's cameras from the robot's poses in `logs` (track logs): every
    overlap fitted, chained from `reference` (default: the config's first camera), whose
    site pose is the site file's where it has one, else the site origin."""
    config = load_config(config_path)
    path = out or config.site or site_path(config_path)
    site = _existing(path)
    cameras = list(config.cameras)
    reference = reference or cameras[0]
    _check_cameras([reference], config, config_path, "cameras")
    records = [r for r in read_track_logs(logs) if r.camera in config.cameras]
    if not records:
        raise InputError(f"no record of the config's cameras ({', '.join(cameras)})", path=logs[0])
    found = track_fit.overlaps(records, cameras, threshold_m)
    placed = track_fit.chain(found, reference, site.cameras.get(reference))
    registered = {name: entry for name, entry in placed.items() if name != reference}
    if reference not in site.cameras:
        registered[reference] = placed[reference]
    unregistered = {
        name: "no fitted overlap chains it to the reference"
        for name in cameras
        if name not in placed
    }
    overlaps = [_overlap_json(o) for o in found]
    return Registration(
        site.with_cameras(registered),
        path,
        registered,
        unregistered,
        {"method": "tracks", "reference": reference, "records": len(records), "overlaps": overlaps},
    )


def _overlap_json(overlap: track_fit.Overlap) -> dict[str, Any]:
    a, b = overlap.cameras
    out: dict[str, Any] = {"a": a, "b": b, "pairs": len(overlap.pairs), "refused": overlap.refused}
    if overlap.fit is not None:
        T = overlap.fit.transform
        out["T_b_a"] = {"x": T.x, "y": T.y, "yaw_deg": math.degrees(T.yaw)}
        out["residuals"] = overlap.residuals().model_dump(exclude_none=True)
    return out


def read_picture(path: Path) -> npt.NDArray[np.uint8]:
    """A camera picture (any format OpenCV reads), BGR; InputError naming the file."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise InputError("not a picture OpenCV can read", path=path)
    return np.asarray(image, dtype=np.uint8)


def from_markers(
    config_path: Path,
    layout_path: Path,
    pictures: Mapping[str, Path],
    *,
    out: Path | None = None,
    threshold_m: float = marker_fit.INLIER_M,
) -> Registration:
    """Register each camera of `pictures` (camera -> a picture it took) from the markers of
    the layout it shows, through the bundle's calibration of that camera."""
    config = load_config(config_path)
    path = out or config.site or site_path(config_path)
    site = _existing(path)
    _check_cameras(list(pictures), config, config_path, "cameras")
    layout = load_markers(layout_path)
    bundle = load_bundle(
        config.bundle.path, precisions=(config.bundle.precision,), verify_models=False
    )
    calibrations = {name: bundle.camera(config.cameras[name].calibration) for name in pictures}
    views = marker_fit.register_markers(
        {name: read_picture(p) for name, p in pictures.items()}, calibrations, layout, threshold_m
    )
    registered = {v.camera: v.entry() for v in views if v.refused is None}
    unregistered = {v.camera: str(v.refused) for v in views if v.refused is not None}
    markers = {v.camera: {"found": list(v.found), "unknown": list(v.unknown)} for v in views}
    return Registration(
        site.with_cameras(registered),
        path,
        registered,
        unregistered,
        {"method": "markers", "markers": markers},
    )
