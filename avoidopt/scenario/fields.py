"""The schema's common ground: its base model, bounded number types and limits (SI)."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

MAX_LENGTH_M = 1e7
"""Largest coordinate or size (m) accepted anywhere: 10,000 km, beyond any scene."""
MAX_SPEED_MPS = 500.0
"""Largest airspeed or PV speed (m/s) accepted."""
MAX_ALTITUDE_M = 20000.0
"""Largest altitude (m) accepted for the aircraft."""

Coord = Annotated[float, Field(ge=-MAX_LENGTH_M, le=MAX_LENGTH_M)]
Vec3 = Annotated[list[Coord], Field(min_length=3, max_length=3)]
Vec2 = Annotated[list[Coord], Field(min_length=2, max_length=2)]
PositiveVec3 = Annotated[list[Annotated[float, Field(gt=0.0, le=MAX_LENGTH_M)]],
                         Field(min_length=3, max_length=3)]
Length = Annotated[float, Field(gt=0.0, le=MAX_LENGTH_M)]


INIT_NAMES = ("reference", "separating", "zero", "turn:1", "turn:-1", "escape", "detour")
"""The initial guesses a scenario's ``init`` names by a word (:mod:`avoidopt.guess`)."""


class Frozen(BaseModel):
    """Base of every schema model: frozen, no unknown keys, no NaN or infinity."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, allow_inf_nan=False, use_attribute_docstrings=True
    )

