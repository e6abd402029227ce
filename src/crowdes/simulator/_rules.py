"""Rules of a rollout: :class:`RolloutRules` (sampling and life cycle), annotation kinds."""

from __future__ import annotations

from typing import Any, Protocol

from pydantic import ConfigDict, Field

from crowdes._model import Record

__all__ = ["ANNOTATION_KINDS", "NavMeshLike", "RolloutRules", "annotation_kind"]

ANNOTATION_KINDS = ("obsmat", "spline")
"""How a recording's tracks were annotated (see :func:`annotation_kind`)."""


def annotation_kind(recording: Any) -> str | None:
    """``"obsmat"``, ``"spline"`` or ``None``: how a recording's ground truth was annotated.

    ``obsmat``: positions clicked at a fixed 2.5 fps (ETH/HOTEL ``obsmat.txt``),
    noisy from point to point; ``spline``: UCY spline control points
    (``annotation.vsp``), smooth. The benchmark compares generated tracks with
    these raw annotations, noise included, so the simulator's output smoothing
    is fitted per kind on the training recordings of that kind
    (:func:`crowdes.training.simulator.fit_output_smoothing`).

    Args:
        recording: A :class:`crowdes.datasets.Recording` (its ``sources``).

    Example:
        >>> class R: sources = ("data/ETH/seq_eth/obsmat.txt", "data/ETH/seq_eth/H.txt")
        >>> annotation_kind(R())
        'obsmat'
    """
    names = [str(x).replace("\\", "/").rsplit("/", 1)[-1].lower() for x in getattr(recording, "sources", ())]
    if any(n.endswith(".vsp") for n in names):
        return "spline"
    if any(n.startswith("obsmat") for n in names):
        return "obsmat"
    return None


class NavMeshLike(Protocol):
    """What the rollout needs from a navigation mesh (:class:`crowdes.navmesh.NavMesh`)."""

    def contains(self, points: Any) -> Any: ...
    def nearest_walkable(self, points: Any) -> Any: ...
    def control_points(self, positions: Any, goals: Any, distance: Any, *, return_length: bool = False) -> Any: ...
    def path_length(self, starts: Any, goals: Any) -> Any: ...


class RolloutRules(Record):
    """Sampling and life-cycle rules of the rollout.

    Example:
        >>> RolloutRules(stickiness=0.0).goal_radius
        0.5
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    stickiness: float = Field(default=0.5, ge=0, le=1, description="Weight of the previous state (Markov).")
    temperature: float = Field(
        default=0.5, gt=0, description="Softmax temperature of the transition (<1: more typical states)."
    )
    goal_radius: float = Field(default=0.5, ge=0, description="Leave within this distance of the goal (m).")
    pass_radius: float = Field(
        default=2.0, ge=0, description="Leave when moving away from the goal again within this distance (m)."
    )
    stall_s: float = Field(default=20.0, gt=0, description="Progress window for the stall rule (s).")
    stall_distance: float = Field(default=1.0, ge=0, description="Progress needed per window (m).")
    lifetime_factor: float = Field(default=3.0, gt=0, description="Lifetime cap / expected travel time.")
    min_lifetime_s: float = Field(default=10.0, gt=0, description="Lifetime cap floor (s).")
    max_lifetime_s: float = Field(default=600.0, gt=0, description="Absolute lifetime cap (s).")
    smoothing_s: float = Field(
        default=0.2, ge=0, description="Gaussian smoothing (sigma, s) of each output track (0: off)."
    )
    pace_control: float = Field(
        default=1.0, ge=0,
        description="Rescale a walking segment towards the agent's pace, by at most this fraction (0: off).",
    )
    warm_start: bool = Field(
        default=True,
        description="Give entering agents a history of walking at their pace towards c_nav (else one masked frame).",
    )
    min_separation: float = Field(
        default=0.3, ge=0, description="Agents closer than this (m) are pushed apart each frame (0: off)."
    )
    unstick_s: float = Field(
        default=8.0, ge=0,
        description="After this long (s) without stall_distance of progress, sample only walking states (0: off).",
    )
    phase_align: bool = Field(
        default=False,
        description="Shorten an agent's first segment so that everyone replans together every T_f frames.",
    )
    finish_at_goal: bool = Field(
        default=True,
        description="On arrival within goal_radius, walk the rest of the way straight to the goal at the pace.",
    )
    exit_through_openings: bool = Field(
        default=True,
        description="A predicted position off the image removes the agent only where it leaves through walkable "
                    "border pixels (an opening); elsewhere it is projected back (False: anywhere, session 6).",
    )
