"""The textures a URDF's materials name, put on the body pybullet loaded from it.

pybullet's URDF importer reads a material's colour but not its `<texture filename=...>`
on primitive shapes, so a box robot painted in its URDF renders plain, and structure from
motion finds nothing on it. The importer keeps each link's visuals in the file's order, so
they are matched to the file's `<visual>` elements by position. Only the one attribute is
read, with the standard library's XML parser; a URDF library would add a dependency for it.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from nerfoot.errors import InputError
from nerfoot.sim.bullet import p


def visual_textures(urdf: Path) -> dict[str, list[Path | None]]:
    """Per link name, the texture file of each of its visuals (None: no texture), resolved
    against the URDF's folder. Raises InputError for a texture file that is not there."""
    root = ET.parse(urdf).getroot()
    named = {m.get("name"): m.find("texture") for m in root.findall("material")}
    out: dict[str, list[Path | None]] = {}
    for link in root.findall("link"):
        files: list[Path | None] = []
        for visual in link.findall("visual"):
            material = visual.find("material")
            texture = None
            if material is not None:
                texture = material.find("texture")
                if texture is None:
                    texture = named.get(material.get("name"))
            filename = texture.get("filename") if texture is not None else None
            path = (urdf.parent / filename).resolve() if filename else None
            if path is not None and not path.is_file():
                raise InputError(
                    f"texture {filename!r} is missing",
                    path=urdf,
                    field=f"link {link.get('name')!r}: material",
                )
            files.append(path)
        out[str(link.get("name"))] = files
    return out


def paint_textures(client: int, body: int, urdf: Path) -> int:
    """Give `body`'s visuals the textures `urdf` names for them; how many were painted."""
    textures = visual_textures(urdf)
    if not any(any(files) for files in textures.values()):
        return 0
    links = {p.getBodyInfo(body, physicsClientId=client)[0].decode(): -1}
    for j in range(p.getNumJoints(body, physicsClientId=client)):
        links[p.getJointInfo(body, j, physicsClientId=client)[12].decode()] = j
    loaded: dict[Path, int] = {}
    painted = 0
    for name, files in textures.items():
        for shape, path in enumerate(files):
            if path is None:
                continue
            if path not in loaded:
                loaded[path] = int(p.loadTexture(str(path), physicsClientId=client))
            p.changeVisualShape(
                body,
                links[name],
                shapeIndex=shape,
                textureUniqueId=loaded[path],
                physicsClientId=client,
            )
            painted += 1
    return painted
