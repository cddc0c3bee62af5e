"""The ordered registry of pipeline stages: name -> "module:Class", imported lazily.

Order is execution order (SPEC: masks, poses, nerf, footprint, dataset, segmenter, bundle).
A stage that is not implemented yet is simply absent; `--until` naming it is an InputError.
To add a stage, add one line here (see `trainer.pipeline` for the Stage contract).
"""

from __future__ import annotations

import importlib
from typing import Any

from nerfoot.errors import InputError
from trainer.pipeline.stage import Stage

SPEC_STAGES = ("masks", "poses", "nerf", "footprint", "dataset", "segmenter", "bundle")
"""Every stage name SPEC defines, in order; `--until` accepts only these."""

STAGES: dict[str, str] = {
    "masks": "trainer.masks.stage:MasksStage",
    "poses": "trainer.poses.stage:PosesStage",
    "nerf": "trainer.nerf.stage:NerfStage",
    "footprint": "trainer.footprint.stage:FootprintStage",
    "dataset": "trainer.dataset.stage:DatasetStage",
    "segmenter": "trainer.segmenter.stage:SegmenterStage",
    "bundle": "trainer.bundle.stage:BundleStage",
}


def load_stage(target: str) -> type[Stage[Any]]:
    """Import the Stage class named by a "module:Class" target."""
    module_name, _, class_name = target.partition(":")
    cls = getattr(importlib.import_module(module_name), class_name)
    if not (isinstance(cls, type) and issubclass(cls, Stage)):
        raise TypeError(f"{target} is not a Stage subclass")
    return cls


def stages_until(until: str, registry: dict[str, str] | None = None) -> list[str]:
    """The registered stage names to run, in order, up to and including `until`."""
    registry = STAGES if registry is None else registry
    if until not in SPEC_STAGES and until not in registry:
        raise InputError(
            f"unknown stage {until!r}; stages are: {', '.join(SPEC_STAGES)}", field="--until"
        )
    if until not in registry:
        raise InputError(
            f"stage {until!r} is not available in this build yet; "
            f"available: {', '.join(registry) or 'none'}",
            field="--until",
        )
    names = list(registry)
    return names[: names.index(until) + 1]
