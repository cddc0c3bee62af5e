"""The settings of finding a spin capture's boxes (`find_boxes`, `nerfoot boxes`).

Every size is relative to the robot's size in the image (its spin zone's longer side,
then its boxes' median longer side) and every colour threshold to the clip's own noise
level, so one set of values serves any resolution and camera distance.
"""

from __future__ import annotations

from pydantic import Field

from trainer.capture.motion import Method
from trainer.pipeline.settings import Settings


class BoxesOptions(Settings):
    """How boxes are found and which frames are flagged."""

    method: Method = Field(
        default="mog2", description="OpenCV background subtractor that finds what moves."
    )
    zone_share: float = Field(
        default=0.15,
        gt=0,
        lt=1,
        description="Share of the frames a pixel must move in to mark the spin zone: a "
        "walker crossing covers a pixel for a few frames, the spinning robot for many.",
    )
    near_frac: float = Field(
        default=0.6,
        gt=0,
        description="The robot's pixels lie within this share of its size around the "
        "spin zone (the zone's rarely moving rim is not in it).",
    )
    first_margin_frac: float = Field(
        default=0.15,
        ge=0,
        description="Share of the robot's size the subtractor's rough boxes grow by before "
        "the floor is estimated outside them (they miss the robot's inner parts).",
    )
    margin_frac: float = Field(
        default=0.05,
        ge=0,
        description="Share of the robot's size its silhouette (convex hull) grows by to "
        "keep its blurred rim out of the floor estimate of the later passes.",
    )
    passes: int = Field(
        default=3, ge=1, description="Floor estimates refined from the previous pass's robot."
    )
    threshold: float = Field(
        default=4.0,
        gt=0,
        description="Colour difference from the floor, in the clip's noise levels, that "
        "makes a pixel the robot's.",
    )
    rarely_seen: float = Field(
        default=1 / 3,
        gt=0,
        lt=1,
        description="Share of the frames under which a pixel's floor counts as rarely seen: "
        "its median is replaced by the floor inpainted around it.",
    )
    floor_chroma_tol: float = Field(
        default=0.04,
        gt=0,
        description="Where the floor is rarely seen, a pixel within this chromaticity of "
        "the inpainted floor (and `floor_ratio` of its brightness) is floor.",
    )
    floor_ratio: float = Field(
        default=0.45,
        gt=0,
        lt=1,
        description="Brightness ratio range [r, 1/r] to the inpainted floor within which a "
        "floor-coloured pixel is floor in some light (shadowed or lit).",
    )
    spread: float = Field(
        default=0.5,
        ge=0,
        description="A box edge further outside its deciles over the clip than this share "
        "of the range between them (plus `margin_frac` of the robot's size) is beyond what "
        "the spin explains.",
    )
    zone_margin_frac: float = Field(
        default=0.25,
        ge=0,
        description="Share of the robot's size its spin zone grows by; motion outside "
        "it is something else moving.",
    )
    min_blob_frac: float = Field(
        default=0.002,
        gt=0,
        description="Motion outside the spin zone flags a frame when its largest blob has "
        "this share of the robot's median area: any blob that survives the motion mask's "
        "opening (none did on 134 walker-free frames of two simulated 640x480 captures; "
        "walkers entering at the image edge left blobs of 50-170 px, 0.4-1.3 %).",
    )
    track_agreement: float = Field(
        default=0.3,
        gt=0,
        le=1,
        description="Least IoU of the tracker's box and the blob's box: MIL keeps its "
        "first box's size while the robot's box changes with its heading, and drifts (its "
        "IoU with the truth fell to 0.45 over a 60-frame 320x240 Husky spin), so it only "
        "says which blob is the robot.",
    )
