"""User-facing records: agent types and per-agent parameters.

These are small frozen pydantic models: validated once at the public boundary,
hashable, and safe to share between threads.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, field_validator

__all__ = ["AgentParams", "AgentType", "Point2"]


class AgentType(IntEnum):
    """Kind of moving agent (the integer is the ``agent_type`` CSV column).

    >>> AgentType(1).name
    'RIDER'
    """

    PEDESTRIAN = 0
    """A person on foot."""
    RIDER = 1
    """Bicycle, skateboard or similar."""
    VEHICLE = 2
    """Cart, car or bus."""


def _finite(v: float) -> float:
    if not math.isfinite(v):
        raise ValueError(f"must be finite, got {v!r}")
    return v


Point2 = Annotated[tuple[float, float], Field(description="(x, y) in world metres")]


class AgentParams(BaseModel):
    """The parameters that define one agent's trip.

    Example:
        >>> p = AgentParams(agent_type=AgentType.PEDESTRIAN, pace=1.3, start_time=2.0,
        ...                 start=(0.0, 1.0), end=(10.0, 1.0))
        >>> p.pace
        1.3
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    agent_type: AgentType = Field(
        default=AgentType.PEDESTRIAN, description="Agent kind (0 pedestrian, 1 rider, 2 vehicle)."
    )
    pace: float = Field(gt=0.0, description="Preferred walking/riding speed in metres per second.")
    start_time: float = Field(
        ge=0.0, description="Appearance time in seconds from frame 0 of the scenario."
    )
    start: Point2 = Field(description="Origin (x, y) in world metres.")
    end: Point2 = Field(description="Destination (x, y) in world metres.")
    agent_id: int | None = Field(
        default=None, description="Optional id of the agent in the scenario (unitless)."
    )

    @field_validator("pace", "start_time")
    @classmethod
    def _check_finite(cls, v: float) -> float:
        return _finite(v)

    @field_validator("start", "end")
    @classmethod
    def _check_point(cls, v: tuple[float, float]) -> tuple[float, float]:
        return (_finite(float(v[0])), _finite(float(v[1])))
