"""The gateway's site config for a simulated room: what an integrator would write for it.

Each world camera the bundle has a calibration for becomes a daemon camera with its
drivable floor given as an image mask (the world's drivable floor drawn through the true
camera, `SimWorld.drivable_mask`, as a site's floor is painted over a camera picture), and
every robot a zenoh robot with a key of its own. The files (keys, masks) go in one folder;
the config is returned as a plain dict, so it can be validated in process or written as
the TOML file `nerfoot edge run` reads.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2

from drivers import generate_key, write_key
from nerfoot.errors import InputError
from nerfoot.formats.bundle import Bundle
from nerfoot.sim.world import SimWorld

DEFAULT_LIMITS = {"v_max": 0.5, "w_max": 1.2, "a_max": 1.0, "alpha_max": 3.0}
"""A building robot's drive near people: half a metre a second, as the synthetic loop."""


@dataclass(frozen=True)
class SitePlan:
    """What the site holds: robot id -> the cameras that watch it, the controller, and where
    each camera's frames come from (default: the world's own `sim` source)."""

    robots: Mapping[str, tuple[str, ...]]
    controller: str = "footprint"
    limits: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_LIMITS))
    margin_m: float | None = None
    """The planner's clearance from forbidden floor (None: the config's default)."""
    sources: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """camera -> {"source": ..., "kind": ...} to read it elsewhere (an HTTP stream)."""
    fps: float | None = None
    """Frame rate cap of every camera (None: the world camera's own rate)."""
    calibrations: Mapping[str, str] = field(default_factory=dict)
    """world camera -> the bundle's name for it (default: the same name)."""
    crops: bool = False
    """segment tracked robots with the bundle's crop model (the gateway's `crops.enabled`)"""


def camera_names(
    bundle: Bundle, world: SimWorld, calibrations: Mapping[str, str] | None = None
) -> list[str]:
    """The world's cameras the bundle is calibrated for (under the same name, or the one
    `calibrations` gives), in world order. InputError when there is none: the daemon would
    watch nothing."""
    names = [n for n in world.cameras if (calibrations or {}).get(n, n) in bundle.cameras]
    if not names:
        raise InputError(
            f"the bundle's cameras ({', '.join(sorted(bundle.cameras))}) are none of the "
            f"world's ({', '.join(world.cameras)}): name captures after the world's cameras "
            "or `nerfoot calibrate --name`",
            path=bundle.root,
            field="cameras",
        )
    return names


def site_config(
    world: SimWorld,
    bundle: Bundle,
    plan: SitePlan,
    folder: Path,
    links: Mapping[str, Mapping[str, Any]],
    *,
    http_port: int = 0,
    extra: Mapping[str, Any] | None = None,
    key_files: Mapping[str, Path] | None = None,
) -> dict[str, Any]:
    """The daemon config (a dict `EdgeConfig.model_validate` takes) for `world` on `bundle`,
    its keys and floor masks written into `folder`. `links`: robot id -> zenoh options of
    its link (where the gateway reaches it). `extra`: further top-level sections.
    `key_files`: robot id -> an existing key file to use (another gateway's of the same
    site); a new key is written for each robot not in it."""
    folder.mkdir(parents=True, exist_ok=True)
    watched = {cam for cams in plan.robots.values() for cam in cams}
    known = set(camera_names(bundle, world, plan.calibrations))
    if watched - known:
        raise InputError(
            f"cameras {sorted(watched - known)} are not both in the world and the bundle",
            path=bundle.root,
            field="cameras",
        )
    cameras = {}
    for cam in (c for c in world.cameras if c in watched):
        mask = folder / f"floor-{cam}.png"
        if not cv2.imwrite(str(mask), world.drivable_mask(cam)):
            raise InputError("cannot write the floor mask", path=mask)
        source = dict(plan.sources.get(cam, {"source": f"sim:{cam}", "kind": "sim"}))
        cameras[cam] = {
            **source,
            "calibration": plan.calibrations.get(cam, cam),
            "floor": {"mask": str(mask), "mask_frame": "image"},
            "robots": [rid for rid, cams in plan.robots.items() if cam in cams],
            "fps": plan.fps or world.config.camera(cam).fps,
        }
    robots = {}
    for rid in plan.robots:
        key = (key_files or {}).get(rid)
        if key is None:
            key = folder / f"{rid}.key"
            write_key(key, generate_key())
        robots[rid] = {
            "transport": "zenoh",
            "key_file": str(key),
            "options": dict(links[rid]),
            "limits": dict(plan.limits),
        }
    planner: dict[str, Any] = {"footprint": plan.controller}
    if plan.margin_m is not None:
        planner["margin_m"] = plan.margin_m
    return {
        "bundle": {"path": str(bundle.root), "precision": "int8", "threads": 1},
        "cameras": cameras,
        "robots": robots,
        "planner": planner,
        "crops": {"enabled": plan.crops},
        "zenoh": {"enabled": False},
        "http": {"port": http_port},
        **(extra or {}),
    }
