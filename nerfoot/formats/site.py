"""The site file `nerfoot-site/1` (`site.toml` beside a gateway config): where each camera's
floor frame lies in the one site frame, as `nerfoot site register` found it (docs/site.md).

```toml
format = "nerfoot-site/1"

[cameras]
cam1 = {x = 0.0, y = 0.0, yaw_deg = 0.0, method = "reference"}
cam2 = {x = 0.79, y = 0.2, yaw_deg = 29.99, method = "tracks", via = "cam1", residuals = {...}}
```

Each camera's entry is `T_site_floor`: its floor frame's origin (x, y, metres) and x axis
(yaw, degrees, counter-clockwise from the site's x) in the site frame. A floor pose p of
that camera is `T_site_floor * p` in the site frame.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from nerfoot.errors import InputError
from nerfoot.formats.tomlfile import load_toml_model, write_toml
from nerfoot.geometry import Pose2D
from nerfoot.geometry.rigid import RigidFit

FORMAT = "nerfoot-site/1"
SITE_FILE = "site.toml"
"""The site file's name beside a gateway config (where `site` in the config is unset)."""

Method = Literal["reference", "tracks", "markers", "manual"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Residuals(_Strict):
    """How well a registration's rigid fit agreed with what it was fitted to."""

    rms_m: float = Field(ge=0, description="root mean square residual of the inliers, m")
    max_m: float = Field(ge=0, description="largest residual of an inlier, m")
    inliers: int = Field(ge=0, description="correspondences the final fit used")
    correspondences: int = Field(
        ge=0,
        description="correspondences offered (tracks: pose pairs; markers: marker corners)",
    )
    spread_m: float = Field(
        ge=0,
        description="RMS distance of the inliers from their centroid, m: the rotation's "
        "lever arm (a fit to points a few centimetres apart fixes no heading)",
    )
    yaw_rms_deg: float | None = Field(
        default=None,
        ge=0,
        description="tracks: RMS of the robot's heading in one camera against the other's "
        "carried through the fit, degrees (a check: the fit uses positions only)",
    )

    @classmethod
    def of(cls, fit: RigidFit, yaw_rms_deg: float | None = None) -> Residuals:
        """The residuals of a rigid fit (every correspondence it was offered counted)."""
        return cls(
            rms_m=fit.rms_m,
            max_m=fit.max_m,
            inliers=fit.inlier_count,
            correspondences=len(fit.inliers),
            spread_m=fit.spread_m,
            yaw_rms_deg=yaw_rms_deg,
        )


class SiteCamera(_Strict):
    """One camera's floor frame in the site frame (`T_site_floor`) and how it was found."""

    x: float = Field(description="the floor frame's origin in the site frame, x, metres")
    y: float = Field(description="the floor frame's origin in the site frame, y, metres")
    yaw_deg: float = Field(
        ge=-360.0,
        le=360.0,
        description="the floor frame's x axis in the site frame, degrees counter-clockwise",
    )
    method: Method = Field(
        description="reference (the site origin), tracks (the robot seen by overlapping "
        "cameras), markers (floor markers of known site positions) or manual"
    )
    via: str | None = Field(
        default=None,
        description="tracks: the camera whose overlap gave this one (its chain to the "
        "reference runs through it)",
    )
    residuals: Residuals | None = Field(
        default=None, description="the fit's residuals (none for reference or manual)"
    )

    @classmethod
    def of(
        cls,
        T_site_floor: Pose2D,
        method: Method,
        via: str | None = None,
        residuals: Residuals | None = None,
    ) -> SiteCamera:
        """The entry of a camera whose floor frame lies at `T_site_floor`."""
        return cls(
            x=T_site_floor.x,
            y=T_site_floor.y,
            yaw_deg=math.degrees(T_site_floor.yaw),
            method=method,
            via=via,
            residuals=residuals,
        )

    @property
    def T_site_floor(self) -> Pose2D:
        """The camera's floor frame in the site frame, as a transform."""
        return Pose2D(self.x, self.y, math.radians(self.yaw_deg))


class Site(_Strict):
    """A site file: every registered camera's floor frame in the site frame."""

    format: Literal["nerfoot-site/1"] = Field(
        default="nerfoot-site/1", description=f"always {FORMAT!r}"
    )
    cameras: dict[str, SiteCamera] = Field(
        default_factory=dict, description="camera name (the gateway config's) -> its frame"
    )

    def camera(self, name: str, path: Path | None = None) -> SiteCamera:
        """The entry of camera `name`; InputError naming the file and field when absent."""
        if name not in self.cameras:
            known = ", ".join(sorted(self.cameras)) or "none"
            raise InputError(
                f"camera {name!r} is not registered (has: {known})",
                path=path,
                field=f"cameras.{name}",
            )
        return self.cameras[name]

    def to_site(self, camera: str, pose: Pose2D) -> Pose2D:
        """A floor pose of `camera` in the site frame."""
        return self.camera(camera).T_site_floor.compose(pose)

    def to_floor(self, camera: str, pose: Pose2D) -> Pose2D:
        """A site pose in `camera`'s floor frame."""
        return self.camera(camera).T_site_floor.inverse().compose(pose)

    def with_cameras(self, cameras: dict[str, SiteCamera]) -> Site:
        """This site with `cameras` added or replaced (the others kept)."""
        return Site(cameras={**self.cameras, **cameras})


def site_path(config: Path) -> Path:
    """Where a gateway config's site file lies by default: `site.toml` beside it."""
    return config.parent / SITE_FILE


def load_site(path: str | Path) -> Site:
    """A validated site file; InputError naming the file and the first field at fault."""
    return load_toml_model(path, FORMAT, Site)


def write_site(path: str | Path, site: Site) -> None:
    """Write `site` as a `nerfoot-site/1` file, atomically."""
    write_toml(Path(path), site.model_dump(exclude_none=True))
