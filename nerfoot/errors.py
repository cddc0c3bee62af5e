"""The error a user can fix: bad input. The CLI turns it into one line and exit status 2."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pydantic import ValidationError


class InputError(ValueError):
    """Bad user input (a file, a field, an option), with a message naming what is wrong.

    The message should read `path: field: what is wrong`, so it stands alone on one line.
    """

    def __init__(self, message: str, *, path: object = None, field: str | None = None) -> None:
        parts = [str(p) for p in (path, field) if p not in (None, "")]
        parts.append(message)
        super().__init__(": ".join(parts))
        self.path = path
        self.field = field

    @classmethod
    def from_validation(
        cls, exc: ValidationError, *, path: object = None, prefix: str | None = None
    ) -> InputError:
        """The first error of a pydantic validation, its location (under `prefix`) the field."""
        err = exc.errors()[0]
        field = ".".join([*([prefix] if prefix else []), *(str(p) for p in err["loc"])])
        return cls(err["msg"], path=path, field=field or None)
