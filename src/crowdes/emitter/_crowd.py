"""The crowd in the scene now, as the emitter sees it (one record instead of loose arrays)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from crowdes._types import FloatArray
from crowdes.errors import ValidationError
from crowdes.navmesh import NavMesh

__all__ = ["CurrentCrowd"]


def _frozen(a: FloatArray) -> FloatArray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False, init=False)
class CurrentCrowd:
    """The agents in the scene at the start of a window.

    Validated on construction (arrays are copied to read-only float64).

    Attributes:
        positions: (N, 2) world positions in metres.
        goals: (N, 2) goals in world metres, or None (unknown).
        paces: (N,) paces in m/s (> 0), or None; given together with ``goals``.

    Raises:
        ValidationError: positions not a finite (N, 2) array; only one of goals and
            paces; shapes that do not match ``positions``; non-finite goals or paces
            not finite and > 0.

    >>> CurrentCrowd([[0.0, 0.0], [1.0, 2.0]]).positions.shape
    (2, 2)
    """

    positions: FloatArray
    goals: FloatArray | None = None
    paces: FloatArray | None = None

    def __init__(self, positions: Any, goals: Any = None, paces: Any = None) -> None:
        cur = np.array(positions, dtype=np.float64)
        if cur.size == 0:
            cur = np.zeros((0, 2))
        if cur.ndim != 2 or cur.shape[1] != 2 or not np.all(np.isfinite(cur)):
            raise ValidationError(
                f"current_positions must be a finite (N, 2) array of world metres, got shape {cur.shape}"
            )
        g = v = None
        if goals is not None or paces is not None:
            if goals is None or paces is None:
                raise ValidationError("current_goals and current_paces must be given together")
            g = np.array(goals, dtype=np.float64).reshape(-1, 2) if np.size(goals) else np.zeros((0, 2))
            v = np.array(paces, dtype=np.float64).reshape(-1)
            if g.shape[0] != cur.shape[0] or v.shape[0] != cur.shape[0]:
                raise ValidationError(
                    f"current_goals {g.shape} and current_paces {v.shape} must match current_positions {cur.shape}"
                )
            if not (np.all(np.isfinite(g)) and np.all(np.isfinite(v)) and np.all(v > 0)):
                raise ValidationError("current_goals must be finite and current_paces finite and > 0")
            g, v = _frozen(g), _frozen(v)
        object.__setattr__(self, "positions", _frozen(cur))
        object.__setattr__(self, "goals", g)
        object.__setattr__(self, "paces", v)

    def __len__(self) -> int:
        """N, the number of agents."""
        return int(self.positions.shape[0])

    def n_staying(self, navmesh: NavMesh, seconds: float) -> int:
        """Agents still in the scene after ``seconds``: remaining path / pace > ``seconds``.

        The remaining path is the navmesh's shortest path from each position to its
        goal (``navmesh.path_length(..., snap=True)``; the straight distance where
        that is not finite). Without goals and paces every agent counts as staying.

        Args:
            navmesh: The scene's navmesh (world metres).
            seconds: Time ahead (s), e.g. one window.

        Returns:
            The number of staying agents (0 for an empty crowd).
        """
        n = len(self)
        if self.goals is None or self.paces is None:
            return n
        if n == 0:
            return 0
        length = navmesh.path_length(self.positions, self.goals, snap=True)
        length = np.where(np.isfinite(length), length, np.linalg.norm(self.goals - self.positions, axis=1))
        return int(np.sum(length / self.paces > seconds))
