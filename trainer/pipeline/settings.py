"""The base of every stage's settings: a frozen pydantic model that refuses unknown keys."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class Settings(BaseModel):
    """Settings of one stage (or of a group of them): typed, immutable, no unknown keys."""

    model_config = ConfigDict(extra="forbid", frozen=True)
