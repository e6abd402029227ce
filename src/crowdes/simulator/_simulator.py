"""``Simulator``: the learned behaviour-state-switching crowd rollout on a navmesh.

Every agent walks in *segments* of ``T_f`` frames (5 fps by default). When an
agent needs a new segment - on appearing, and every ``T_f`` frames after - the
network reads its last ``T_h`` positions, its neighbours' last ``T_h``
positions (the past only), its parameters, the local map and the navmesh
control point ``c_nav`` (``pace x nav_horizon_s`` metres along the shortest
path to its goal), predicts ``p(b_f | b_h, C_s)``, a behaviour state is drawn
from the Markov chain

    p = (1 - stickiness) * softmax(logits / temperature) + stickiness * onehot(b_h)

(``stickiness = 0`` for an agent's first segment, which has no ``b_h``) and the
decoder produces the segment. All agents needing a segment at the same frame
are predicted in one batch. Agents enter at their own frame (no waiting for a
step boundary): each agent has its own phase, so one :meth:`Simulator.step`
(``T_f`` frames) may run the network on a few batches. With
``RolloutRules.phase_align`` everyone replans at multiples of ``T_f`` and agents
entering in between are planned ahead (in the batch of the multiple of ``T_f``
before, or of the first frame after they were added).

Rules (:class:`RolloutRules`): positions are projected onto the navmesh
(``nearest_walkable``, no pixel snapping) after pushing apart agents closer
than ``min_separation`` (0.3 m); an agent leaves when it comes within
``goal_radius`` of its goal, passes by it (closest approach on its last step
within ``goal_radius``, or moving away from it again within ``pass_radius``) - once
it has been farther than that or has walked its expected travel time
(path length / pace) - or when its
raw predicted position leaves the scene image; it is removed when it made less
than ``stall_distance`` metres of progress along its path during ``stall_s``
seconds, or when it outlives ``max(min_lifetime_s, lifetime_factor x path
length / pace)`` (capped at ``max_lifetime_s``): no agent lives forever.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crowdes.models.simulator_net import SimBatch, SimulatorNet, SimulatorNetConfig, agent_features
from crowdes.params import AgentParams
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene
from crowdes.simulator._exits import leaves_image, recheck_exits
from crowdes.simulator._features import (
    AgentFrames,
    agent_frames,
    gather_neighbours,
    scene_maps,
    straight_control_points,
    to_local,
    to_world,
)
from crowdes.simulator._fitted import FittedOutput
from crowdes.simulator._kernels import (
    ACTIVE,
    DONE,
    PENDING,
    advance_kernel,
    rules_kernel,
    separate_kernel,
)
from crowdes.simulator._neighbours import tracks_ahead
from crowdes.simulator._rules import NavMeshLike, RolloutRules
from crowdes.simulator._state import Rows, SimulationState, StepResult

__all__ = ["Simulator"]

_PENDING, _ACTIVE, _DONE = PENDING, ACTIVE, DONE


class Simulator(FittedOutput):
    """The learned crowd simulator (orchestration around :class:`SimulatorNet`).

    Args:
        net: A trained :class:`SimulatorNet` (its config holds T_h, T_f, B,
            the navigation horizon and fps; its buffers hold the state centres).
        rules: Default :class:`RolloutRules` (sampling and life cycle) of
            :meth:`init_state`, :meth:`add_agents` and :meth:`step`; a call's
            ``rules=`` overrides them for that call only.

    Example:
        >>> from crowdes.models.simulator_net import SimulatorNet, SimulatorNetConfig
        >>> sim = Simulator(SimulatorNet(SimulatorNetConfig(hidden=16)), rules=RolloutRules(stickiness=0.0))
        >>> sim.rules.stickiness, sim.config.future
        (0.0, 20)
    """

    def __init__(self, net: SimulatorNet, *, rules: RolloutRules | None = None) -> None:
        self.net = net.eval()
        self.rules = rules or RolloutRules()
        self.meta: dict[str, Any] = {}

    # ------------------------------------------------------------ checkpoints
    @property
    def config(self) -> SimulatorNetConfig:
        """The network / geometry configuration."""
        return self.net.config

    @property
    def device(self) -> torch.device:
        anchors: torch.Tensor = self.net.anchors  # type: ignore[assignment]
        return anchors.device  # a buffer moves with the weights; next(parameters()) cost ~30 us a call

    @classmethod
    def from_pretrained(
        cls, directory: str | Path, *, device: str | torch.device = "cpu", rules: RolloutRules | None = None
    ) -> Simulator:
        """Load a checkpoint directory (``config.json`` + ``weights.pt``)."""
        net, meta = SimulatorNet.from_pretrained(directory, map_location=device)
        sim = cls(net, rules=rules)
        sim.meta = meta
        fitted = sim.crowd_smoothing.get("default")
        if rules is None and fitted is not None:
            # the pipeline's fitted smoothing (crowdes train smoothing), when the checkpoint has one
            sim.rules = RolloutRules(smoothing_s=fitted)
        return sim

    def save_pretrained(self, directory: str | Path, *, extra: dict[str, Any] | None = None) -> None:
        """Write the checkpoint (``config.json`` with version and config, ``weights.pt``).

        What :attr:`meta` holds besides the network config (the training summary, the fitted
        ``output_smoothing`` and ``crowd_smoothing`` tables) is kept unless ``extra`` replaces it.
        """
        keep = {k: v for k, v in self.meta.items() if k not in ("kind", "config")}
        self.net.save_pretrained(directory, extra={**keep, **(extra or {})})

    def to(self, device: str | torch.device) -> Simulator:
        """Move the network to ``device`` (returns self)."""
        self.net.to(device)
        return self

    # ------------------------------------------------------------ rollout API
    def init_state(
        self, scene: Scene, *, population: Any = None, start_frame: int = 0, rules: RolloutRules | None = None
    ) -> SimulationState:
        """An empty rollout for ``scene`` (which must carry a walkable mask).

        Args:
            scene: The scene.
            population: Optional (H, W) population map in [0, 1] (a map channel).
            start_frame: The first frame to simulate.
            rules: Life-cycle rules of :meth:`SimulationState.add_agents` (default :attr:`rules`).
        """
        c = self.config
        return SimulationState(
            scene, scene_maps(scene, population=population), c.history, c.future, c.n_states,
            frame=int(start_frame), fps=c.fps, nav_horizon_s=c.nav_horizon_s, rules=self.rules if rules is None else rules,
        )

    def add_agents(self, state: SimulationState, agents: Sequence[AgentParams], navmesh: NavMeshLike) -> list[int]:
        """:meth:`SimulationState.add_agents` with this simulator's :attr:`rules`; returns the agents' ids."""
        return state._add_agents(agents, navmesh, self.rules)

    def set_external(self, state: SimulationState, positions: Any, velocities: Any = None) -> np.ndarray[Any, Any]:
        """:meth:`SimulationState.set_external`: place external agents; returns their (M,) ids."""
        return state.set_external(positions, velocities)

    def step(
        self,
        state: SimulationState,
        navmesh: NavMeshLike,
        *,
        generator: torch.Generator | None = None,
        n_frames: int | None = None,
        rules: RolloutRules | None = None,
    ) -> StepResult:
        """Advance the rollout by ``n_frames`` frames (default T_f), batching network calls per frame.

        Args:
            state: The rollout (from :meth:`init_state`).
            navmesh: The scene's :class:`crowdes.navmesh.NavMesh`.
            generator: torch RNG of the state sampling.
            n_frames: Frames to simulate.
            rules: Rules of this call (default :attr:`rules`); never stored, so runs
                with different rules may share one simulator.

        Returns:
            The :class:`StepResult`: the step's rows (also queued for
            :meth:`SimulationState.drain_rows`, as one chunk, frame by frame) and the
            crowd agents that arrived and departed in it.
        """
        st = state
        n = self.config.future if n_frames is None else int(n_frames)
        r = self.rules if rules is None else rules
        ids0, status0 = st._ids.copy(), st._status.copy()  # no slot is added or dropped during a step
        out_i = np.empty((n * st._ids.size, 3), np.int64)  # id, type, frame
        out_f = np.empty((n * st._ids.size, 2))  # x, y
        agent_ints = np.stack([st._ids, st._types, st._entry, st._expected, st._max_life], axis=1)
        consts = np.array([self.config.fps, r.goal_radius, r.pass_radius])
        n_rows = 0
        for _ in range(n):
            n_rows = self._frame(st, navmesh, generator, (out_i, out_f, n_rows, agent_ints, consts), r)
        chunk: Rows | None = None
        if n_rows:
            chunk = (out_i[:n_rows, 0].copy(), out_i[:n_rows, 1].copy(), out_i[:n_rows, 2].copy(),
                     out_f[:n_rows, 0].copy(), out_f[:n_rows, 1].copy())
            st._rows.append(chunk)
        crowd = ids0 >= 0
        came = crowd & (status0 == PENDING) & (st._status != PENDING) & (st._entry < st.frame)
        went = crowd & (status0 != DONE) & (st._status == DONE)
        return StepResult(rows=chunk, arrived=ids0[came], arrival_frames=st._entry[came].copy(), departed=ids0[went])

    def simulate(
        self,
        agents: Sequence[AgentParams],
        scene: Scene,
        navmesh: NavMeshLike,
        *,
        n_frames: int,
        generator: torch.Generator | None = None,
        population: Any = None,
        fps: float | None = None,
        annotation: str | None = None,
    ) -> CrowdScenario:
        """Roll ``agents`` out over frames ``0 .. n_frames - 1`` (at the simulator's fps).

        Args:
            agents: Agents with absolute ``start_time`` (seconds).
            scene: Scene with a walkable mask (and optionally semantics).
            navmesh: :class:`crowdes.navmesh.NavMesh` of the scene.
            n_frames: Frames to simulate at ``self.config.fps``.
            generator: torch RNG for the state sampling.
            population: Optional (H, W) population map in [0, 1].
            fps: Resample the result to this rate (linear); default: keep 5 fps.
            annotation: Annotation kind of the ground truth the output is meant to
                resemble (``"obsmat"``, ``"spline"``; see :func:`annotation_kind`):
                picks the output smoothing fitted for it (:meth:`smoothing_for`).
        """
        smooth = self.smoothing_for(annotation)
        st = self.init_state(scene, population=population)
        self.add_agents(st, agents, navmesh)
        self.step(st, navmesh, generator=generator, n_frames=n_frames)
        return st.to_scenario(fps=fps, rate=self.config.fps, smoothing_s=smooth, navmesh=navmesh)

    # ------------------------------------------------------------ internals
    def _frame(
        self, st: SimulationState, nav: NavMeshLike, gen: torch.Generator | None, rows: tuple[Any, ...],
        r: RolloutRules,
    ) -> int:
        """Simulate frame ``st.frame`` under rules ``r``; ``rows``: the step's row buffers, row count and
        per-step constants.

        Returns the new row count.
        """
        f = st.frame
        tf = st.future
        out_i, out_f, n_rows, agent_ints, consts = rows
        ext = np.flatnonzero(st._external & (st._status == _ACTIVE)) if st._external.any() else np.zeros(0, np.int64)
        if ext.size:  # external agents move on their own line; they only show up as neighbours
            mv = ext[st._last_progress[ext] < f]  # last_progress: frame of an external's last history entry
            pos = st._start[mv] + st._ext_vel[mv] * ((f - st._entry[mv]) / self.config.fps)[:, None]
            st._hist[mv] = np.concatenate([st._hist[mv, 1:], pos[:, None]], axis=1)
            st._last_progress[mv] = f
        # phase-aligned: agents entering before the next multiple of T_f get their first segment
        # now, in the batch of this frame (planned as at their entry frame), instead of one
        # network call per entry frame
        nxt = f - f % tf + tf if r.phase_align else f + 1
        if r.exit_through_openings:
            recheck_exits(st)
        # 1) agents in the middle of a segment take its next point, 2) new agents enter
        act, n_ahead = advance_kernel(f, nxt, st._status, st._external, st._finishing, st._entry, st._plan,
                                       st._plan_out, st._plan_pos, st._hist, st._hist_mask)
        n_need = 0
        if act.size:
            # minimum separation, then projection onto the walkable area; 3) arrival, lifetime
            p = separate_kernel(st._hist[act, -1], st._hist[ext, -1], float(r.min_separation))
            p = np.asarray(nav.nearest_walkable(p), np.float64)  # points on the mesh stay as they are
            n_rows, n_need = rules_kernel(
                f, act, p, st._hist, st._hist_mask, st._plan, st._plan_out, st._plan_pos, st._status, st._finishing,
                st._armed, st._goal, agent_ints, st._pace, consts, bool(r.finish_at_goal), out_i, out_f, n_rows,
            )
        if n_need or n_ahead:
            self._replan(st, nav, gen, nxt, r)
        st._frame = f + 1
        return int(n_rows)

    def _replan(
        self, st: SimulationState, nav: NavMeshLike, gen: torch.Generator | None, nxt: int, r: RolloutRules
    ) -> None:
        """4) New segments, in one batch, for the walking agents that need one and the pending
        agents entering before frame ``nxt`` (stall and unstick rules first; rules ``r``)."""
        f = st.frame
        tf = st.future
        w = np.flatnonzero((st._status == _ACTIVE) & (st._plan_pos >= tf) & ~st._finishing & ~st._external)
        ahead = np.flatnonzero((st._status == _PENDING) & (st._plan_pos >= tf) & (st._entry < nxt))
        need = np.concatenate([w, ahead])
        if not need.size:
            return
        # one routing gives the control points and the remaining path lengths of the stall rule
        cnav, rem = nav.control_points(
            st._hist[need, -1], st._goal[need], st._pace[need] * self.config.nav_horizon_s, return_length=True
        )
        if not self.config.navmesh_guidance:  # the ablation: towards the goal in a straight line
            cnav = straight_control_points(st._hist[need, -1], st._goal[need],
                                           st._pace[need] * self.config.nav_horizon_s)
        go = np.ones(need.size, bool)  # not removed by the stall rule
        stuck = None
        if w.size:
            rem = np.asarray(rem[: w.size], np.float64)
            better = rem < st._best_remaining[w] - r.stall_distance
            st._best_remaining[w] = np.where(better, rem, st._best_remaining[w])
            st._last_progress[w] = np.where(better, f, st._last_progress[w])
            waited = f - st._last_progress[w]
            stalled = waited > r.stall_s * self.config.fps
            st._status[w[stalled]] = _DONE
            go[: w.size] = ~stalled
            if r.unstick_s > 0:
                stuck = np.zeros(need.size, bool)
                stuck[: w.size] = waited >= r.unstick_s * self.config.fps
                stuck = stuck[go]
        need = need[go]
        if need.size:
            self._plan(st, need, np.asarray(cnav, np.float64)[go], gen, stuck=stuck, rules=r)
            if r.phase_align:
                # keep the first k points of a segment started off-phase (an agent entering),
                # shifted to the end of the plan: it replans with everyone at the next multiple
                # of T_f, in one batch (~T_f / 2 times fewer network calls)
                begins = np.where(st._status[need] == _PENDING, st._entry[need], f)
                for keep in sorted(set((nxt - begins[begins > nxt - tf]).tolist())):
                    rows = need[nxt - begins == keep]
                    st._plan[rows, tf - keep :] = st._plan[rows, :keep].copy()
                    st._plan_out[rows, tf - keep :] = st._plan_out[rows, :keep].copy()
                    st._plan_pos[rows] = tf - keep

    def _walking_states(self) -> torch.Tensor:
        """(B,) bool: states whose anchor makes at least half-pace progress towards c_nav."""
        ws: torch.Tensor | None = getattr(self, "_walking_cache", None)
        if ws is None or ws.device != self.device:
            anchors: torch.Tensor = self.net.anchors  # type: ignore[assignment]
            # anchors are in units of the control distance pace x nav_horizon_s: walking at the pace
            # for T_f frames ends at x = T_f / (fps x nav_horizon_s)
            full = self.config.future / (self.config.fps * self.config.nav_horizon_s)
            ws = anchors[:, -1, 0] >= 0.5 * full
            if not bool(ws.any()):
                ws = torch.ones_like(ws)
            self._walking_cache = ws
        return ws

    def _neighbour_tracks(
        self, st: SimulationState, idx: np.ndarray[Any, Any], pos: np.ndarray[Any, Any]
    ) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]]:
        """(n, K, T_h, 2) world past of the K nearest neighbours of agents ``idx`` at ``pos``, and its mask.

        A pending agent (planned ahead) sees its neighbours as they will be at its
        entry frame, as far as that is known now (:meth:`_tracks_ahead`).
        """
        c = self.config
        k, th = c.n_neighbours, c.history
        npos = np.zeros((idx.size, k, th, 2))
        nmask = np.zeros((idx.size, k, th), bool)
        if k == 0:
            return npos, nmask
        at = np.where(st._status[idx] == _PENDING, st._entry[idx], st.frame)
        ahead = None
        for e in sorted(set(at.tolist())):  # np.unique costs ~5x more at these sizes
            rows = np.flatnonzero(at == e)
            if e == st.frame:
                cand = np.flatnonzero(st._status == _ACTIVE)
                c_xy, c_mask = st._hist[cand], st._hist_mask[cand]
            else:
                if ahead is None:
                    ahead = self._tracks_ahead(st, int(at.max()) - st.frame)
                slots, xy, mask, alive = ahead
                d = e - st.frame
                here = alive[:, d]
                cand = slots[here]
                c_xy, c_mask = xy[here, d : d + th], mask[here, d : d + th]
            if cand.size == 0:
                continue
            nb = gather_neighbours(pos[rows], st._ids[idx[rows]], c_xy[:, -1], st._ids[cand], k=k, radius=c.neighbour_radius)
            sel = np.maximum(nb, 0)  # (rows, K)
            npos[rows] = c_xy[sel]
            nmask[rows] = c_mask[sel] & (nb >= 0)[:, :, None]
        return npos, nmask

    def _tracks_ahead(self, st: SimulationState, n: int) -> tuple[np.ndarray[Any, Any], ...]:
        """:func:`tracks_ahead` of ``st`` over the next ``n`` frames (slots, xy, mask, alive)."""
        return tracks_ahead(st, n)

    @torch.inference_mode()
    def _plan(
        self, st: SimulationState, idx: np.ndarray[Any, Any], cnav: np.ndarray[Any, Any],
        gen: torch.Generator | None, *, stuck: np.ndarray[Any, Any] | None = None,
        rules: RolloutRules | None = None,
    ) -> None:
        """A new segment (plan, plan_out, plan_pos = 0, prev_state) for agents ``idx``, one batch.

        Walking agents start it from their current position; pending agents
        (planned ahead) from their entry history, seeing their neighbours as they
        will be at their entry frame. ``cnav`` (len(idx), 2): their navigation
        control points. ``stuck`` (len(idx),): sample only walking states.
        ``rules``: default :attr:`rules`.
        """
        c = self.config
        r = self.rules if rules is None else rules
        batch, fr = self._batch(st, idx, cnav)
        ctx = self.net.encode(batch)
        logits = self.net.transition_logits(ctx, batch.prev_state)
        prob = self._state_probs(logits, batch.prev_state, stuck, r)
        # sample on the CPU so that one CPU generator drives any device
        state = torch.multinomial(prob.cpu(), 1, generator=gen).squeeze(1).to(self.device)
        fut = self.net.decode(ctx, state, batch.scale).double().cpu().numpy()
        if r.pace_control > 0:
            # the network under-reads paces far from its training data: pull the speed of
            # walking segments (> half the pace) towards the pace; standing segments stay
            pace = st._pace[idx]
            steps = np.diff(np.concatenate([np.zeros((fut.shape[0], 1, 2)), fut], axis=1), axis=1)
            v = np.linalg.norm(steps, axis=-1).mean(axis=1) * c.fps
            lim = 1.0 + r.pace_control
            gain = np.where(v > 0.5 * pace, np.clip(pace / np.maximum(v, 1e-9), 1.0 / lim, lim), 1.0)
            fut = fut * gain[:, None, None]
        world = to_world(fut, fr)  # (n, T_f, 2)
        flat = world.reshape(-1, 2)
        px = st.scene.world_to_pixels(flat)
        out = leaves_image(st.scene, px, through_openings=bool(r.exit_through_openings))
        st._plan[idx] = world  # projected onto the navmesh frame by frame (_frame)
        st._plan_out[idx] = out.reshape(idx.size, c.future)
        st._plan_pos[idx] = 0
        st._prev_state[idx] = state.cpu().numpy()

    def _batch(
        self, st: SimulationState, idx: np.ndarray[Any, Any], cnav: np.ndarray[Any, Any]
    ) -> tuple[SimBatch, AgentFrames]:
        """The network input of agents ``idx`` (control points ``cnav`` (n, 2)) and their agent frames."""
        c = self.config
        th = c.history
        pos = st._hist[idx, -1]
        goal = st._goal[idx]
        hm = st._hist_mask[idx]
        has_prev = hm[:, -2] if th >= 2 else np.zeros(idx.size, bool)
        motion = np.where(has_prev[:, None], pos - st._hist[idx, -2 if th >= 2 else -1], goal - pos)
        fr = agent_frames(pos, cnav, motion)
        npos, nmask = self._neighbour_tracks(st, idx, pos)
        # the agent's history, its goal and its neighbours' tracks to the agent frame in one call
        loc = to_local(np.concatenate([st._hist[idx], goal[:, None, :], npos.reshape(idx.size, -1, 2)], axis=1), fr)
        hist, goal_local = loc[:, :th], loc[:, th]
        agent = agent_features(st._types[idx], st._pace[idx], fr.scale, goal_local)
        nbr = np.where(nmask[..., None], loc[:, th + 1 :].reshape(npos.shape), 0.0)
        maps = st.maps.crops(fr, grid=c.map_grid, extent=c.map_extent)
        batch = SimBatch.from_numpy(
            {"hist": hist, "hist_mask": hm, "nbr": nbr, "nbr_mask": nmask, "agent": agent, "maps": maps,
             "scale": fr.scale, "prev_state": st._prev_state[idx]}, self.device,
        )
        return batch, fr

    def _state_probs(
        self, logits: torch.Tensor, prev: torch.Tensor, stuck: np.ndarray[Any, Any] | None, r: RolloutRules
    ) -> torch.Tensor:
        """(n, B) float64 behaviour-state distribution: tempered softmax, Markov stickiness, unstick mask."""
        b = self.config.n_states
        prob = torch.softmax(logits.double() / r.temperature, dim=-1)
        known = prev < b
        if r.stickiness > 0 and bool(known.any()):
            onehot = torch.nn.functional.one_hot(prev.clamp(max=b - 1), b).double()
            mix = (1 - r.stickiness) * prob + r.stickiness * onehot
            prob = torch.where(known[:, None], mix, prob)
        if not self.config.state_switching:  # the ablation: an agent keeps its first state
            return torch.where(known[:, None], torch.nn.functional.one_hot(prev.clamp(max=b - 1), b).double(), prob)
        if stuck is not None and stuck.any():
            # an agent that has not progressed for unstick_s walks on (a person who stood still
            # that long while having somewhere to go); the stall rule removes it if it still cannot
            walk = self._walking_states().to(prob.device)
            st_mask = torch.as_tensor(stuck, dtype=torch.bool, device=prob.device)[:, None] & ~walk[None, :]
            prob = prob.masked_fill(st_mask, 0.0)
            prob = prob / prob.sum(dim=-1, keepdim=True).clamp_min(1e-300)
        return prob
