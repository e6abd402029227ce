"""``SimulationState``: everything a rollout carries between steps, behind a small API.

The per-slot arrays are private to :mod:`crowdes.simulator`; callers use the
methods: :meth:`SimulationState.add_agents`, :meth:`~SimulationState.remove_agents`,
:meth:`~SimulationState.set_external`, :meth:`~SimulationState.active`,
:meth:`~SimulationState.drain_rows`, :meth:`~SimulationState.compact`,
:meth:`~SimulationState.to_scenario`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from crowdes.errors import ValidationError
from crowdes.params import AgentParams
from crowdes.scenario import CrowdScenario, smooth_tracks
from crowdes.scene import Scene
from crowdes.simulator._external import external_arrays
from crowdes.simulator._features import SceneMaps
from crowdes.simulator._kernels import ACTIVE, DONE, PENDING
from crowdes.simulator._rules import NavMeshLike, RolloutRules

__all__ = ["ActiveAgents", "Rows", "SimulationState", "StepResult"]

Rows = tuple[np.ndarray[Any, Any], np.ndarray[Any, Any], np.ndarray[Any, Any], np.ndarray[Any, Any],
             np.ndarray[Any, Any]]
"""One chunk of emitted rows: ``(agent_id (R,) int64, type (R,) int64, frame (R,) int64, x (R,) m, y (R,) m)``."""

_SLOT_FIELDS = (
    "_ids", "_types", "_pace", "_goal", "_start", "_entry", "_status", "_hist", "_hist_mask", "_plan",
    "_plan_out", "_plan_pos", "_prev_state", "_armed", "_best_remaining", "_last_progress", "_max_life",
    "_expected", "_finishing", "_external", "_ext_vel",
)
_BIG = np.iinfo(np.int64).max // 4  # "never" for the lifetime of an external agent


@dataclass(frozen=True)
class ActiveAgents:
    """The crowd agents walking now (status ``ACTIVE``, id >= 0), in slot order (copies).

    Attributes:
        ids: (N,) int64 agent ids.
        positions: (N, 2) float64 current positions (m; the last history point).
        goals: (N, 2) float64 goals (m).
        paces: (N,) float64 paces (m/s).
        types: (N,) int64 agent types.
    """

    ids: np.ndarray[Any, Any]
    positions: np.ndarray[Any, Any]
    goals: np.ndarray[Any, Any]
    paces: np.ndarray[Any, Any]
    types: np.ndarray[Any, Any]


@dataclass(frozen=True)
class StepResult:
    """What one :meth:`crowdes.simulator.Simulator.step` did (slot order throughout).

    Attributes:
        rows: The step's emitted rows (:data:`Rows`), also queued for
            :meth:`SimulationState.drain_rows`; ``None`` when it emitted none.
        arrived: (A,) int64 ids of crowd agents (id >= 0) pending at the step's start,
            no longer pending at its end, whose entry frame is before the state's frame.
        arrival_frames: (A,) int64 their entry frames.
        departed: (D,) int64 ids of crowd agents not gone at the start and gone at the end.
    """

    rows: Rows | None
    arrived: np.ndarray[Any, Any]
    arrival_frames: np.ndarray[Any, Any]
    departed: np.ndarray[Any, Any]


class SimulationState:
    """Everything a rollout carries between steps (one scene); build it with
    :meth:`crowdes.simulator.Simulator.init_state`.

    Args:
        scene: The scene (image extent, homography).
        maps: Rasters sampled into the network's map crops.
        history, future, n_states: T_h, T_f and B of the network.
        frame: The first frame to simulate.
        fps: Simulation rate (frames per second).
        nav_horizon_s: Seconds of walking at the pace to the navigation control point.
        rules: Life-cycle rules used by :meth:`add_agents` (default :class:`RolloutRules`).

    Attributes:
        scene, maps, history, future, n_states, fps, nav_horizon_s, rules: as given.
    """

    def __init__(
        self, scene: Scene, maps: SceneMaps, history: int, future: int, n_states: int, *, frame: int = 0,
        fps: float = 5.0, nav_horizon_s: float = 2.0, rules: RolloutRules | None = None,
    ) -> None:
        self.scene, self.maps = scene, maps
        self.history, self.future, self.n_states = int(history), int(future), int(n_states)
        self.fps, self.nav_horizon_s = float(fps), float(nav_horizon_s)
        self.rules = rules or RolloutRules()
        self._frame = int(frame)
        th, tf = self.history, self.future
        self._ids = np.zeros(0, np.int64)
        self._types = np.zeros(0, np.int64)
        self._pace = np.zeros(0)
        self._goal = np.zeros((0, 2))
        self._start = np.zeros((0, 2))
        self._entry = np.zeros(0, np.int64)
        self._status = np.zeros(0, np.int64)  # PENDING, ACTIVE, DONE
        self._hist = np.zeros((0, th, 2))  # last T_h positions (pending: the entry history)
        self._hist_mask = np.zeros((0, th), bool)
        self._plan = np.zeros((0, tf, 2))  # the current segment
        self._plan_out = np.zeros((0, tf), bool)  # its raw point is off the image
        self._plan_pos = np.zeros(0, np.int64)  # next index into _plan (T_f: a new segment is needed)
        self._prev_state = np.zeros(0, np.int64)  # last behaviour state (B: none yet)
        self._armed = np.zeros(0, bool)
        self._best_remaining = np.zeros(0)
        self._last_progress = np.zeros(0, np.int64)  # external agents: frame of the last history entry
        self._max_life = np.zeros(0, np.int64)
        self._expected = np.zeros(0, np.int64)
        self._finishing = np.zeros(0, bool)
        self._external = np.zeros(0, bool)
        self._ext_vel = np.zeros((0, 2))
        self._params: dict[int, AgentParams] = {}
        self._rows: list[Rows] = []

    # ---------------------------------------------------------------- queries
    @property
    def frame(self) -> int:
        """The next frame to simulate."""
        return self._frame

    @property
    def n_active(self) -> int:
        """Crowd agents walking now (external agents are not counted)."""
        return int(((self._status == ACTIVE) & ~self._external).sum())

    @property
    def n_pending(self) -> int:
        """Agents added but not entered yet."""
        return int((self._status == PENDING).sum())

    def active(self) -> ActiveAgents:
        """The crowd agents walking now (status ``ACTIVE`` and id >= 0), in slot order."""
        s = np.flatnonzero((self._status == ACTIVE) & (self._ids >= 0))
        return ActiveAgents(ids=self._ids[s].copy(), positions=self._hist[s, -1].copy(), goals=self._goal[s].copy(),
                            paces=self._pace[s].copy(), types=self._types[s].copy())

    def slot_ids(self) -> np.ndarray[Any, Any]:
        """(S,) int64 ids of every slot still held: pending, walking, gone but not compacted yet
        (external agents: negative ids)."""
        return self._ids.copy()

    def agent_params(self, agent_id: int) -> AgentParams | None:
        """The :class:`AgentParams` an agent was added with (its ``agent_id`` set), or ``None``."""
        return self._params.get(int(agent_id))

    # ---------------------------------------------------------------- agents
    def add_agents(self, agents: Sequence[AgentParams], navmesh: NavMeshLike) -> list[int]:
        """Queue agents; each enters at frame ``round(start_time x fps)`` (or now, if that has passed).

        Agents without ``agent_id`` get fresh ids. Start points off the navmesh
        are projected onto it. The life-cycle rules are :attr:`rules`.

        Args:
            agents: The agents (absolute ``start_time`` in seconds, world metres).
            navmesh: The scene's :class:`crowdes.navmesh.NavMesh`.

        Returns:
            The agents' ids, in order.

        Raises:
            ValidationError: not an :class:`AgentParams`, or an id already in the simulation.
        """
        return self._add_agents(agents, navmesh, self.rules)

    def _add_agents(self, agents: Sequence[AgentParams], navmesh: NavMeshLike, r: RolloutRules) -> list[int]:
        if not agents:
            return []
        ids = self._claim_ids(agents)
        start = np.array([p.start for p in agents], np.float64)
        goal = np.array([p.end for p in agents], np.float64)
        pace = np.array([p.pace for p in agents], np.float64)
        inside = np.asarray(navmesh.contains(start), bool)
        if (~inside).any():
            start[~inside] = np.asarray(navmesh.nearest_walkable(start[~inside]), np.float64)
        fps = self.fps
        entry = np.maximum(np.rint(np.array([p.start_time for p in agents]) * fps).astype(np.int64), self._frame)
        entry = self._stagger_entries(start, entry, pace, r.min_separation)
        cnav = None
        if r.warm_start:  # one routing: the control points of the entry history and the path lengths
            cnav, plen = navmesh.control_points(start, goal, pace * self.nav_horizon_s, return_length=True)
        else:
            plen = navmesh.path_length(start, goal)
        plen = np.asarray(plen, np.float64)
        plen_f = np.where(np.isfinite(plen), plen, np.linalg.norm(goal - start, axis=1))
        life_s = np.clip(r.lifetime_factor * plen_f / pace, r.min_lifetime_s, r.max_lifetime_s)
        n, tf = len(agents), self.future
        hist, hist_mask = self._entry_history(start, pace, cnav)
        self._append({
            "_ids": ids, "_types": [int(p.agent_type) for p in agents], "_pace": pace, "_goal": goal,
            "_start": start, "_entry": entry, "_status": np.full(n, PENDING), "_hist": hist,
            "_hist_mask": hist_mask, "_plan": np.zeros((n, tf, 2)), "_plan_out": np.zeros((n, tf), bool),
            "_plan_pos": np.full(n, tf), "_prev_state": np.full(n, self.n_states),
            "_armed": np.linalg.norm(goal - start, axis=1) > r.goal_radius, "_best_remaining": plen_f,
            "_last_progress": entry, "_max_life": np.ceil(life_s * fps).astype(np.int64),
            "_expected": np.ceil(plen_f / pace * fps).astype(np.int64), "_finishing": np.zeros(n, bool),
            "_external": np.zeros(n, bool), "_ext_vel": np.zeros((n, 2)),
        })
        return ids

    def _stagger_entries(
        self, start: np.ndarray[Any, Any], entry: np.ndarray[Any, Any], pace: np.ndarray[Any, Any], sep: float
    ) -> np.ndarray[Any, Any]:
        """Entry frames of new agents, queued two abreast at a shared entry point (a door, not a burst).

        The separation rule pushes ``n`` agents entering at one point at the same frame up
        to ``(n - 1) x sep / 2`` metres apart in their first frame (100 agents: a 30 m line,
        then steps of 25 m/s). So an agent starting within ``sep`` (``min_separation``) of
        two or more earlier agents (already waiting, or added before it in this call) that
        enter within ``gap`` frames of it waits until at most one of them does, ``gap =
        ceil(sep x fps / pace)`` frames (the time to walk ``sep`` at its pace: 2 frames =
        0.4 s at 1.3 m/s and 5 fps). One pair at a point is split by the separation rule as
        before; spread-out agents (the emitter's; groups walk side by side) keep their frames.
        """
        wait = np.flatnonzero((self._status == PENDING) & ~self._external)
        if sep <= 0 or wait.size + entry.size < 3:
            return entry
        xy = np.concatenate([self._start[wait], start])  # the earlier agents first
        ent = np.concatenate([self._entry[wait], entry])
        gap = np.maximum(np.ceil(sep * self.fps / np.maximum(pace, 1e-9)), 1).astype(np.int64)
        k0 = wait.size
        for i in range(entry.size):
            j = k0 + i
            near = np.sort(ent[:j][((xy[:j] - xy[j]) ** 2).sum(axis=1) < sep * sep])
            if near.size < 2:
                continue
            e, g = ent[j], gap[i]
            cand = np.concatenate([[e], near[near + g > e] + g])  # the count drops only at these frames
            busy = np.searchsorted(near, cand + g, "left") - np.searchsorted(near, cand - g, "right")
            ent[j] = cand[np.flatnonzero(busy <= 1)[0]]  # the last candidate is always free
        out: np.ndarray[Any, Any] = ent[k0:]
        return out

    def _claim_ids(self, agents: Sequence[AgentParams]) -> list[int]:
        """The ids of new ``agents`` (fresh ones for those without); records their params."""
        used = set(self._ids.tolist())
        nxt = (max(used) + 1) if used else 0
        ids = []
        for p in agents:
            if not isinstance(p, AgentParams):
                raise ValidationError(f"agents must be AgentParams, got {type(p).__name__}")
            if p.agent_id is None:
                while nxt in used:
                    nxt += 1
                aid = nxt
            else:
                aid = int(p.agent_id)
                if aid in used:
                    raise ValidationError(f"agent id {aid} is already in the simulation")
            used.add(aid)
            ids.append(aid)
            self._params[aid] = p if p.agent_id == aid else p.model_copy(update={"agent_id": aid})
        return ids

    def _append(self, new: dict[str, Any]) -> None:
        """Append slots: ``new`` maps every slot field to its values for the new slots."""
        for name in _SLOT_FIELDS:
            a = getattr(self, name)
            setattr(self, name, np.concatenate([a, np.asarray(new[name], dtype=a.dtype)]))

    def _entry_history(
        self, start: np.ndarray[Any, Any], pace: np.ndarray[Any, Any], cnav: np.ndarray[Any, Any] | None
    ) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]]:
        """(n, T_h, 2) history and (n, T_h) mask an agent has when it enters.

        With ``warm_start`` (``cnav``: (n, 2) control points at the start) the agent
        arrives walking: a straight history at its pace towards its control point;
        else (``cnav`` None) one (masked-in) frame at its start.
        """
        th = self.history
        hist = np.repeat(start[:, None, :], th, axis=1)
        mask = np.zeros((start.shape[0], th), bool)
        mask[:, -1] = True
        if cnav is not None:
            d = np.asarray(cnav, np.float64) - start
            u = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
            back = np.arange(th - 1, -1, -1, dtype=np.float64)  # T_h-1 .. 0 steps before entering
            hist = start[:, None, :] - back[None, :, None] * (pace / self.fps)[:, None, None] * u[:, None, :]
            mask[:] = True
        return hist, mask

    def remove_agents(self, agent_ids: Sequence[int]) -> list[int]:
        """Mark crowd agents (ids >= 0, not gone) as gone now.

        Args:
            agent_ids: Agent ids (integers >= 0); a single integer is accepted too.

        Returns:
            The ids removed, in slot order; ids not in the simulation (or already
            gone) are left out.

        Raises:
            ValidationError: an id is not an integer >= 0 (booleans included).
        """
        if isinstance(agent_ids, (str, bytes)) or not isinstance(agent_ids, (int, np.integer, Iterable)):
            raise ValidationError(f"remove_agents takes agent ids (integers >= 0), got {type(agent_ids).__name__}")
        raw = [agent_ids] if isinstance(agent_ids, (int, np.integer)) else list(agent_ids)
        top = np.iinfo(np.int64).max
        bad = [i for i in raw if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer))
               or not 0 <= int(i) <= top]
        if bad:
            raise ValidationError(f"remove_agents takes agent ids (integers >= 0, up to 2**63 - 1), got {bad[:5]!r}")
        ids = np.asarray(raw, dtype=np.int64)
        sel = np.isin(self._ids, ids) & (self._ids >= 0) & (self._status != DONE)
        gone: list[int] = self._ids[sel].tolist()
        self._status[sel] = DONE
        return gone

    # ---------------------------------------------------------------- externals
    def set_external(self, positions: Any, velocities: Any = None) -> np.ndarray[Any, Any]:
        """Place external agents (a robot, a player...) that crowd agents treat as neighbours.

        External agents are seen by the network as neighbours (their past
        positions) and crowd agents keep ``min_separation`` from them, but they
        are never planned, pushed, projected onto the navmesh, emitted as rows
        or retired: each frame, external agent ``i`` is at
        ``positions[i] + velocities[i] x (frame - frame at this call) / fps``.
        Call again (e.g. every frame) to move them; a call with the same number
        of agents keeps their history, another number replaces them, and an
        empty array removes them. Their ids are ``-1, -2, ...``.

        Args:
            positions: (M, 2) world positions (metres) at :attr:`frame`.
            velocities: (M, 2) m/s, or ``None`` (standing).

        Returns:
            (M,) the external agents' ids.

        Raises:
            ValidationError: not finite (M, 2) arrays of the same shape, more than
                :data:`MAX_EXTERNAL` agents, a speed over :data:`MAX_EXTERNAL_SPEED`
                m/s, or a position more than 10 scene sizes outside the scene image.
        """
        p, v = external_arrays(positions, velocities)
        self._check_extent(p)
        m = p.shape[0]
        slots = np.flatnonzero(self._external & (self._status != DONE))
        if slots.size == m:
            order = np.argsort(-self._ids[slots], kind="stable")  # ids -1, -2, ... <- rows 0, 1, ...
            slots = slots[order]
            self._start[slots] = p
            self._ext_vel[slots] = v
            self._entry[slots] = self._frame
            return self._ids[slots].copy()
        if slots.size:
            self._status[slots] = DONE
            self.compact()
        if not m:
            return np.zeros(0, np.int64)
        return self._new_externals(p, v)

    def _check_extent(self, p: np.ndarray[Any, Any]) -> None:
        """External positions must lie within 10 scene sizes of the scene image (else a unit error)."""
        if not p.size:
            return
        px = np.asarray(self.scene.world_to_pixels(p), np.float64)
        m = 10.0 * max(float(self.scene.width), float(self.scene.height))
        hi = np.array([self.scene.width, self.scene.height], np.float64) + m
        far = ~((px >= -m) & (px <= hi)).all(axis=1)
        if far.any():
            k = int(np.flatnonzero(far)[0])
            raise ValidationError(f"external positions: {int(far.sum())} of {p.shape[0]} are more than 10 scene "
                                  f"sizes outside the scene (first: row {k}, {p[k].tolist()} m)")

    def _new_externals(self, p: np.ndarray[Any, Any], v: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
        """Append ``M`` external agents at ``p`` (M, 2) m moving at ``v`` (M, 2) m/s; returns their ids."""
        m = p.shape[0]
        used = set(self._ids.tolist())
        ids: list[int] = []
        nxt = -1
        while len(ids) < m:
            if nxt not in used:
                ids.append(nxt)
            nxt -= 1
        th, tf, f = self.history, self.future, self._frame
        self._append({
            "_ids": np.array(ids, np.int64), "_types": np.zeros(m, np.int64),
            "_pace": np.maximum(np.linalg.norm(v, axis=1), 0.1), "_goal": p.copy(), "_start": p.copy(),
            "_entry": np.full(m, f, np.int64), "_status": np.full(m, ACTIVE, np.int64),
            "_hist": np.zeros((m, th, 2)), "_hist_mask": np.zeros((m, th), bool),
            "_plan": np.zeros((m, tf, 2)), "_plan_out": np.zeros((m, tf), bool),
            "_plan_pos": np.zeros(m, np.int64), "_prev_state": np.full(m, self.n_states, np.int64),
            "_armed": np.zeros(m, bool), "_best_remaining": np.zeros(m),
            "_last_progress": np.full(m, f - 1, np.int64), "_max_life": np.full(m, _BIG, np.int64),
            "_expected": np.full(m, _BIG, np.int64), "_finishing": np.zeros(m, bool),
            "_external": np.ones(m, bool), "_ext_vel": v.copy(),
        })
        slots = np.flatnonzero(self._external & (self._status != DONE))
        # a past (frames frame - T_h .. frame - 1) consistent with the given velocity:
        # the network reads it as their motion; the next frame appends the current position
        back = np.arange(th, 0, -1, dtype=np.float64) / self.fps
        self._hist[slots] = p[:, None, :] - back[None, :, None] * v[:, None, :]
        self._hist_mask[slots] = True
        return self._ids[slots].copy()

    # ---------------------------------------------------------------- output
    def drain_rows(self) -> list[Rows]:
        """Return the emitted ``(agent_id, type, frame, x, y)`` chunks and clear them.

        Use with :meth:`compact` to keep a long rollout's memory flat; the
        drained chunks are what :meth:`to_scenario` would have assembled.
        """
        rows, self._rows = self._rows, []
        return rows

    def compact(self) -> int:
        """Drop the slots of agents that are gone (status ``DONE``) and their params.

        Returns:
            The number of slots removed. Emitted rows are kept.
        """
        keep = self._status != DONE
        n_gone = int((~keep).sum())
        if n_gone == 0:
            return 0
        for name in _SLOT_FIELDS:
            setattr(self, name, getattr(self, name)[keep])
        alive = set(self._ids.tolist())
        for k in [k for k in self._params if k not in alive]:
            del self._params[k]
        return n_gone

    def to_scenario(
        self,
        *,
        fps: float | None = None,
        rate: float = 5.0,
        smoothing_s: float = 0.0,
        navmesh: NavMeshLike | None = None,
    ) -> CrowdScenario:
        """The emitted tracks (world metres) at the simulation ``rate``, with the agents' params.

        Args:
            fps: Resample (linearly) to this rate; default: keep ``rate``.
            rate: The simulation rate (frames per second).
            smoothing_s: Gaussian smoothing of every track along time (sigma in
                seconds, at the simulation rate; :func:`crowdes.scenario.smooth_tracks`).
                It removes the jitter of segment joins and separation pushes.
            navmesh: Project smoothed points that fall off the walkable area
                back onto it.
        """
        if self._rows:
            cols = [np.concatenate([r[i] for r in self._rows]) for i in range(5)]
        else:
            cols = [np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0)]
        present = set(np.unique(cols[0]).tolist())
        sc = CrowdScenario.from_arrays(
            cols[0], cols[2], cols[3], cols[4], agent_type=cols[1], fps=rate, scene=self.scene.name,
            params={k: v for k, v in self._params.items() if k in present},
        )
        sc = smooth_tracks(sc, smoothing_s, navmesh=navmesh)
        return sc if fps is None else sc.resample(fps)
