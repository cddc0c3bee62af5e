"""The Stage contract: declared inputs, parameters and outputs, and `run(ctx)`."""

from __future__ import annotations

import logging
import os
import sys
from abc import ABC, abstractmethod
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Generic, TypeVar

from pydantic import ValidationError
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.progress import Progress as RichProgress

from nerfoot import atomic
from nerfoot.errors import InputError
from trainer.pipeline.settings import Settings

if TYPE_CHECKING:
    from nerfoot.formats.capture import Capture

T = TypeVar("T")
S = TypeVar("S", bound=Settings)

Metrics = dict[str, float | int | str]
"""Quality figures a stage reports (they appear in `nerfoot train --json`)."""

PROFILES = ("quick", "full")
"""Profile names: `quick` for a fast usable result, `full` for the best one."""


class Stage(ABC, Generic[S]):
    """One step of the pipeline, its settings an instance of `S` (a `Settings` model).

    Subclasses declare, as class attributes:
    - `name`: the stage's name (as in the registry and `--until`);
    - `needs`: upstream stages whose outputs it reads (their output hashes key this stage);
    - `capture_inputs`: which parts of the capture it reads (`trainer.pipeline.hashing.
      CAPTURE_INPUTS`: "camera", "fps", "scale", "facing_camera_frame", "video", "boxes");
    - `outputs`: files or folders it writes, relative to the work folder;
    - `version`: bump it when a code change alters the results (it is hashed);
    - `settings_model`: its settings model, `S`, whose defaults are what the code uses;
    - `profiles`: an instance of `S` for each profile (hashed; `ctx.settings` is the chosen
      one, with the run's overrides on top).

    `settings_model` and `profiles` are typed by `S`, which a ClassVar cannot be: they are
    class attributes all the same.
    """

    name: ClassVar[str]
    needs: ClassVar[tuple[str, ...]] = ()
    capture_inputs: ClassVar[tuple[str, ...]] = ()
    outputs: ClassVar[tuple[str, ...]] = ()
    version: ClassVar[int] = 1
    settings_model: type[S]
    profiles: Mapping[str, S]

    def settings(self, profile: str, override: Mapping[str, Any] | None = None) -> S:
        """The settings of `profile` for this stage (what `ctx.settings` holds), with the keys
        of `override` on top (nested groups merged key by key); an unknown key or a wrong
        value is an InputError naming the stage and the field."""
        chosen = self.profiles[profile]
        if not override:
            return chosen
        try:
            return self.settings_model.model_validate(merged(chosen.model_dump(), override))
        except ValidationError as exc:
            raise InputError.from_validation(exc, path="settings", prefix=self.name) from None

    @abstractmethod
    def run(self, ctx: StageContext[S]) -> Metrics:
        """Do the work, write every output atomically, and return quality figures."""


def merged(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """`base` with the keys of `over` on top; where both hold a mapping, merged alike."""
    out = dict(base)
    for key, value in over.items():
        below = out.get(key)
        if isinstance(value, Mapping) and isinstance(below, Mapping):
            out[key] = merged(below, value)
        else:
            out[key] = value
    return out


class Progress:
    """Progress bars for long loops, on stderr (rich); plain logs when stderr is no terminal."""

    def __init__(self, stage: str, enabled: bool) -> None:
        self._stage = stage
        self._enabled = enabled

    def track(
        self, items: Iterable[T], total: int | None = None, description: str = ""
    ) -> Iterator[T]:
        """Yield `items`, advancing a progress bar labelled `stage: description`."""
        label = f"{self._stage}: {description}" if description else self._stage
        if not self._enabled:
            yield from items
            return
        columns = (
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
        )
        with RichProgress(*columns, console=Console(stderr=True), transient=True) as bar:
            task = bar.add_task(label, total=total)
            for item in items:
                yield item
                bar.advance(task)


@dataclass
class StageContext(Generic[S]):
    """What a running stage gets: the capture, the work folder, its settings, log, progress."""

    capture: Capture
    work: Path
    profile: str
    settings: S
    log: logging.Logger
    progress: Progress
    scratch: Path
    """A folder kept across interrupted runs with the same inputs, removed after success."""
    notes: list[str] = field(default_factory=list)

    def path(self, relative: str) -> Path:
        """A path inside the work folder."""
        return self.work / relative

    def write_json(self, relative: str, obj: Any) -> Path:
        """Write a JSON output atomically; returns its path."""
        target = self.path(relative)
        atomic.write_json(target, obj)
        return target

    def write_text(self, relative: str, text: str) -> Path:
        """Write a text output atomically; returns its path."""
        target = self.path(relative)
        atomic.write_text(target, text)
        return target

    @contextmanager
    def output_dir(self, relative: str) -> Iterator[Path]:
        """A temporary folder that replaces `relative` as a whole when the block succeeds."""
        with atomic.atomic_path(self.path(relative)) as tmp:
            tmp.mkdir(parents=True)
            yield tmp

    def note(self, message: str) -> None:
        """Log `message` and keep it for the run summary (which path ran, and why)."""
        self.log.info("%s", message)
        self.notes.append(message)


def progress_enabled() -> bool:
    """Whether to draw progress bars: stderr is a terminal and NERFOOT_NO_PROGRESS is unset."""
    return sys.stderr.isatty() and not os.environ.get("NERFOOT_NO_PROGRESS")
