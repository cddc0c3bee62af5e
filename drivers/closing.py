"""`Closing`: the context-manager half of every drivers resource, written once."""

from __future__ import annotations

from abc import ABC, abstractmethod
from types import TracebackType
from typing import Self


class Closing(ABC):
    """A resource with an idempotent `close`; `with` closes it on the way out."""

    @abstractmethod
    def close(self) -> None:
        """Release everything; safe to call more than once."""

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
