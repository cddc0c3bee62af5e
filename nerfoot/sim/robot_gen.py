"""Robots nobody designed the rules for: a URDF drawn from a seed (`nerfoot sim robot`).

Every mask, pose and footprint rule was first chosen on the Husky. A generated robot is a
hypothesis test of those rules: boxes and cylinders, 3 to 6 wheels and casters, wheels
wider than the body or tucked under it, overhangs, masts, bumpers and brackets, 0.25 to
1.2 m long and 0.1 to 1.5 m tall, coloured from black to white (the floor's own colour
included) and sometimes textured. Collision shapes equal the visual ones, so the
simulator's judge is the robot a camera sees. The same seed gives the same bytes.
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np

from nerfoot.atomic import write_bytes, write_text
from nerfoot.errors import InputError
from nerfoot.sim.config import load_world_config
from nerfoot.sim.textures import make_texture

LENGTH_M = (0.25, 1.2)
"""The robot's extent along x, outside to outside (issue 26's range)."""
HEIGHT_M = (0.1, 1.5)
"""Its height, floor to top."""
TEXTURES = ("plain", "fabric", "concrete", "carpet", "tiles")
"""The procedural patterns a textured body may carry (nerfoot.sim.textures)."""
TEXTURE_PX = 256
"""Texture side: enough for structure from motion at CCTV range, small beside the URDF."""
FLOOR_COLOUR_CHANCE = 0.15
"""How often a body is painted the floor's own colour: the hardest case for a segmenter."""

Shape = Literal["box", "cylinder", "sphere"]
Colour = tuple[float, float, float]


@dataclass(frozen=True)
class Part:
    """One primitive of a link: its shape, size (box: x, y, z; cylinder: radius, length
    along z unless turned; sphere: radius), origin and material."""

    shape: Shape
    size: tuple[float, ...]
    xyz: tuple[float, float, float]
    material: str
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Wheel:
    """A driven wheel (a continuous joint about y, named so the simulator turns it)."""

    name: str
    radius: float
    width: float
    x: float
    y: float


@dataclass(frozen=True)
class RobotDesign:
    """What `generate_robot` drew: the parts, wheels and materials of one robot."""

    seed: int
    body: Literal["box", "cylinder"]
    layout: str
    """wheel arrangement: `2+1`, `2+2` (driven wheels + casters), `4` or `6`"""
    wheels_outboard: bool
    """whether the wheels stand outside the body (wider than it) or under it"""
    parts: tuple[Part, ...]
    wheels: tuple[Wheel, ...]
    materials: dict[str, tuple[Colour, str | None]]
    """name -> (RGB 0..1, texture pattern or None)"""
    extras: tuple[str, ...]
    """which of overhang, bumper, mast, bracket it has"""

    def extent(self) -> tuple[float, float, float, float, float]:
        """(x min, x max, y min, y max, top), metres, from the parts' and wheels' boxes."""
        lo = np.array([np.inf, np.inf])
        hi = -lo
        top = 0.0
        for part in self.parts:
            half, height = _half_extent(part)
            lo = np.minimum(lo, np.array(part.xyz[:2]) - half)
            hi = np.maximum(hi, np.array(part.xyz[:2]) + half)
            top = max(top, part.xyz[2] + height)
        for w in self.wheels:
            lo = np.minimum(lo, [w.x - w.radius, w.y - w.width / 2])
            hi = np.maximum(hi, [w.x + w.radius, w.y + w.width / 2])
            top = max(top, 2 * w.radius)
        return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]), top

    def casters(self) -> int:
        """How many casters the layout has (`2+N`: N)."""
        return int(self.layout.partition("+")[2] or 0)

    def summary(self) -> dict[str, Any]:
        """A JSON-ready description (the `sim robot --json` object)."""
        x0, x1, y0, y1, top = self.extent()
        return {
            "seed": self.seed,
            "body": self.body,
            "length_m": round(x1 - x0, 4),
            "width_m": round(y1 - y0, 4),
            "height_m": round(top, 4),
            "layout": self.layout,
            "wheels_and_casters": len(self.wheels) + self.casters(),
            "wheels_outboard": self.wheels_outboard,
            "extras": list(self.extras),
            "materials": {
                name: {"rgb": [round(c, 3) for c in rgb], "texture": tex}
                for name, (rgb, tex) in self.materials.items()
            },
        }


def _half_extent(part: Part) -> tuple[np.ndarray[Any, Any], float]:
    """Half its footprint box (x, y) and its height above its origin (turns about x only)."""
    if part.shape == "box":
        return np.array(part.size[:2]) / 2, part.size[2] / 2
    if part.shape == "sphere":
        r = part.size[0]
        return np.array([r, r]), r
    r, length = part.size
    if part.rpy[0]:  # a cylinder lying along y
        return np.array([r, length / 2]), r
    return np.array([r, r]), length / 2


def _colour(rng: np.random.Generator, floor: Colour) -> Colour:
    """Black to white, saturated or grey, or now and then the floor's own colour."""
    if rng.random() < FLOOR_COLOUR_CHANCE:
        return floor
    if rng.random() < 0.4:
        g = float(rng.uniform(0.03, 0.97))
        return (g, g, g)
    h, sat, val = rng.uniform(0, 1), rng.uniform(0.3, 1.0), rng.uniform(0.15, 0.98)
    return colorsys.hsv_to_rgb(float(h), float(sat), float(val))


@dataclass(frozen=True)
class _Body:
    """The main body's box (or cylinder) that the wheels and extras are placed around."""

    length: float
    width: float
    cx: float
    """its centre along x (the extras shift it so that the whole robot fits the length)"""
    bottom: float
    top: float
    height: float
    """the robot's full height (the top of a mast where it has one)"""
    front: float
    """the overhang's reach past the nose"""
    bumper: float
    """the bumper's depth behind the tail"""


def _wheels(
    rng: np.random.Generator, layout: str, body: _Body, outboard: bool, r: float
) -> tuple[tuple[Wheel, ...], tuple[Part, ...]]:
    """The driven wheels and the casters (spheres on the base) of a layout."""
    body_l, body_w = body.length, body.width
    width = float(rng.uniform(0.25, 0.6) * r)
    if outboard:
        y = body_w / 2 + width / 2 + float(rng.uniform(0.005, 0.03))
    else:
        y = max(width, body_w / 2 - width / 2 - float(rng.uniform(0.0, 0.15) * body_w))
    reach = max(body_l / 2 - r, 0.0)
    if "+" in layout:
        xs = [0.0]  # the drive axle is the spin axis
    else:
        xs = [body.cx + x for x in {"4": [-reach, reach], "6": [-reach, 0.0, reach]}[layout]]
    wheels = tuple(
        Wheel(f"wheel_{side}_{k}", r, width, x, s * y)
        for k, x in enumerate(xs)
        for side, s in (("l", 1.0), ("r", -1.0))
    )
    casters: list[Part] = []
    if "+" in layout:
        rc = float(rng.uniform(0.015, 0.045))
        n = int(layout.split("+")[1])
        reach_c = body_l / 2 - rc - 0.01
        for x in [reach_c, -reach_c][:n]:
            casters.append(Part("sphere", (rc,), (body.cx + x, 0.0, rc), "wheels"))
    return wheels, tuple(casters)


def design_robot(seed: int, floor: Colour | None = None) -> RobotDesign:
    """Draw a robot from `seed` (see the module docstring for the ranges). Its origin, the
    spin axis, is on the drive axle of a robot with casters (which need not be under the
    body's middle) and under the wheelbase's centre of a skid-steered one."""
    rng = np.random.default_rng(seed)
    floor = floor or _floor_colour()
    length = float(rng.uniform(*LENGTH_M))
    height = float(math.exp(rng.uniform(math.log(HEIGHT_M[0]), math.log(HEIGHT_M[1]))))
    shape: Literal["box", "cylinder"] = "cylinder" if rng.random() < 0.3 else "box"
    extras = tuple(e for e, chance in _EXTRA_CHANCES if rng.random() < chance)
    if height < MAST_MIN_HEIGHT_M:
        extras = tuple(e for e in extras if e != "mast")
    front = float(rng.uniform(0.04, 0.15) * length) if "overhang" in extras else 0.0
    bumper = float(rng.uniform(0.02, 0.05)) if "bumper" in extras else 0.0
    body_l = length - front - bumper
    body_w = body_l if shape == "cylinder" else max(float(rng.uniform(0.5, 1.0) * body_l), 0.18)
    r = float(min(rng.uniform(0.03, 0.15), 0.3 * height, 0.25 * body_l))
    layout = str(rng.choice(["2+1", "2+2", "4", "6"]))
    if layout == "6" and body_l < 6 * r:
        layout = "4"
    top = height * (float(rng.uniform(0.35, 0.6)) if "mast" in extras else 1.0)
    cx = (bumper - front) / 2.0  # so that the extras fit the length
    if "+" in layout:
        cx += float(rng.uniform(-0.2, 0.2) * body_l)
    body = _Body(
        body_l,
        body_w,
        cx,
        float(min(rng.uniform(0.6, 1.4) * r, 0.5 * top)),
        top,
        height,
        front,
        bumper,
    )
    outboard = shape == "box" and rng.random() < 0.5
    wheels, casters = _wheels(rng, layout, body, outboard, r)
    h = body.top - body.bottom
    size = (body_l, body_w, h) if shape == "box" else (body_l / 2, h)
    parts = [Part(shape, size, (cx, 0.0, body.bottom + h / 2), "body"), *casters]
    parts.extend(_extras(rng, extras, body))
    materials: dict[str, tuple[Colour, str | None]] = {
        "body": (_colour(rng, floor), str(rng.choice(TEXTURES)) if rng.random() < 0.5 else None),
        "accent": (_colour(rng, floor), None),
        "wheels": (_colour(rng, (0.1, 0.1, 0.1)), None),
    }
    return RobotDesign(seed, shape, layout, outboard, tuple(parts), wheels, materials, extras)


MAST_MIN_HEIGHT_M = 0.35
"""Robots lower than this carry no mast: a mast on a 20 cm robot is a rod, not a robot."""
_EXTRA_CHANCES = (("overhang", 0.4), ("bumper", 0.4), ("mast", 0.35), ("bracket", 0.3))
"""Each extra's chance: about half the robots have one or two, a few have none."""


def _extras(rng: np.random.Generator, extras: tuple[str, ...], body: _Body) -> list[Part]:
    """The overhang (a tray or sensor bracket out the front), bumper (low, at the back,
    sometimes wider than the body), mast with a head, and side bracket."""
    out: list[Part] = []
    body_l, body_w, cx = body.length, body.width, body.cx
    bottom, body_top, height, front, bumper = (
        body.bottom,
        body.top,
        body.height,
        body.front,
        body.bumper,
    )
    nose = cx + body_l / 2
    if "overhang" in extras:
        thick = float(min(rng.uniform(0.02, 0.08), body_top - bottom))
        z = float(rng.uniform(bottom + thick / 2, body_top - thick / 2))
        w = float(rng.uniform(0.3, 1.0) * body_w)
        out.append(
            Part("box", (front + 0.02, w, thick), (nose + front / 2 - 0.01, 0.0, z), "accent")
        )
    if "bumper" in extras:
        w = float(rng.uniform(0.8, 1.1) * body_w)
        z = float(rng.uniform(0.02, 0.06) + bottom / 3)
        tail = cx - body_l / 2
        out.append(
            Part("box", (bumper + 0.01, w, 0.05), (tail - bumper / 2 + 0.005, 0.0, z), "accent")
        )
    if "mast" in extras:
        radius = float(rng.uniform(0.015, 0.045))
        head = float(rng.uniform(0.05, 0.12))
        mx = cx + float(rng.uniform(-0.3, 0.3) * body_l)
        mast_len = height - head - body_top
        out.append(
            Part("cylinder", (radius, mast_len), (mx, 0.0, body_top + mast_len / 2), "accent")
        )
        side = float(rng.uniform(0.08, 0.2))
        out.append(Part("box", (side, side * 1.3, head), (mx, 0.0, height - head / 2), "body"))
    if "bracket" in extras:
        out_y = float(rng.uniform(0.03, 0.1))
        z = float(rng.uniform(bottom, body_top - 0.02))
        out.append(Part("box", (0.06, out_y, 0.04), (cx, body_w / 2 + out_y / 2, z), "accent"))
    return out


def _floor_colour() -> Colour:
    """The shipped room's floor colour (a body painted like it is the segmenter's worst)."""
    c = load_world_config(None).room.floor.color
    return (float(c[0]), float(c[1]), float(c[2]))


def _geometry(part: Part) -> str:
    if part.shape == "box":
        return '<box size="{:.4f} {:.4f} {:.4f}"/>'.format(*part.size)
    if part.shape == "sphere":
        return f'<sphere radius="{part.size[0]:.4f}"/>'
    return f'<cylinder radius="{part.size[0]:.4f}" length="{part.size[1]:.4f}"/>'


def _visual_and_collision(part: Part) -> str:
    origin = '<origin xyz="{:.4f} {:.4f} {:.4f}" rpy="{:.4f} {:.4f} {:.4f}"/>'.format(
        *part.xyz, *part.rpy
    )
    geometry = _geometry(part)
    return (
        f'    <visual>{origin}<geometry>{geometry}</geometry><material name="{part.material}"/>'
        f"</visual>\n    <collision>{origin}<geometry>{geometry}</geometry></collision>\n"
    )


def urdf_text(design: RobotDesign, textures: dict[str, str]) -> str:
    """The URDF of a design; `textures` maps a material to its texture file's name."""
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- Generated by nerfoot sim robot from seed {design.seed}. -->",
        f'<robot name="generated-{design.seed}">',
    ]
    for name, (rgb, _) in design.materials.items():
        tex = f'<texture filename="{textures[name]}"/>' if name in textures else ""
        # pybullet multiplies a texture by its material's colour: a texture carries the
        # colour itself (it was tinted when made), so its material is white.
        r, g, b = (1.0, 1.0, 1.0) if tex else rgb
        lines.append(
            f'  <material name="{name}"><color rgba="{r:.3f} {g:.3f} {b:.3f} 1"/>{tex}</material>'
        )
    lines.append('  <link name="base">')
    lines.append("".join(_visual_and_collision(p) for p in design.parts).rstrip("\n"))
    lines.append("  </link>")
    for w in design.wheels:
        shape = Part("cylinder", (w.radius, w.width), (0.0, 0.0, 0.0), "wheels", (1.5708, 0, 0))
        lines.append(f'  <link name="{w.name}">')
        lines.append(_visual_and_collision(shape).rstrip("\n"))
        lines.append("  </link>")
        lines.append(
            f'  <joint name="{w.name}" type="continuous"><parent link="base"/>'
            f'<child link="{w.name}"/><origin xyz="{w.x:.4f} {w.y:.4f} {w.radius:.4f}"/>'
            '<axis xyz="0 1 0"/></joint>'
        )
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def write_robot(design: RobotDesign, out: str | Path) -> Path:
    """Write the design's URDF to `out` (a `.urdf` path), its textures beside it as
    `<stem>-<material>.png`; atomic (textures first, the URDF renamed into place last)."""
    out = Path(out)
    if out.suffix.lower() != ".urdf":
        raise InputError("must end in .urdf", path=out, field="--out")
    out.parent.mkdir(parents=True, exist_ok=True)
    textures: dict[str, str] = {}
    for k, (name, (rgb, pattern)) in enumerate(design.materials.items()):
        if pattern is None:
            continue
        file = f"{out.stem}-{name}.png"
        rgb_img = make_texture(pattern, rgb, design.seed * 16 + k, size=TEXTURE_PX)
        ok, png = cv2.imencode(".png", rgb_img[:, :, ::-1])
        assert ok, "OpenCV always encodes a uint8 image as PNG"
        write_bytes(out.parent / file, png.tobytes())
        textures[name] = file
    write_text(out, urdf_text(design, textures))
    return out


def generate_robot(seed: int, out: str | Path) -> dict[str, Any]:
    """Draw the robot of `seed`, write its URDF to `out`; its summary (`sim robot --json`)."""
    if seed < 0:
        raise InputError("must be >= 0", field="--seed")
    design = design_robot(seed)
    path = write_robot(design, out)
    return {"urdf": str(path), **design.summary()}
