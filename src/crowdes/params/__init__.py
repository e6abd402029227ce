"""User-facing records: agent types, per-agent parameters and generation controls.

These are small frozen pydantic models (:class:`crowdes._model.Record`):
validated once at the public boundary, hashable, and safe to share between
threads. An invalid field raises :class:`crowdes.errors.FieldValidationError`
(a :class:`~crowdes.errors.CrowdESError` and a ``pydantic.ValidationError``)
naming the record, the field and the value.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
from pydantic import (
    BeforeValidator,
    ConfigDict,
    Field,
    field_validator,
    model_validator,
)

from crowdes._model import Integer, Number, Record, finite
from crowdes.params._agent_type import AgentType, parse_agent_type
from crowdes.params._region import Point2, Region, normalised_shares, region_of
from crowdes.params._region import coordinate as _coordinate

if TYPE_CHECKING:  # pragma: no cover
    from crowdes.params._typing import (
        AgentLike,
        AgentTypeLike,
        FloatLike,
        IntLike,
        MatrixLike,
        PerTypeLike,
        PointLike,
        RegionLike,
        SharesLike,
    )

__all__ = [
    "MAX_AGENTS",
    "MAX_COORDINATE",
    "MAX_PACE",
    "MAX_PACE_SCALE",
    "MAX_POPULATION",
    "MAX_POPULATION_MULTIPLIER",
    "METERS_PER_PIXEL_RANGE",
    "MIN_PACE_SCALE",
    "AgentParams",
    "AgentType",
    "Controls",
    "Integer",
    "Number",
    "Point2",
    "Region",
    "normalised_shares",
]


# ---------------------------------------------------------------- limits (module constants)
# Each is read when a record is validated: assign a new value (e.g.
# ``crowdes.params.MAX_POPULATION = 5000``) before building the record for a legitimately big job.

MAX_PACE: dict[AgentType, float] = {AgentType.PEDESTRIAN: 12.0, AgentType.RIDER: 20.0, AgentType.VEHICLE: 40.0}
"""Hard maximum pace (m/s) per agent type. Pedestrian 12 m/s: a sprinter's peak (the fastest
real track of the benchmark data, a noisy SDD one, is 11.5 m/s); rider and vehicle: twice the
emitter's largest pace (10 and 20 m/s)."""
MAX_COORDINATE = 1e8
"""Largest absolute coordinate (metres, or pixels for pixel tracks) a record or a track accepts."""
MAX_POPULATION = 2000
"""Largest target population (agents simultaneously in the scene) of :class:`Controls`."""
MAX_POPULATION_MULTIPLIER = 10.0
"""Largest ``Controls.population_multiplier``."""
MIN_PACE_SCALE = 0.1
"""Smallest ``Controls.pace_scale``."""
MAX_PACE_SCALE = 2.0
"""Largest ``Controls.pace_scale``: the emitter's fastest paces times this stay within :data:`MAX_PACE`."""
MAX_AGENTS = 100_000
"""Most explicit agents in ``Controls.agents``."""
METERS_PER_PIXEL_RANGE = (0.001, 100.0)
"""Accepted image scale, metres per pixel (inclusive)."""


_finite = finite


_Type = Annotated[AgentType, BeforeValidator(parse_agent_type)]
_INT64 = 2**63 - 1



class AgentParams(Record):
    """The parameters that define one agent's trip.

    Example:
        >>> p = AgentParams(agent_type=AgentType.PEDESTRIAN, pace=1.3, start_time=2.0,
        ...                 start=(0.0, 1.0), end=(10.0, 1.0))
        >>> p.pace
        1.3
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    agent_type: _Type = Field(
        default=AgentType.PEDESTRIAN,
        description="Agent kind (0 pedestrian, 1 rider, 2 vehicle; the name is accepted too).",
    )
    pace: Number = Field(
        gt=0.0,
        description="Preferred walking/riding speed in metres per second; > 0 and at most the type's "
        "MAX_PACE (pedestrian 12, rider 20, vehicle 40 m/s).",
    )
    start_time: Number = Field(
        ge=0.0, description="Appearance time in seconds from frame 0 of the scenario (finite, >= 0)."
    )
    start: Point2 = Field(description="Origin (x, y) in world metres (finite, |x|, |y| <= 1e8 m).")
    end: Point2 = Field(description="Destination (x, y) in world metres (finite, |x|, |y| <= 1e8 m).")
    agent_id: Integer | None = Field(
        default=None, ge=-_INT64 - 1, le=_INT64,
        description="Optional id of the agent in the scenario (unitless, a 64-bit integer).",
    )
    group_id: Integer | None = Field(
        default=None, ge=-_INT64 - 1, le=_INT64,
        description="Agents with the same group id walk together (unitless, a 64-bit integer; the "
        "emitter's groups: in a generated scenario the agent_id of the group's first member). "
        "None = alone.",
    )

    if TYPE_CHECKING:  # the forms users pass (crowdes.params._typing); the validators normalise them
        def __init__(self, *, agent_type: AgentTypeLike = ..., pace: FloatLike, start_time: FloatLike,
                     start: PointLike, end: PointLike, agent_id: IntLike | None = ...,
                     group_id: IntLike | None = ...) -> None: ...

    @field_validator("pace", "start_time")
    @classmethod
    def _check_finite(cls, v: float) -> float:
        return _finite(v)

    @field_validator("start", "end")
    @classmethod
    def _check_point(cls, v: tuple[float, float]) -> tuple[float, float]:
        return (_coordinate(float(v[0])), _coordinate(float(v[1])))

    @model_validator(mode="after")
    def _check_pace_max(self) -> AgentParams:
        top = MAX_PACE[self.agent_type]
        if self.pace > top:
            raise ValueError(
                f"pace {self.pace!r} m/s is above the {self.agent_type.name.lower()} maximum of {top:g} m/s "
                "(crowdes.params.MAX_PACE)"
            )
        return self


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

    population: Integer | None = Field(
        default=None, ge=0,
        description="Target number of agents simultaneously in the scene (agents), every window; "
        "0 .. MAX_POPULATION (2000).",
    )
    population_multiplier: Number | None = Field(
        default=None, ge=0.0,
        description="Factor (unitless) applied to the target population (learned, fixed or scheduled); "
        "0 .. MAX_POPULATION_MULTIPLIER (10), and the multiplied fixed/scheduled target <= MAX_POPULATION.",
    )
    population_schedule: tuple[tuple[Number, Number], ...] | None = Field(
        default=None,
        description="(time s, agents) knots of a piecewise-linear target population; "
        "constant before the first and after the last knot; agents 0 .. MAX_POPULATION (2000).",
    )
    spawn_region: Region | None = Field(
        default=None, description="Where agents appear (polygons in world metres or a pixel mask)."
    )
    destination_region: Region | None = Field(
        default=None, description="Where agents go (polygons in world metres or a pixel mask)."
    )
    type_mix: tuple[Number, Number, Number] | None = Field(
        default=None,
        description="Shares (unitless, normalised) of pedestrian, rider, vehicle; a dict by type name "
        "is accepted.",
    )
    pace_scale: Number | None = Field(
        default=None,
        description="Factor (unitless) applied to every generated pace; MIN_PACE_SCALE (0.1) .. "
        "MAX_PACE_SCALE (2.0), so that the emitter's fastest paces stay within MAX_PACE.",
    )
    pace_by_type: dict[_Type, Number] | None = Field(
        default=None,
        description="Fixed pace in m/s per agent type (types not listed keep theirs); > 0 and at most "
        "the type's MAX_PACE (pedestrian 12, rider 20, vehicle 40 m/s).",
    )
    group_size_probs: tuple[Number, ...] | None = Field(
        default=None, min_length=1, max_length=8,
        description="Law (unitless shares, normalised) of the size of the groups that walk together, "
        "for sizes 1, 2, 3, ... people; (1.0,) = everyone alone. Default: the model's, fitted on its "
        "training recordings.",
    )
    agents: tuple[AgentParams, ...] = Field(
        default=(),
        description="Explicit extra agents (world metres, start_time in seconds); at most MAX_AGENTS (100000).",
    )
    on_emit: Callable[[list[AgentParams]], list[AgentParams]] | None = Field(
        default=None, exclude=True,
        description="Hook called with each window's new agents (after the other controls); "
        "returns the agents to add.",
    )
    # deprecated aliases of the call's arguments (calibration and seeds are not controls)
    seed: Integer | None = Field(
        default=None, ge=0,
        description="Deprecated alias of the call's seed argument (its default; unitless); >= 0.",
    )
    emitter_seed: Integer | None = Field(
        default=None, ge=0, le=2**64 - 1,
        description="Deprecated alias of a call argument: seed of the emitter's randomness only; "
        "0 .. 2**64 - 1.",
    )
    simulator_seed: Integer | None = Field(
        default=None, ge=0, le=2**64 - 1,
        description="Deprecated alias of a call argument: seed of the simulator's randomness only; "
        "0 .. 2**64 - 1.",
    )
    meters_per_pixel: Number | None = Field(
        default=None,
        description="Deprecated alias of the call's meters_per_pixel: scale (m/px, 0.001 .. 100) of an "
        "uncalibrated image/mask input (refused for a built-in scene or a Scene).",
    )
    homography: tuple[tuple[Number, Number, Number], ...] | None = Field(
        default=None,
        description="Deprecated alias of the call's homography: 3x3 pixel (col, row, 1) -> world metres "
        "of an image/mask input (refused for a built-in scene or a Scene).",
    )

    if TYPE_CHECKING:  # the forms users pass (crowdes.params._typing); the validators normalise them
        def __init__(
            self, *, population: IntLike | None = ..., population_multiplier: FloatLike | None = ...,
            population_schedule: MatrixLike | None = ..., spawn_region: RegionLike | None = ...,
            destination_region: RegionLike | None = ..., type_mix: PerTypeLike | SharesLike | None = ...,
            pace_scale: FloatLike | None = ..., pace_by_type: PerTypeLike | None = ...,
            group_size_probs: SharesLike | None = ..., agents: Sequence[AgentLike] = ...,
            on_emit: Callable[[list[AgentParams]], list[AgentParams]] | None = ...,
            seed: IntLike | None = ..., emitter_seed: IntLike | None = ...,
            simulator_seed: IntLike | None = ..., meters_per_pixel: FloatLike | None = ...,
            homography: MatrixLike | None = ...,
        ) -> None: ...

    @field_validator("population_multiplier", "pace_scale", "meters_per_pixel")
    @classmethod
    def _finite_opt(cls, v: float | None) -> float | None:
        return None if v is None else _finite(v)

    @field_validator("population")
    @classmethod
    def _check_population(cls, v: int | None) -> int | None:
        if v is not None and v > MAX_POPULATION:
            raise ValueError(f"population {v} is above the maximum of {MAX_POPULATION} agents "
                             "(raise crowdes.params.MAX_POPULATION for a bigger job)")
        return v

    @field_validator("population_multiplier")
    @classmethod
    def _check_multiplier(cls, v: float | None) -> float | None:
        if v is not None and v > MAX_POPULATION_MULTIPLIER:
            raise ValueError(f"population_multiplier {v!r} is above the maximum of {MAX_POPULATION_MULTIPLIER:g} "
                             "(crowdes.params.MAX_POPULATION_MULTIPLIER)")
        return v

    @field_validator("pace_scale")
    @classmethod
    def _check_pace_scale(cls, v: float | None) -> float | None:
        if v is not None and not MIN_PACE_SCALE <= v <= MAX_PACE_SCALE:
            raise ValueError(f"pace_scale {v!r} is outside {MIN_PACE_SCALE:g} .. {MAX_PACE_SCALE:g} "
                             "(crowdes.params.MIN_PACE_SCALE / MAX_PACE_SCALE; fix a type's pace with pace_by_type)")
        return v

    @field_validator("meters_per_pixel")
    @classmethod
    def _check_mpp(cls, v: float | None) -> float | None:
        lo, hi = METERS_PER_PIXEL_RANGE
        if v is not None and not lo <= v <= hi:
            raise ValueError(f"meters_per_pixel {v!r} is outside {lo:g} .. {hi:g} m/px "
                             "(crowdes.params.METERS_PER_PIXEL_RANGE)")
        return v

    @field_validator("agents")
    @classmethod
    def _check_n_agents(cls, v: tuple[AgentParams, ...]) -> tuple[AgentParams, ...]:
        if len(v) > MAX_AGENTS:
            raise ValueError(f"{len(v)} explicit agents is above the maximum of {MAX_AGENTS} "
                             "(crowdes.params.MAX_AGENTS)")
        return v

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
            if not 0 <= _finite(float(n)) <= MAX_POPULATION:
                raise ValueError(f"population_schedule: agents must be >= 0 and <= {MAX_POPULATION} "
                                 f"(crowdes.params.MAX_POPULATION), got {n!r} at t={t!r} s")
        if any(times[i + 1] <= times[i] for i in range(len(times) - 1)):
            raise ValueError(f"population_schedule: times must be strictly increasing, got {times}")
        return tuple((float(t), float(n)) for t, n in v)

    @field_validator("spawn_region", "destination_region", mode="before")
    @classmethod
    def _coerce_region(cls, v: Any) -> Any:
        return region_of(v)

    @field_validator("type_mix", mode="before")
    @classmethod
    def _coerce_mix(cls, v: Any) -> Any:
        if v is None:
            return None
        if isinstance(v, dict):
            shares: list[Any] = [0.0, 0.0, 0.0]
            for k, s in v.items():
                try:
                    t = AgentType(parse_agent_type(k))
                except ValueError:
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
                    t = AgentType(int(k)) if isinstance(k, str) and k.strip().isdigit() else AgentType(parse_agent_type(k))
                except ValueError:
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
            if not (math.isfinite(p) and 0 < p <= MAX_PACE[t]):
                raise ValueError(f"pace_by_type[{t.name.lower()}] must be a positive speed in m/s, at most {MAX_PACE[t]:g} "
                                 f"(crowdes.params.MAX_PACE), got {p!r}")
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
        peak = self.population if self.population is not None else (
            max(n for _, n in self.population_schedule) if self.population_schedule else None)
        if peak is not None and self.population_multiplier is not None \
                and peak * self.population_multiplier > MAX_POPULATION:
            raise ValueError(f"population {peak:g} x population_multiplier {self.population_multiplier:g} is above "
                             f"the maximum of {MAX_POPULATION} agents (crowdes.params.MAX_POPULATION)")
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
