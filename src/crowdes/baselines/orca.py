"""SE-ORCA: surface emitter + ORCA (RVO2 via the optional ``pyrvo`` package).

ORCA parameters follow the paper's baseline (REFERENCE_NOTES): radius 0.4 m
(pedestrian), 1.0 m (rider), 2.0 m (vehicle); maximum speed = the agent's
pace; time step 1 / fps = 0.2 s; neighbour distance 1.5 m; 5 neighbours; time
horizons 1.5 s (agents) and 2.0 s (obstacles). Each agent's preferred velocity
points at its navmesh control point (``pace x nav_horizon_s`` along the
shortest path) with the agent's pace; positions that ORCA pushes off the
walkable area are projected back onto the navmesh. Agents leave on arrival
(0.1 m), on leaving the image, when stalled, or at the lifetime cap (the same
rules as the learned simulator, see :class:`OrcaParams`).
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any

import numpy as np
from pydantic import ConfigDict, Field

from crowdes._model import Record
from crowdes._types import as_generator
from crowdes.errors import CrowdESError, ValidationError
from crowdes.params import MAX_PACE, AgentParams, AgentType
from crowdes.scenario import CrowdScenario, track_pace
from crowdes.scene import Scene

__all__ = [
    "OptionalDependencyError",
    "OrcaParams",
    "OrcaSimulator",
    "SEOrca",
    "SurfaceEmitter",
    "orca_available",
]

_PARK = 1.0e5  # departed agents are parked far away (RVO2 cannot delete agents)


class OptionalDependencyError(CrowdESError, ImportError):
    """An optional dependency (an extra) is not installed; says which and how to get it."""


def orca_available() -> bool:
    """Whether the ORCA implementation (``pyrvo``) can be imported."""
    try:
        importlib.import_module("pyrvo")
    except ImportError:
        return False
    return True


def _rvo() -> Any:
    try:
        return importlib.import_module("pyrvo")
    except ImportError:
        raise OptionalDependencyError(
            "SE-ORCA needs the RVO2 bindings 'pyrvo': pip install 'crowdes[orca]' (or pip install pyrvo)"
        ) from None


class OrcaParams(Record):
    """ORCA and life-cycle parameters (defaults: the paper's SE-ORCA baseline)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    fps: float = Field(default=5.0, gt=0, description="Simulation rate; time step = 1 / fps (s).")
    radius_pedestrian: float = Field(default=0.4, gt=0, description="Agent radius (m).")
    radius_rider: float = Field(default=1.0, gt=0, description="Agent radius (m).")
    radius_vehicle: float = Field(default=2.0, gt=0, description="Agent radius (m).")
    neighbor_dist: float = Field(default=1.5, gt=0, description="Neighbour search distance (m).")
    max_neighbors: int = Field(default=5, ge=0)
    time_horizon: float = Field(default=1.5, gt=0, description="Agent-agent horizon (s).")
    time_horizon_obst: float = Field(default=2.0, gt=0, description="Agent-obstacle horizon (s).")
    nav_horizon_s: float = Field(default=2.0, gt=0, description="Control point = pace x this (s).")
    goal_radius: float = Field(default=0.1, ge=0, description="Arrival distance (m).")
    stall_s: float = Field(default=20.0, gt=0, description="Progress window of the stall rule (s).")
    stall_distance: float = Field(default=1.0, ge=0, description="Progress needed per window (m).")
    lifetime_factor: float = Field(default=3.0, gt=0)
    min_lifetime_s: float = Field(default=10.0, gt=0)
    max_lifetime_s: float = Field(default=600.0, gt=0)

    def radius(self, t: int) -> float:
        return (self.radius_pedestrian, self.radius_rider, self.radius_vehicle)[int(t)]


class OrcaSimulator:
    """Batched ORCA rollout on a navmesh, agents entering at their own frame.

    Stateful like :class:`crowdes.simulator.Simulator`: :meth:`reset`,
    :meth:`add_agents`, :meth:`step`, :meth:`to_scenario`; :meth:`simulate`
    does all at once.
    """

    def __init__(self, params: OrcaParams | None = None) -> None:
        self.params = params or OrcaParams()
        self._rvo = _rvo()
        self._scene: Scene | None = None
        self.frame = 0

    def reset(self, scene: Scene, navmesh: Any, *, start_frame: int = 0) -> None:
        """Start an empty rollout in ``scene`` on ``navmesh``."""
        p = self.params
        self._scene = scene
        self._nav = navmesh
        self._sim = self._rvo.RVOSimulator()
        self._sim.set_time_step(1.0 / p.fps)
        self._sim.set_agent_defaults(p.neighbor_dist, p.max_neighbors, p.time_horizon, p.time_horizon_obst,
                                     p.radius_pedestrian, 1.0)
        self.frame = int(start_frame)
        self._ids: list[int] = []
        self._type: list[int] = []
        self._pace: list[float] = []
        self._goal: list[tuple[float, float]] = []
        self._start: list[tuple[float, float]] = []
        self._entry: list[int] = []
        self._status: list[int] = []  # 0 pending, 1 walking, 2 gone
        self._slot: list[int] = []  # RVO agent index, -1 before entering
        self._best: list[float] = []
        self._last: list[int] = []
        self._life: list[int] = []
        self._armed: list[bool] = []
        self._expected: list[int] = []
        self._rows: list[tuple[np.ndarray[Any, Any], ...]] = []
        self.params_of: dict[int, AgentParams] = {}

    @property
    def n_active(self) -> int:
        return sum(1 for s in self._status if s == 1)

    def add_agents(self, agents: Sequence[AgentParams]) -> None:
        """Queue agents; each enters at frame ``round(start_time x fps)`` (or now)."""
        if self._scene is None:
            raise ValidationError("call reset(scene, navmesh) first")
        if not agents:
            return
        p = self.params
        start = np.array([a.start for a in agents], np.float64)
        goal = np.array([a.end for a in agents], np.float64)
        inside = np.asarray(self._nav.contains(start), bool)
        if (~inside).any():
            start[~inside] = np.asarray(self._nav.nearest_walkable(start[~inside]), np.float64)
        plen = np.asarray(self._nav.path_length(start, goal), np.float64)
        plen = np.where(np.isfinite(plen), plen, np.linalg.norm(goal - start, axis=1))
        used = set(self._ids)
        nxt = max(used) + 1 if used else 0
        for i, a in enumerate(agents):
            aid = a.agent_id
            if aid is None:
                while nxt in used:
                    nxt += 1
                aid = nxt
            elif aid in used:
                raise ValidationError(f"agent id {aid} is already in the simulation")
            used.add(aid)
            self.params_of[aid] = a if a.agent_id == aid else a.model_copy(update={"agent_id": aid})
            self._ids.append(aid)
            self._type.append(int(a.agent_type))
            self._pace.append(float(a.pace))
            self._goal.append((float(goal[i, 0]), float(goal[i, 1])))
            self._start.append((float(start[i, 0]), float(start[i, 1])))
            e = max(round(a.start_time * p.fps), self.frame)
            self._entry.append(e)
            self._status.append(0)
            self._slot.append(-1)
            self._best.append(float(plen[i]))
            self._last.append(e)
            life = float(np.clip(p.lifetime_factor * plen[i] / a.pace, p.min_lifetime_s, p.max_lifetime_s))
            self._life.append(int(np.ceil(life * p.fps)))
            self._armed.append(bool(np.linalg.norm(goal[i] - start[i]) > p.goal_radius))
            self._expected.append(int(np.ceil(plen[i] / a.pace * p.fps)))

    def step(self, n_frames: int) -> None:
        """Simulate ``n_frames`` frames."""
        for _ in range(int(n_frames)):
            self._frame()

    def _frame(self) -> None:
        assert self._scene is not None
        p = self.params
        sim, nav, f = self._sim, self._nav, self.frame
        for i, s in enumerate(self._status):
            if s == 0 and self._entry[i] <= f:
                self._status[i] = 1
                r = p.radius(self._type[i])
                self._slot[i] = sim.add_agent(self._start[i], p.neighbor_dist, p.max_neighbors, p.time_horizon,
                                              p.time_horizon_obst, r, self._pace[i])
        act = [i for i, s in enumerate(self._status) if s == 1]
        if not act:
            self.frame += 1
            return
        pos = np.array([sim.get_agent_position(self._slot[i]).to_tuple() for i in act], np.float64)
        px = self._scene.world_to_pixels(pos)
        off = (px[:, 0] < 0) | (px[:, 0] >= self._scene.width) | (px[:, 1] < 0) | (px[:, 1] >= self._scene.height)
        keep = ~off
        ids = np.array([self._ids[i] for i in act])
        types = np.array([self._type[i] for i in act])
        self._rows.append((ids[keep], types[keep], np.full(int(keep.sum()), f), pos[keep, 0], pos[keep, 1]))
        goal = np.array([self._goal[i] for i in act])
        pace = np.array([self._pace[i] for i in act])
        dgoal = np.linalg.norm(goal - pos, axis=1)
        age = f - np.array([self._entry[i] for i in act])
        # armed once away from the goal or after the expected travel time (same rule as the learned one)
        armed = np.array([self._armed[i] for i in act]) | (age >= np.array([self._expected[i] for i in act]))
        arrived = armed & (dgoal < p.goal_radius)
        armed |= dgoal > p.goal_radius
        old = age >= np.array([self._life[i] for i in act])
        # stall rule, checked once per second of simulated time
        stalled = np.zeros(len(act), bool)
        check = (age % max(1, round(p.fps))) == 0
        if check.any():
            ci = np.flatnonzero(check)
            rem = np.asarray(nav.path_length(pos[ci], goal[ci]), np.float64)
            for j, r in zip(ci.tolist(), rem.tolist(), strict=True):
                i = act[j]
                if r < self._best[i] - p.stall_distance:
                    self._best[i], self._last[i] = r, f
                stalled[j] = (f - self._last[i]) > p.stall_s * p.fps
        leave = off | arrived | old | stalled
        for j, i in enumerate(act):
            self._armed[i] = bool(armed[j])
            if leave[j]:
                self._status[i] = 2
                k = self._slot[i]
                sim.set_agent_position(k, (_PARK + 10.0 * k, _PARK))
                sim.set_agent_velocity(k, (0.0, 0.0))
                sim.set_agent_pref_velocity(k, (0.0, 0.0))
                sim.set_agent_max_speed(k, 0.0)
        go = np.flatnonzero(~leave)
        if go.size:
            cp = np.asarray(nav.control_points(pos[go], goal[go], pace[go] * p.nav_horizon_s), np.float64)
            d = cp - pos[go]
            n = np.linalg.norm(d, axis=1, keepdims=True)
            v = pace[go, None] * d / np.maximum(n, 1e-9)
            near = dgoal[go] < pace[go] / p.fps  # reach the goal exactly instead of overshooting
            v[near] = (goal[go][near] - pos[go][near]) * p.fps
            for j, vv in zip(go.tolist(), v.tolist(), strict=True):
                sim.set_agent_pref_velocity(self._slot[act[j]], (vv[0], vv[1]))
        sim.do_step()
        if go.size:
            slots = [self._slot[act[j]] for j in go.tolist()]
            new = np.array([sim.get_agent_position(k).to_tuple() for k in slots], np.float64)
            inside = np.asarray(nav.contains(new), bool)
            if (~inside).any():
                proj = np.asarray(nav.nearest_walkable(new[~inside]), np.float64)
                for k, q in zip(np.asarray(slots)[~inside].tolist(), proj.tolist(), strict=True):
                    sim.set_agent_position(k, (q[0], q[1]))
        self.frame += 1

    def to_scenario(self, *, fps: float | None = None) -> CrowdScenario:
        """The emitted tracks (world metres) at the simulation rate, optionally resampled."""
        if self._rows:
            cols = [np.concatenate([r[i] for r in self._rows]) for i in range(5)]
        else:
            cols = [np.zeros(0, np.int64)] * 3 + [np.zeros(0)] * 2
        present = set(np.unique(cols[0]).tolist())
        sc = CrowdScenario.from_arrays(
            cols[0], cols[2], cols[3], cols[4], agent_type=cols[1], fps=self.params.fps,
            scene=self._scene.name if self._scene else None,
            params={k: v for k, v in self.params_of.items() if k in present},
        )
        return sc if fps is None else sc.resample(fps)

    def simulate(
        self, agents: Sequence[AgentParams], scene: Scene, navmesh: Any, *, n_frames: int, fps: float | None = None
    ) -> CrowdScenario:
        """Roll ``agents`` out over ``n_frames`` frames (deterministic: ORCA has no randomness)."""
        self.reset(scene, navmesh)
        self.add_agents(agents)
        self.step(n_frames)
        return self.to_scenario(fps=fps)


class SurfaceEmitter:
    """The 'SE' of SE-ORCA: uniform origins/goals on the walkable area.

    Args:
        paces: Per-type pools of training paces (m/s), sampled with replacement.
        type_probs: (3,) probabilities of pedestrian / rider / vehicle.
        population: Pool of training per-frame agent counts (the population-size
            distribution), sampled with replacement once per window.
        window: Window length T_w in frames.
        fps: Frame rate.
    """

    def __init__(
        self,
        *,
        paces: dict[int, np.ndarray[Any, Any]],
        type_probs: Sequence[float],
        population: np.ndarray[Any, Any],
        window: int = 50,
        fps: float = 5.0,
    ) -> None:
        self.paces = {int(k): np.asarray(v, np.float64) for k, v in paces.items() if len(v)}
        tp = np.asarray(type_probs, np.float64)
        if tp.shape != (3,) or tp.sum() <= 0:
            raise ValidationError(f"type_probs must be 3 non-negative numbers, got {type_probs!r}")
        self.type_probs = tp / tp.sum()
        self.population = np.asarray(population, np.int64)
        if self.population.size == 0:
            raise ValidationError("population pool is empty")
        self.window, self.fps = int(window), float(fps)

    @classmethod
    def fit(cls, tracks: Sequence[CrowdScenario], *, window: int = 50) -> SurfaceEmitter:
        """Statistics of training recordings (world metres, any fps)."""
        paces: dict[int, list[float]] = {0: [], 1: [], 2: []}
        counts: list[np.ndarray[Any, Any]] = []
        fps = 5.0
        for sc in tracks:
            for tr in sc.agents():
                paces[int(tr.agent_type)].append(track_pace(tr.xy, sc.fps))
            c = np.bincount(sc.frame, minlength=sc.n_frames)
            first = sc.frame.min() if sc.frame.size else 0
            counts.append(c[first:])
        probs = np.array([len(paces[t]) for t in range(3)], np.float64)
        return cls(paces={k: np.array(v) for k, v in paces.items()}, type_probs=probs.tolist(),
                   population=np.concatenate(counts), window=window, fps=fps)

    def sample_window(
        self, navmesh: Any, n_new: int, *, start_frame: int, seed: int | np.random.Generator | None = None
    ) -> list[AgentParams]:
        """``n_new`` agents starting uniformly in ``[start_frame, start_frame + window)``."""
        rng = as_generator(seed)
        if n_new <= 0:
            return []
        o = np.asarray(navmesh.random_points(n_new, seed=rng), np.float64)
        g = np.asarray(navmesh.random_points(n_new, seed=rng), np.float64)
        types = rng.choice(3, size=n_new, p=self.type_probs)
        t0 = (start_frame + rng.uniform(0, self.window, size=n_new)) / self.fps
        out = []
        for i in range(n_new):
            pool = self.paces.get(int(types[i]))
            if pool is None:
                pool = np.concatenate(list(self.paces.values()))
            pace = min(max(float(rng.choice(pool)), 0.1), float(MAX_PACE[AgentType(int(types[i]))]))
            out.append(AgentParams(agent_type=AgentType(int(types[i])), pace=pace, start_time=float(t0[i]),
                                   start=(float(o[i, 0]), float(o[i, 1])), end=(float(g[i, 0]), float(g[i, 1]))))
        return out


class SEOrca:
    """Surface emitter + ORCA, window by window (half population in the warm-up window).

    ``generate`` alternates: every ``window`` frames draw a target population
    N_P from the emitter's pool (or ``population_sampler``), emit
    ``max(N_P - N_current, 0)`` agents uniformly over the window, then simulate
    the window. The first window is a warm-up with half the agents and is
    discarded (frames are renumbered from 0), as in the paper.
    """

    def __init__(self, emitter: SurfaceEmitter, orca: OrcaSimulator | None = None) -> None:
        self.emitter = emitter
        self.orca = orca or OrcaSimulator()

    def generate(
        self, scene: Scene, navmesh: Any, *, n_frames: int, seed: int | np.random.Generator | None = None,
        population_sampler: Any = None, fps: float | None = None,
    ) -> CrowdScenario:
        rng = as_generator(seed)
        w = self.emitter.window
        self.orca.reset(scene, navmesh)
        total = n_frames + w
        f = 0
        while f < total:
            n_p = int(population_sampler(rng)) if population_sampler is not None else int(rng.choice(self.emitter.population))
            if f == 0:
                n_p = n_p // 2
            pending = sum(1 for s in self.orca._status if s == 0)
            n_new = max(n_p - self.orca.n_active - pending, 0)
            self.orca.add_agents(self.emitter.sample_window(navmesh, n_new, start_frame=f, seed=rng))
            self.orca.step(min(w, total - f))
            f += w
        sc = self.orca.to_scenario()
        sc = sc.slice_frames(w, total)
        shift = w / self.emitter.fps  # the warm-up window is cut: frames and start times move back
        params = {k: v.model_copy(update={"start_time": max(v.start_time - shift, 0.0)}) for k, v in sc.params.items()}
        sc = CrowdScenario.from_arrays(sc.agent_id, sc.frame - w, sc.x, sc.y, agent_type=sc.agent_type,
                                       fps=sc.fps, scene=sc.scene, params=params)
        return sc if fps is None else sc.resample(fps)
