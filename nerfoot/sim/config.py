"""The world file (TOML): a room, its furniture, lights and CCTV cameras, validated by pydantic.

Every length is in metres in the *world frame*: z = 0 is the floor, x and y span the room
as the file's `room.corners_m` say. Each camera names a `spin_spot`, the place where the
robot spins during that camera's calibration capture; the spot defines the camera's floor
frame (SPEC): origin on the floor at the spot, x along the spot's `yaw_deg`.
"""

from __future__ import annotations

import logging
import tomllib
from importlib import resources
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from shapely.geometry import Polygon

from nerfoot.errors import InputError

log = logging.getLogger(__name__)

DEFAULT_WORLD = "default.toml"

TextureName = Literal["wood", "tiles", "concrete", "carpet", "plaster", "fabric", "plain"]
Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Surface(_Strict):
    """How a surface looks: a procedural texture tinted by a colour, repeating every `tile_m`."""

    texture: TextureName = Field(default="plain", description="procedural texture name")
    color: Vec3 = Field(default=(0.8, 0.8, 0.8), description="RGB tint, 0..1")
    tile_m: float = Field(
        default=2.0, gt=0, description="the texture repeats every this many metres"
    )


class Room(_Strict):
    """The room: a simple floor polygon with walls on every edge."""

    corners_m: list[Vec2] = Field(min_length=3, description="floor polygon, world frame, metres")
    wall_height_m: float = Field(default=2.8, gt=0)
    floor: Surface = Surface(texture="wood", color=(0.75, 0.6, 0.45), tile_m=2.0)
    walls: Surface = Surface(texture="plaster", color=(0.85, 0.84, 0.8), tile_m=1.5)

    @model_validator(mode="after")
    def _simple(self) -> Room:
        if not Polygon(self.corners_m).is_valid:
            raise ValueError("corners_m must form a simple polygon")
        return self


class Furniture(_Strict):
    """A piece of furniture: a cabinet/box, a table (top and legs) or a shelf (open boxes)."""

    kind: Literal["box", "table", "shelf"] = "box"
    position_m: Vec2 = Field(description="centre of its floor rectangle, world frame")
    yaw_deg: float = 0.0
    size_m: Vec3 = Field(description="length (along its x), depth, height")
    color: Vec3 = (0.55, 0.4, 0.3)
    texture: TextureName = "wood"


class Lighting(_Strict):
    """The room's light: direction towards the light, shading mix and how much it flickers."""

    direction: Vec3 = (0.4, 0.3, 1.0)
    color: Vec3 = (1.0, 0.98, 0.95)
    ambient: float = Field(default=0.6, ge=0, le=2)
    diffuse: float = Field(default=0.5, ge=0, le=2)
    specular: float = Field(default=0.05, ge=0, le=2)
    shadows: float = Field(
        default=0.45, ge=0, le=1, description="darkening of the soft shadow robots cast (0: none)"
    )
    flicker: float = Field(
        default=0.04, ge=0, le=0.5, description="relative brightness change per frame"
    )


class SpinSpot(_Strict):
    """Where the robot spins for a camera's calibration capture; origin of its floor frame."""

    x: float
    y: float
    yaw_deg: float = 0.0


class CameraSpec(_Strict):
    """A CCTV camera: where it is, what it looks at, its image and lens."""

    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$")
    position_m: Vec3
    target_m: Vec3
    width: int = Field(default=640, gt=0, le=4096)
    height: int = Field(default=480, gt=0, le=4096)
    hfov_deg: float = Field(default=70.0, gt=5, lt=170)
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    spin_spot: SpinSpot
    fps: float = Field(default=10.0, gt=0)


class WorldConfig(_Strict):
    """A whole world file."""

    name: str = "world"
    room: Room
    furniture: list[Furniture] = []
    lighting: Lighting = Lighting()
    cameras: list[CameraSpec] = Field(min_length=1)

    @model_validator(mode="after")
    def _unique_cameras(self) -> WorldConfig:
        names = [c.name for c in self.cameras]
        if len(set(names)) != len(names):
            raise ValueError(f"camera names must be unique: {names}")
        return self

    def camera(self, name: str) -> CameraSpec:
        """The camera called `name` (InputError naming the choices otherwise)."""
        for cam in self.cameras:
            if cam.name == name:
                return cam
        raise InputError(
            f"no camera {name!r}; the world has {[c.name for c in self.cameras]}", field="--camera"
        )


def default_world_path() -> Path:
    """The world file shipped with the package."""
    return Path(str(resources.files("nerfoot.sim") / "worlds" / DEFAULT_WORLD))


def load_world_config(path: str | Path | None = None) -> WorldConfig:
    """Read and validate a world file (the shipped default when `path` is None)."""
    path = Path(path) if path is not None else default_world_path()
    if not path.is_file():
        raise InputError("world file is missing", path=path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML ({exc})", path=path) from None
    try:
        return WorldConfig.model_validate(data)
    except ValidationError as exc:
        raise InputError.from_validation(exc, path=path) from None
