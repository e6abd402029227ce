"""User-facing records: agent types, per-agent parameters and generation controls.

These are small frozen pydantic models (:class:`crowdes._model.Record`):
validated once at the public boundary, hashable, and safe to share between
threads. An invalid field raises :class:`crowdes.errors.FieldValidationError`
(a :class:`~crowdes.errors.CrowdESError` and a ``pydantic.ValidationError``)
naming the record, the field and the value.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from enum import IntEnum
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import numpy.typing as npt
from pydantic import (
    ConfigDict,
    Field,
    field_serializer,
    field_validator,
    model_validator,
)

from crowdes._model import Record
from crowdes.errors import DataFormatError

__all__ = ["AgentParams", "AgentType", "Controls", "Point2", "Region", "normalised_shares"]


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


class AgentParams(Record):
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
    group_id: int | None = Field(
        default=None,
        description="Agents with the same group id walk together (unitless; the emitter's groups: "
        "in a generated scenario the agent_id of the group's first member). None = alone.",
    )

    @field_validator("pace", "start_time")
    @classmethod
    def _check_finite(cls, v: float) -> float:
        return _finite(v)

    @field_validator("start", "end")
    @classmethod
    def _check_point(cls, v: tuple[float, float]) -> tuple[float, float]:
        return (_finite(float(v[0])), _finite(float(v[1])))


# --------------------------------------------------------------------------- controls


def _as_mask(v: Any) -> npt.NDArray[np.bool_]:
    """A (H, W) bool mask from an array, nested lists or a PNG path (non-zero = inside)."""
    if isinstance(v, (str, Path)):
        from crowdes._image import read_image

        try:
            arr = read_image(v, mode="L")
        except DataFormatError as exc:
            raise ValueError(f"cannot read region mask image {str(v)!r}: {exc.reason}") from None
        return np.ascontiguousarray(arr > 0)
    arr = np.asarray(v)
    if arr.ndim != 2 or arr.size == 0:
        raise ValueError(f"a region mask must be a non-empty 2-D (H, W) array, got shape {arr.shape}")
    if arr.dtype != np.bool_:
        if not (np.issubdtype(arr.dtype, np.number) and np.all(np.isfinite(arr))):
            raise ValueError(f"a region mask must be boolean or numeric, got dtype {arr.dtype}")
        arr = arr != 0
    out = np.ascontiguousarray(arr, dtype=np.bool_)
    out.setflags(write=False)
    return out


class Region(Record):
    """An area of the scene: polygons in world metres and/or a pixel mask.

    A point is inside the region when it is inside any polygon or on a
    ``True`` pixel of the mask. Build one from a bare polygon
    (``[(x, y), ...]``), a list of polygons, an (H, W) mask array (the scene's
    pixel grid) or a mask PNG path (non-zero pixels are inside); a
    :class:`Controls` field accepts any of these directly.

    Example:
        >>> r = Region.of([(0, 0), (4, 0), (4, 3)])
        >>> len(r.polygons), r.mask is None
        (1, True)
    """

    model_config = ConfigDict(frozen=True, extra="forbid", arbitrary_types_allowed=True)

    polygons: tuple[tuple[Point2, ...], ...] = Field(
        default=(), description="Polygons, each >= 3 (x, y) vertices in world metres."
    )
    mask: Any = Field(
        default=None, description="(H, W) bool mask on the scene's pixel grid (True = inside), or None."
    )

    @field_validator("polygons")
    @classmethod
    def _check_polygons(
        cls, v: tuple[tuple[tuple[float, float], ...], ...]
    ) -> tuple[tuple[tuple[float, float], ...], ...]:
        for i, poly in enumerate(v):
            if len(poly) < 3:
                raise ValueError(f"polygon {i} has {len(poly)} vertices; a polygon needs at least 3")
            for x, y in poly:
                _finite(float(x))
                _finite(float(y))
        return v

    @field_validator("mask", mode="before")
    @classmethod
    def _check_mask(cls, v: Any) -> Any:
        return None if v is None else _as_mask(v)

    @field_serializer("mask")
    def _dump_mask(self, m: Any) -> Any:
        return None if m is None else np.asarray(m).astype(int).tolist()

    @model_validator(mode="after")
    def _not_empty(self) -> Region:
        if not self.polygons and self.mask is None:
            raise ValueError("a region needs at least one polygon or a mask")
        if self.mask is not None and not bool(np.any(self.mask)):
            raise ValueError("the region mask has no pixel inside")
        return self

    @classmethod
    def of(cls, value: Any) -> Region:
        """Coerce a polygon, a list of polygons, a mask (array or PNG path) or a Region."""
        if isinstance(value, Region):
            return value
        if isinstance(value, dict):
            return cls(**value)
        if isinstance(value, (str, Path, np.ndarray)):
            return cls(mask=value)
        seq = list(value)
        if not seq:
            raise ValueError("a region cannot be empty")
        try:
            arr = np.asarray(seq)
        except ValueError:  # ragged: several polygons of different sizes
            return cls(polygons=tuple(tuple(tuple(pt) for pt in p) for p in seq))
        if arr.dtype == np.bool_ or (arr.ndim == 2 and arr.shape[1] != 2):
            return cls(mask=arr)
        if arr.ndim == 2:  # [(x, y), ...]: one polygon
            return cls(polygons=(tuple(tuple(pt) for pt in arr.tolist()),))
        if arr.ndim == 3 and arr.shape[2] == 2:
            return cls(polygons=tuple(tuple(tuple(pt) for pt in p) for p in arr.tolist()))
        if arr.dtype == object:
            return cls(polygons=tuple(tuple(tuple(pt) for pt in p) for p in seq))
        raise ValueError(f"cannot read a region from an array of shape {arr.shape}")

    def contains(self, points: Any, *, world_to_pixel: Any = None) -> npt.NDArray[np.bool_]:
        """(N,) whether each (N, 2) world point is inside.

        Args:
            points: (N, 2) world metres.
            world_to_pixel: Callable mapping (N, 2) world -> pixel ``(col, row)``;
                needed when the region has a mask.
        """
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        inside = np.zeros(pts.shape[0], dtype=np.bool_)
        for poly in self.polygons:
            inside |= _in_polygon(pts, np.asarray(poly, dtype=np.float64))
        if self.mask is not None:
            if world_to_pixel is None:
                raise ValueError("a mask region needs world_to_pixel to test world points")
            m: npt.NDArray[np.bool_] = self.mask
            px = np.asarray(world_to_pixel(pts), dtype=np.float64)
            col, row = np.floor(px[:, 0]), np.floor(px[:, 1])
            ok = (col >= 0) & (row >= 0) & (col < m.shape[1]) & (row < m.shape[0])
            hit = np.zeros(pts.shape[0], dtype=np.bool_)
            hit[ok] = m[row[ok].astype(np.int64), col[ok].astype(np.int64)]
            inside |= hit
        return inside


def _in_polygon(pts: npt.NDArray[np.float64], poly: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
    """Even-odd rule point-in-polygon for (N, 2) points and a (V, 2) ring."""
    x, y = pts[:, 0:1], pts[:, 1:2]
    x0, y0 = poly[:, 0][None], poly[:, 1][None]
    x1, y1 = np.roll(poly[:, 0], -1)[None], np.roll(poly[:, 1], -1)[None]
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    out: npt.NDArray[np.bool_] = (np.sum(crosses & (x < xint), axis=1) % 2) == 1
    return out


def _region(v: Any) -> Any:
    if v is None:
        return None
    try:
        return Region.of(v)
    except (TypeError, IndexError) as exc:
        raise ValueError(f"not a region (polygon, list of polygons, mask or mask PNG): {exc}") from None


def normalised_shares(v: tuple[float, ...], name: str) -> tuple[float, ...]:
    """``v`` divided by its sum (a validator's check: finite, >= 0, positive sum).

    >>> normalised_shares((1, 3), "shares")
    (0.25, 0.75)
    """
    if not all(math.isfinite(x) and x >= 0 for x in v) or sum(v) <= 0:
        raise ValueError(f"{name} must be finite shares >= 0 with a positive sum, got {v}")
    return tuple(float(x) / sum(v) for x in v)


class Controls(Record):
    """User controls of a generated crowd; every field optional (``None`` = the model decides).

    Population (agents simultaneously in the scene): ``population`` fixes the
    target of every window, ``population_schedule`` makes it follow a
    piecewise-linear curve over time, otherwise the emitter samples it from
    its learned distribution P; ``population_multiplier`` then scales
    whichever target is used. Where: ``spawn_region`` / ``destination_region``
    confine starts / ends (an agent the model put outside is moved to a
    random walkable point inside, by area). Who: ``type_mix`` redraws each
    agent's type from the given shares, ``pace_scale`` multiplies the paces
    and ``pace_by_type`` fixes the pace of the listed types;
    ``group_size_probs`` sets how many walk together. ``agents`` adds
    explicit agents (validated against the scene's navmesh), ``on_emit`` edits
    every window's new agents in code.

    Calibration and seeds are not controls: they belong to the call
    (``CrowdES.generate(..., seed=, meters_per_pixel=, homography=)``) or to
    the :class:`~crowdes.scene.Scene`. The fields ``meters_per_pixel``,
    ``homography``, ``seed``, ``emitter_seed`` and ``simulator_seed`` are kept
    as deprecated aliases of those arguments: the facade still reads them when
    the call does not give them (``seed`` = the default of the ``seed``
    argument; ``emitter_seed`` / ``simulator_seed`` fix one stage's randomness
    alone: same emitter seed = same agents, other trajectories).

    Example:
        >>> c = Controls(population=20, pace_scale=1.2, type_mix={"pedestrian": 0.9, "rider": 0.1})
        >>> c.population, c.type_mix
        (20, (0.9, 0.1, 0.0))
        >>> Controls.model_validate_json('{"population_schedule": [[0, 5], [600, 30]]}').population_schedule
        ((0.0, 5.0), (600.0, 30.0))
    """

    model_config = ConfigDict(frozen=True, extra="forbid", arbitrary_types_allowed=True)
    _error_label = "invalid controls (Controls)"

    population: int | None = Field(
        default=None, ge=0,
        description="Target number of agents simultaneously in the scene (agents), every window.",
    )
    population_multiplier: float | None = Field(
        default=None, ge=0.0,
        description="Factor (unitless) applied to the target population (learned, fixed or scheduled).",
    )
    population_schedule: tuple[tuple[float, float], ...] | None = Field(
        default=None,
        description="(time s, agents) knots of a piecewise-linear target population; "
        "constant before the first and after the last knot.",
    )
    spawn_region: Region | None = Field(
        default=None, description="Where agents appear (polygons in world metres or a pixel mask)."
    )
    destination_region: Region | None = Field(
        default=None, description="Where agents go (polygons in world metres or a pixel mask)."
    )
    type_mix: tuple[float, float, float] | None = Field(
        default=None,
        description="Shares (unitless, normalised) of pedestrian, rider, vehicle; a dict by type name "
        "is accepted.",
    )
    pace_scale: float | None = Field(
        default=None, gt=0.0, description="Factor (unitless) applied to every generated pace."
    )
    pace_by_type: dict[AgentType, float] | None = Field(
        default=None, description="Fixed pace in m/s per agent type (types not listed keep theirs)."
    )
    group_size_probs: tuple[float, ...] | None = Field(
        default=None, min_length=1, max_length=8,
        description="Law (unitless shares, normalised) of the size of the groups that walk together, "
        "for sizes 1, 2, 3, ... people; (1.0,) = everyone alone. Default: the model's, fitted on its "
        "training recordings.",
    )
    agents: tuple[AgentParams, ...] = Field(
        default=(), description="Explicit extra agents (world metres, start_time in seconds)."
    )
    on_emit: Callable[[list[AgentParams]], list[AgentParams]] | None = Field(
        default=None, exclude=True,
        description="Hook called with each window's new agents (after the other controls); "
        "returns the agents to add.",
    )
    # deprecated aliases of the call's arguments (calibration and seeds are not controls)
    seed: int | None = Field(
        default=None, ge=0,
        description="Deprecated alias of the call's seed argument (its default; unitless); >= 0.",
    )
    emitter_seed: int | None = Field(
        default=None, ge=0,
        description="Deprecated alias of a call argument: seed of the emitter's randomness only; >= 0.",
    )
    simulator_seed: int | None = Field(
        default=None, ge=0,
        description="Deprecated alias of a call argument: seed of the simulator's randomness only; >= 0.",
    )
    meters_per_pixel: float | None = Field(
        default=None, gt=0.0,
        description="Deprecated alias of the call's meters_per_pixel: scale (m/px) of an uncalibrated "
        "image/mask input.",
    )
    homography: tuple[tuple[float, float, float], ...] | None = Field(
        default=None,
        description="Deprecated alias of the call's homography: 3x3 pixel (col, row, 1) -> world metres "
        "of an image/mask input.",
    )

    @field_validator("population_multiplier", "pace_scale", "meters_per_pixel")
    @classmethod
    def _finite_opt(cls, v: float | None) -> float | None:
        return None if v is None else _finite(v)

    @field_validator("group_size_probs")
    @classmethod
    def _check_groups(cls, v: tuple[float, ...] | None) -> tuple[float, ...] | None:
        return None if v is None else normalised_shares(v, "group_size_probs")

    @field_validator("population_schedule")
    @classmethod
    def _check_schedule(
        cls, v: tuple[tuple[float, float], ...] | None
    ) -> tuple[tuple[float, float], ...] | None:
        if v is None:
            return None
        if not v:
            raise ValueError("population_schedule needs at least one (time s, agents) knot")
        times = [_finite(float(t)) for t, _ in v]
        for (t, n) in v:
            if _finite(float(n)) < 0:
                raise ValueError(f"population_schedule: agents must be >= 0, got {n!r} at t={t!r} s")
        if any(times[i + 1] <= times[i] for i in range(len(times) - 1)):
            raise ValueError(f"population_schedule: times must be strictly increasing, got {times}")
        return tuple((float(t), float(n)) for t, n in v)

    @field_validator("spawn_region", "destination_region", mode="before")
    @classmethod
    def _coerce_region(cls, v: Any) -> Any:
        return _region(v)

    @field_validator("type_mix", mode="before")
    @classmethod
    def _coerce_mix(cls, v: Any) -> Any:
        if v is None:
            return None
        if isinstance(v, dict):
            shares = [0.0, 0.0, 0.0]
            for k, s in v.items():
                try:
                    t = AgentType[k.upper()] if isinstance(k, str) else AgentType(int(k))
                except (KeyError, ValueError):
                    raise ValueError(f"type_mix: unknown agent type {k!r} (pedestrian, rider, vehicle)") from None
                shares[int(t)] = s
            v = shares
        return v

    @field_validator("type_mix")
    @classmethod
    def _norm_mix(cls, v: tuple[float, float, float] | None) -> tuple[float, float, float] | None:
        if v is None:
            return None
        if any(not math.isfinite(s) or s < 0 for s in v) or sum(v) <= 0:
            raise ValueError(f"type_mix shares must be finite, >= 0 and not all 0, got {v}")
        tot = float(sum(v))
        return (v[0] / tot, v[1] / tot, v[2] / tot)

    @field_validator("pace_by_type", mode="before")
    @classmethod
    def _coerce_pace_keys(cls, v: Any) -> Any:
        if isinstance(v, dict):
            out = {}
            for k, p in v.items():
                try:
                    t = AgentType[k.upper()] if isinstance(k, str) and not k.isdigit() else AgentType(int(k))
                except (KeyError, ValueError):
                    raise ValueError(f"pace_by_type: unknown agent type {k!r} (pedestrian, rider, vehicle)") from None
                out[t] = p
            return out
        return v

    @field_validator("pace_by_type")
    @classmethod
    def _check_paces(cls, v: dict[AgentType, float] | None) -> dict[AgentType, float] | None:
        if v is None:
            return None
        for t, p in v.items():
            if not (math.isfinite(p) and p > 0):
                raise ValueError(f"pace_by_type[{t.name.lower()}] must be a positive speed in m/s, got {p!r}")
        return v

    @field_validator("homography")
    @classmethod
    def _check_h(cls, v: tuple[tuple[float, float, float], ...] | None) -> tuple[tuple[float, float, float], ...] | None:
        if v is None:
            return None
        arr = np.asarray(v, dtype=np.float64)
        if arr.shape != (3, 3) or not np.all(np.isfinite(arr)) or abs(float(np.linalg.det(arr))) < 1e-300:
            raise ValueError(f"homography must be a finite, invertible 3x3 matrix, got {v!r}")
        return v

    @model_validator(mode="after")
    def _exclusive(self) -> Controls:
        if self.population is not None and self.population_schedule is not None:
            raise ValueError("give population or population_schedule, not both")
        if self.meters_per_pixel is not None and self.homography is not None:
            raise ValueError("give meters_per_pixel or homography, not both")
        return self

    # ---------------------------------------------------------------- helpers
    def target_population(self, t: float) -> float | None:
        """The fixed/scheduled target (agents) at time ``t`` seconds, before the multiplier.

        ``None`` when the model's learned distribution decides.

        >>> Controls(population_schedule=[(0, 10), (100, 30)]).target_population(50.0)
        20.0
        """
        if self.population is not None:
            return float(self.population)
        if self.population_schedule is not None:
            ts = [k[0] for k in self.population_schedule]
            ns = [k[1] for k in self.population_schedule]
            return float(np.interp(t, ts, ns))
        return None

    def validate_agents(self, navmesh: Any, *, label: str = "Controls.agents") -> None:
        """Check that every explicit agent can make its trip on ``navmesh``.

        Args:
            navmesh: The scene's :class:`crowdes.navmesh.NavMesh` (anything with
                ``contains`` and ``component`` on (N, 2) world points).
            label: How errors name the list (``label[i]``).

        Raises:
            ValidationError: naming the first agent whose start or end is not
                walkable, or whose start and end are in different walkable islands.
        """
        if not self.agents:
            return
        from crowdes.errors import ValidationError

        s = np.array([a.start for a in self.agents], dtype=np.float64)
        e = np.array([a.end for a in self.agents], dtype=np.float64)
        cs, ce = np.asarray(navmesh.component(s)), np.asarray(navmesh.component(e))
        for i, a in enumerate(self.agents):
            name = f"{label}[{i}]" + (f" (agent_id {a.agent_id})" if a.agent_id is not None else "")
            if cs[i] < 0:
                raise ValidationError(f"{name}: start {a.start} (m) is not on the walkable area")
            if ce[i] < 0:
                raise ValidationError(f"{name}: end {a.end} (m) is not on the walkable area")
            if cs[i] != ce[i]:
                raise ValidationError(
                    f"{name}: start {a.start} and end {a.end} (m) are in different walkable areas "
                    "(no walkable path connects them)"
                )
