"""``AgentType``: the kind of a moving agent, and the parser of its accepted forms."""

from __future__ import annotations

from enum import IntEnum
from typing import Any

from crowdes._model import number

__all__ = ["AgentType", "parse_agent_type"]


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


def parse_agent_type(v: Any) -> Any:
    """An :class:`AgentType`, its int value (numpy too) or its name ('pedestrian', ...)."""
    if isinstance(v, AgentType):
        return v
    if isinstance(v, str):
        try:
            return AgentType[v.strip().upper()]
        except KeyError:
            raise ValueError("agent type must be 0/'pedestrian', 1/'rider' or 2/'vehicle'") from None
    return number(v)
