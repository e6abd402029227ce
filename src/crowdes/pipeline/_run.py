"""One generation run: emitter, simulator, navmesh, scene, controls and generators together.

A :class:`GenerationRun` alternates the emitter and the simulator window by
window. It owns the run's ids, seeds and rollout state; the facade
(:meth:`CrowdES.generate`) and :class:`CrowdStream` drive it through its
methods only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from crowdes.emitter import CurrentCrowd, Emitter, PopulationState
from crowdes.errors import ValidationError
from crowdes.navmesh import NavMesh
from crowdes.params import AgentParams, Controls
from crowdes.pipeline._controls import ControlPolicy, group_members
from crowdes.scene import DEFAULT_WALKABLE_CLASSES, Scene, SemanticClass
from crowdes.simulator import RolloutRules, SimulationState, Simulator, StepResult

__all__ = ["GenerationRun", "RunSeeds", "TrackRows", "check_agent_ground"]

TrackRows = tuple[np.ndarray[Any, Any], np.ndarray[Any, Any], np.ndarray[Any, Any], np.ndarray[Any, Any],
                  np.ndarray[Any, Any]]
"""``(agent_id, agent_type, frame, x, y)`` columns of a chunk of rows."""


class RunSeeds:
    """The run's random generators, all derived from one seed.

    Args:
        seed: The call's seed (None: ``controls.seed``; both None: fresh entropy).
        controls: Controls whose ``seed`` / ``emitter_seed`` / ``simulator_seed`` may pin them.
    """

    def __init__(self, seed: int | None, controls: Controls) -> None:
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
            raise ValidationError(f"seed must be an integer >= 0 or None, got {seed!r}")
        base = controls.seed if seed is None else seed
        if base is None:
            base = int(np.random.SeedSequence().entropy) % (2**63)  # type: ignore[arg-type]
        ss = np.random.SeedSequence(int(base))
        e_seed, s_seed = (int(c.generate_state(1, np.uint64)[0] % (2**63)) for c in ss.spawn(2))
        e_seed = e_seed if controls.emitter_seed is None else int(controls.emitter_seed)
        s_seed = s_seed if controls.simulator_seed is None else int(controls.simulator_seed)
        self.emitter = torch.Generator().manual_seed(e_seed)
        self.simulator = torch.Generator().manual_seed(s_seed)
        self.controls = np.random.default_rng(e_seed)  # the controls' own draws follow the emitter seed


class GenerationRun:
    """State of one generation run, in internal frames (frame 0 = start of the warm-up window).

    Args:
        emitter: The crowd emitter.
        simulator: The crowd simulator (same fps).
        scene: The scene, with maps.
        navmesh: Its navmesh.
        controls: The user's controls.
        seed: Seed of all randomness (see :class:`RunSeeds`).
        keep_params: Keep every agent's :class:`AgentParams` for the output (finite runs).
        rules: The simulator rules of this run (default: the simulator's).
    """

    def __init__(self, emitter: Emitter, simulator: Simulator, scene: Scene, navmesh: NavMesh,
                 controls: Controls, *, seed: int | None, keep_params: bool,
                 rules: RolloutRules | None = None) -> None:
        self.emitter, self.simulator = emitter, simulator
        self.scene, self.nav = scene, navmesh
        self.w = int(emitter.config.window_frames)
        self.fps = float(simulator.config.fps)
        self.offset_s = self.w / self.fps  # output time 0 = end of the warm-up window
        self.rules = simulator.rules if rules is None else rules
        layout = emitter.layout(scene, navmesh=navmesh)
        self.seeds = RunSeeds(seed, controls)
        self.state: SimulationState = simulator.init_state(scene)
        self.keep_params = keep_params
        self.params: dict[int, AgentParams] = {}
        self._next_id = 0
        self._group_seq = 0  # run-unique group ids before the agents get theirs
        self.window = 0  # emitter windows done (0 = warm-up next)
        # the population rule's stream; its "feedback" integral scores each window by its mean crowd
        self.population = PopulationState()
        self._seen = [0, 0]  # crowd rows, frames simulated since the last emission
        self.policy = ControlPolicy(controls, scene=scene, navmesh=navmesh, layout=layout,
                                    pace_quantiles=emitter.stats.pace_quantiles, rng=self.seeds.controls)
        self.reserved: set[int] = set()
        if controls.agents:
            check_agent_ground(scene, controls.agents, "Controls.agents")
            controls.validate_agents(navmesh)
            reserved = {a.agent_id for a in controls.agents if a.agent_id is not None}
            if len(reserved) != sum(a.agent_id is not None for a in controls.agents):
                raise ValidationError("Controls.agents: agent ids must be unique")
            if any(i < 0 for i in reserved):
                raise ValidationError("Controls.agents: agent ids must be >= 0")
            self.reserved = reserved
            self.add([self.to_internal(a) for a in controls.agents])

    # ---------------------------------------------------------------- ids, time
    @property
    def frame(self) -> int:
        """Next internal frame to simulate."""
        return self.state.frame

    def _fresh_id(self) -> int:
        while self._next_id in self.reserved:
            self.reserved.discard(self._next_id)  # passed: never handed out again (bounded set)
            self._next_id += 1
        i = self._next_id
        self._next_id += 1
        return i

    def reserve(self, ids: list[int]) -> None:
        """Ids given by the caller (``CrowdStream.add_agents``): fresh ids skip them from now on."""
        self.reserved.update(int(i) for i in ids if int(i) >= self._next_id)

    def to_internal(self, a: AgentParams) -> AgentParams:
        """``a`` in internal time, with an id (a fresh one if it has none)."""
        aid = a.agent_id if a.agent_id is not None else self._fresh_id()
        return a.model_copy(update={"start_time": a.start_time + self.offset_s, "agent_id": aid})

    def add(self, agents: list[AgentParams]) -> None:
        """Queue agents (internal time, with ids) in the rollout."""
        if not agents:
            return
        self.state.add_agents(agents, self.nav)
        if self.keep_params:
            for a in agents:
                assert a.agent_id is not None
                self.params[a.agent_id] = a

    # ---------------------------------------------------------------- emission
    def emit_window(self) -> None:
        """Emit the agents of the next window, apply the controls and queue them."""
        start = self.window * self.w  # internal frame (the warm-up window is internal 0..w-1)
        warm = self.window == 0
        t_out = max(start / self.fps - self.offset_s, 0.0)
        layout = self.policy.population_layout(t_out)
        now = self.state.active()
        crowd = CurrentCrowd(now.positions, goals=now.goals, paces=now.paces)
        gsp = self.policy.controls.group_size_probs
        rows, frames = self._seen
        self.population.observed = rows / frames if frames else None
        self._seen = [0, 0]
        new = self._unique_groups(self.emitter.emit(self.scene, layout, crowd, start, self.w,
                                                    generator=self.seeds.emitter, warmup=warm,
                                                    group_size_probs=gsp, population_state=self.population))
        if len(new) >= int(self.emitter.config.max_agents) and self.policy.fixed_target(t_out):
            new.extend(self._emit_rest(layout, crowd, new, start, warm))
        new = self.policy.apply(new)
        lo, hi = start / self.fps, (start + self.w - 1) / self.fps
        # ids are the run's (always fresh); the hook may move times: keep them inside this window
        agents = [a.model_copy(update={"start_time": min(max(a.start_time, lo), hi), "agent_id": self._fresh_id()})
                  for a in new]
        self.add(_leader_group_ids(agents))
        self.window += 1

    def _emit_rest(self, layout: Any, crowd: CurrentCrowd, new: list[AgentParams], start: int,
                   warm: bool) -> list[AgentParams]:
        """A fixed/scheduled target above the emitter's per-call padding: the rest in further calls,
        each conditioned on the agents already placed."""
        cap = int(self.emitter.config.max_agents)
        target = float(np.argmax(layout.population_probs))
        if warm:
            target = math.ceil(target / 2)
        left = int(target) - crowd.n_staying(self.nav, self.w / self.fps) - len(new)
        out: list[AgentParams] = []
        while left > 0:
            placed = np.concatenate([crowd.positions, np.array([a.start for a in new + out], np.float64)])
            more = self.emitter.emit(self.scene, layout, placed, start, self.w, generator=self.seeds.emitter,
                                     n_agents=min(left, cap), group_size_probs=self.policy.controls.group_size_probs)
            if not more:
                break
            out.extend(self._unique_groups(more))
            left -= len(more)
        return out

    def _unique_groups(self, agents: list[AgentParams]) -> list[AgentParams]:
        """The emitter's per-call group indices -> ids unique within this run."""
        local = sorted({a.group_id for a in agents if a.group_id is not None})
        if not local:
            return agents
        base = self._group_seq
        self._group_seq += len(local)
        remap = {g: base + k for k, g in enumerate(local)}
        return [a if a.group_id is None else a.model_copy(update={"group_id": remap[a.group_id]}) for a in agents]

    # ---------------------------------------------------------------- simulation
    def step(self, n_frames: int) -> StepResult:
        """Simulate ``n_frames`` frames with this run's rules."""
        res = self.simulator.step(self.state, self.nav, generator=self.seeds.simulator, n_frames=n_frames,
                                  rules=self.rules)
        if res.rows is not None:
            self._seen[0] += int(np.sum(res.rows[0] >= 0))  # crowd rows (external agents: ids < 0)
        self._seen[1] += int(n_frames)
        return res

    def take_rows(self) -> list[TrackRows]:
        """This run's new rows in output frames (the warm-up window dropped), handed out once."""
        out: list[TrackRows] = []
        for ids, types, fr, x, y in self.state.drain_rows():
            if fr.size and fr[0] < self.w:
                continue  # warm-up window
            keep = ids >= 0  # crowd agents only (external agents emit no rows; ids < 0 are theirs)
            out.append((ids[keep], types[keep], fr[keep] - self.w, x[keep], y[keep]))
        return out

    def compact(self) -> None:
        """Drop the slots of agents that are gone (flat memory over time)."""
        self.state.compact()

    def warm_up(self) -> None:
        """Emit and simulate the warm-up window, whose rows are discarded."""
        with torch.inference_mode():
            self.emit_window()
            self.step(self.w)
        self.take_rows()
        self.compact()


def _leader_group_ids(agents: list[AgentParams]) -> list[AgentParams]:
    """Group ids -> the agent_id of each group's first member; a group left with one member
    (e.g. after ``on_emit``) is no group."""
    out = [a if a.group_id is None else a.model_copy(update={"group_id": None}) for a in agents]
    for m in group_members(agents):
        lead = agents[m[0]].agent_id
        for i in m:
            out[i] = agents[i].model_copy(update={"group_id": lead})
    return out


def check_agent_ground(scene: Scene, agents: Sequence[AgentParams], label: str) -> None:
    """A specific error for a user's agent placed on a class of ground the crowd does not walk on.

    The emitter's learned class preference (``EmitterConfig.class_walk_ratio`` / ``class_min_ratio``)
    can leave, for example, grass out of a scene's ``walkable_classes``; a start or end there is
    then off the walkable area, and the message says why and how to allow it.

    Raises:
        ValidationError: naming the agent, the point and its class.
    """
    if not agents or scene.semantic is None or not scene.semantics_known:
        return
    kept = {int(c) for c in scene.walkable_classes}
    dropped = {int(c) for c in DEFAULT_WALKABLE_CLASSES} - kept
    if not dropped:
        return
    for i, a in enumerate(agents):
        for what, p in (("start", a.start), ("end", a.end)):
            px = scene.world_to_pixels(np.asarray([p], np.float64))[0]
            col, row = int(np.rint(px[0])), int(np.rint(px[1]))
            if 0 <= col < scene.width and 0 <= row < scene.height and int(scene.semantic[row, col]) in dropped:
                cls = SemanticClass(int(scene.semantic[row, col])).name.lower()
                raise ValidationError(
                    f"{label}[{i}]: {what} {tuple(p)} (m) is on {cls}, which this model's crowd does not walk on "
                    "(learned from recordings: EmitterConfig.class_walk_ratio); place it on a path, or set "
                    "model.emitter.config.class_min_ratio = 0 to walk on every walkable class"
                )
