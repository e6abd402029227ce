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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numba as nb
import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from crowdes.errors import ValidationError
from crowdes.models._sim_geometry import (
    SceneMaps,
    agent_frames,
    gather_neighbours,
    to_local,
    to_world,
    track_pace,
)
from crowdes.models.simulator_net import SimBatch, SimulatorNet, SimulatorNetConfig, agent_features
from crowdes.params import AgentParams
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene

__all__ = [
    "ACTIVE",
    "ANNOTATION_KINDS",
    "DONE",
    "PENDING",
    "RolloutRules",
    "SimulationState",
    "Simulator",
    "agent_params_from_tracks",
    "annotation_kind",
    "scene_maps",
]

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
    def contains(self, points: Any) -> Any: ...
    def nearest_walkable(self, points: Any) -> Any: ...
    def control_points(self, positions: Any, goals: Any, distance: Any, *, return_length: bool = False) -> Any: ...
    def path_length(self, starts: Any, goals: Any) -> Any: ...


class RolloutRules(BaseModel):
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


def scene_maps(scene: Scene, *, population: Any = None) -> SceneMaps:
    """:class:`SceneMaps` of a scene with maps (``population``: optional (H, W) map in [0, 1])."""
    if scene.walkable is None:
        raise ValidationError("the scene has no walkable mask; build it with Scene.from_semantic/from_walkable")
    return SceneMaps(
        scene.walkable, semantic=scene.semantic, semantics_known=bool(scene.semantics_known),
        inverse_homography=scene.inverse_homography, population=population,
    )


def agent_params_from_tracks(tracks: CrowdScenario) -> dict[int, AgentParams]:
    """Ground-truth :class:`AgentParams` of every track (world metres).

    type from the track, pace = mean speed over steps faster than 0.1 m/s,
    start_time = first frame / fps, start = first position, end = last position.
    """
    if tracks.coords != "world":
        raise ValidationError("agent_params_from_tracks needs world-metre tracks")
    out: dict[int, AgentParams] = {}
    for tr in tracks.agents():
        out[tr.agent_id] = AgentParams(
            agent_type=tr.agent_type, pace=track_pace(tr.xy, tracks.fps),
            start_time=float(tr.frames[0]) / tracks.fps,
            start=(float(tr.xy[0, 0]), float(tr.xy[0, 1])), end=(float(tr.xy[-1, 0]), float(tr.xy[-1, 1])),
            agent_id=tr.agent_id,
        )
    return out


_PENDING, _ACTIVE, _DONE = 0, 1, 2
PENDING, ACTIVE, DONE = _PENDING, _ACTIVE, _DONE
"""Public names of the :attr:`SimulationState.status` codes."""

_SLOT_FIELDS = (
    "ids", "types", "pace", "goal", "start", "entry", "status", "hist", "hist_mask", "plan", "plan_out",
    "plan_pos", "prev_state", "armed", "best_remaining", "last_progress", "max_life", "expected", "finishing",
    "external", "ext_vel",
)


@dataclass
class SimulationState:
    """Everything a rollout carries between steps (one scene).

    Attributes:
        scene: The scene (image extent, homography).
        maps: Rasters sampled into the network's map crops.
        frame: The next frame to simulate.
        ids, types, pace, goal, entry: per agent slot (id, type, m/s, (2,) m, frame).
        status: 0 waiting to enter, 1 walking, 2 gone.
        hist: (N, T_h, 2) last positions (a pending agent: its entry history); hist_mask (N, T_h).
        plan: (N, T_f, 2) the current segment; plan_out (N, T_f) raw point off-image;
        plan_pos: next index into ``plan`` (T_f = a new segment is needed; a pending agent
            below T_f was planned ahead).
        prev_state: last behaviour state (B = none yet).
        rows: emitted (agent_id, type, frame, x, y) chunks (one per :meth:`Simulator.step`,
            frame by frame).
    """

    scene: Scene
    maps: SceneMaps
    history: int
    future: int
    n_states: int
    frame: int = 0
    ids: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros(0, np.int64))
    types: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros(0, np.int64))
    pace: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros(0))
    goal: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros((0, 2)))
    start: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros((0, 2)))
    entry: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros(0, np.int64))
    status: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros(0, np.int64))
    hist: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros((0, 0, 2)))
    hist_mask: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros((0, 0), bool))
    plan: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros((0, 0, 2)))
    plan_out: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros((0, 0), bool))
    plan_pos: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros(0, np.int64))
    prev_state: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros(0, np.int64))
    armed: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros(0, bool))
    best_remaining: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros(0))
    last_progress: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros(0, np.int64))
    max_life: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros(0, np.int64))
    expected: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros(0, np.int64))
    finishing: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros(0, bool))
    external: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros(0, bool))
    ext_vel: np.ndarray[Any, Any] = field(default_factory=lambda: np.zeros((0, 2)))
    params: dict[int, AgentParams] = field(default_factory=dict)
    rows: list[tuple[np.ndarray[Any, Any], ...]] = field(default_factory=list)

    @property
    def n_active(self) -> int:
        """Crowd agents walking now (external agents are not counted)."""
        return int(((self.status == _ACTIVE) & ~self.external).sum())

    def drain_rows(self) -> list[tuple[np.ndarray[Any, Any], ...]]:
        """Return the emitted ``(agent_id, type, frame, x, y)`` chunks and clear them.

        Use with :meth:`compact` to keep a long rollout's memory flat; the
        drained chunks are what :meth:`to_scenario` would have assembled.
        """
        rows, self.rows = self.rows, []
        return rows

    def compact(self) -> int:
        """Drop the slots of agents that are gone (status ``DONE``) and their ``params``.

        Returns:
            The number of slots removed. Emitted rows are kept.
        """
        keep = self.status != _DONE
        n_gone = int((~keep).sum())
        if n_gone == 0:
            return 0
        for name in _SLOT_FIELDS:
            setattr(self, name, getattr(self, name)[keep])
        alive = set(self.ids.tolist())
        for k in [k for k in self.params if k not in alive]:
            del self.params[k]
        return n_gone

    @property
    def n_pending(self) -> int:
        """Agents added but not entered yet."""
        return int((self.status == _PENDING).sum())

    def to_scenario(
        self,
        *,
        fps: float | None = None,
        rate: float = 5.0,
        smoothing_s: float = 0.0,
        navmesh: NavMeshLike | None = None,
    ) -> CrowdScenario:
        """The emitted tracks (world metres) at the simulation ``rate``.

        Args:
            fps: Resample (linearly) to this rate; default: keep ``rate``.
            rate: The simulation rate (frames per second).
            smoothing_s: Gaussian smoothing of every track along time (sigma in
                seconds, at the simulation rate; the published code smooths
                with a Kalman smoother instead). It removes the jitter of
                segment joins and separation pushes.
            navmesh: Project smoothed points that fall off the walkable area
                back onto it.
        """
        if self.rows:
            cols = [np.concatenate([r[i] for r in self.rows]) for i in range(5)]
        else:
            cols = [np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0)]
        present = set(np.unique(cols[0]).tolist())
        sc = CrowdScenario.from_arrays(
            cols[0], cols[2], cols[3], cols[4], agent_type=cols[1], fps=rate, scene=self.scene.name,
            params={k: v for k, v in self.params.items() if k in present},
        )
        if smoothing_s > 0 and sc.n_rows:
            sig = smoothing_s * rate
            pts = np.stack([sc.x, sc.y], axis=1)
            for a, b in zip(*sc.agent_bounds, strict=True):
                if b - a > 2:
                    pts[a:b] = _smooth_track(pts[a:b], sig)
            if navmesh is not None:
                off = ~np.asarray(navmesh.contains(pts), bool)
                if off.any():
                    pts[off] = np.asarray(navmesh.nearest_walkable(pts[off]), np.float64)
            sc = CrowdScenario.from_arrays(
                sc.agent_id, sc.frame, pts[:, 0], pts[:, 1], agent_type=sc.agent_type, fps=rate, scene=sc.scene,
                params=dict(sc.params),
            )
        return sc if fps is None else sc.resample(fps)


def _smooth_track(v: np.ndarray[Any, Any], sigma: float) -> np.ndarray[Any, Any]:
    """Gaussian smoothing of one track (or its (n, 2) points) along time, keeping its end points.

    The track is padded by point reflection (``2 v[0] - v[k]``), so a straight,
    uniform walk is left unchanged up to its first and last point (edge
    replication would pull both ends inwards and shorten every track).
    """
    from scipy.ndimage import gaussian_filter1d

    n = v.shape[0]
    m = min(n - 1, int(np.ceil(4.0 * sigma)))
    if m < 1:
        return v.copy()
    head = 2.0 * v[0] - v[m:0:-1]
    tail = 2.0 * v[-1] - v[-2 : -m - 2 : -1]
    out: np.ndarray[Any, Any] = gaussian_filter1d(np.concatenate([head, v, tail]), sigma, axis=0, mode="nearest")
    return out[m : m + n]


# ------------------------------------------------------------ per-frame kernels
# The per-frame bookkeeping of every agent, compiled: a frame costs a few kernel calls instead of
# ~100 small numpy calls (at ETH/UCY scale the numpy version was ~45 % of the simulator's time).
# Same arithmetic as the vectorised rules (no fastmath), so the output is the same bit for bit,
# except where one agent gets 3+ separation pushes in one iteration (another summation order).


@nb.njit(cache=True)
def _advance_kernel(
    f: int, nxt: int, status: Any, external: Any, finishing: Any, entry: Any, plan: Any, plan_out: Any,
    plan_pos: Any, hist: Any, hist_mask: Any,
) -> tuple[Any, int]:
    """Frame ``f``: walking agents take their segment's next point, pending agents due enter.

    Returns the (m,) slots of the crowd agents present at ``f`` (ascending) and the
    number of pending agents without a segment that enter before frame ``nxt``.
    """
    n, th, tf = hist.shape[0], hist.shape[1], plan.shape[1]
    act = np.empty(n, np.int64)
    m = 0
    ahead = 0
    for i in range(n):
        if external[i]:
            continue
        if status[i] == _ACTIVE:
            if finishing[i] and plan_pos[i] >= tf:  # reached the goal on the final straight walk
                status[i] = _DONE
                continue
            k = plan_pos[i]
            for t in range(th - 1):
                hist[i, t, 0] = hist[i, t + 1, 0]
                hist[i, t, 1] = hist[i, t + 1, 1]
                hist_mask[i, t] = hist_mask[i, t + 1]
            hist[i, th - 1, 0] = plan[i, k, 0]
            hist[i, th - 1, 1] = plan[i, k, 1]
            hist_mask[i, th - 1] = True
            plan_pos[i] = k + 1
            if plan_out[i, k]:  # left the image (not emitted)
                status[i] = _DONE
                continue
        elif status[i] == _PENDING and entry[i] <= f:
            status[i] = _ACTIVE  # its history (and maybe a first segment) is already there
        else:
            if status[i] == _PENDING and entry[i] < nxt and plan_pos[i] >= tf:
                ahead += 1
            continue
        act[m] = i
        m += 1
    return act[:m], ahead


@nb.njit(cache=True)
def _separate_kernel(p0: Any, fixed: Any, sep: float) -> Any:
    """(n, 2) positions pushed apart to ``sep`` (3 Jacobi iterations) and away from ``fixed`` (M, 2).

    Close pairs come from a sweep along x (O(n log n) for spread-out crowds).
    """
    p = p0.copy()
    n, nf = p.shape[0], fixed.shape[0]
    if sep <= 0 or (n < 2 and nf == 0):
        return p
    push = np.zeros_like(p)
    for _ in range(3):
        push[:] = 0.0
        hit = False
        order = np.argsort(p[:, 0])
        for a in range(n):
            ia = order[a]
            for b in range(a + 1, n):
                ib = order[b]
                if p[ib, 0] - p[ia, 0] > sep:
                    break
                i, j = min(ia, ib), max(ia, ib)  # pairs oriented by slot (the coincident case)
                dx, dy = p[i, 0] - p[j, 0], p[i, 1] - p[j, 1]
                dist = np.sqrt(dx * dx + dy * dy)
                if dist > sep:
                    continue
                hit = True
                if dist < 1e-9:  # coincident: split along a fixed, order-dependent axis
                    ux, uy = 1.0, 0.0
                else:
                    ux, uy = dx / max(dist, 1e-9), dy / max(dist, 1e-9)
                h = 0.5 * (sep - dist)
                push[i, 0] += h * ux
                push[i, 1] += h * uy
                push[j, 0] += -(h * ux)
                push[j, 1] += -(h * uy)
        for i in range(n):
            for k in range(nf):
                dx, dy = p[i, 0] - fixed[k, 0], p[i, 1] - fixed[k, 1]
                dist = np.sqrt(dx * dx + dy * dy)
                if dist < sep:
                    hit = True
                    if dist < 1e-9:
                        ux, uy = 1.0, 0.0
                    else:
                        ux, uy = dx / max(dist, 1e-9), dy / max(dist, 1e-9)
                    push[i, 0] += (sep - dist) * ux
                    push[i, 1] += (sep - dist) * uy
        if not hit:
            break
        p = p + push
    return p


@nb.njit(cache=True)
def _rules_kernel(
    f: int, act: Any, p: Any, hist: Any, hist_mask: Any, plan: Any, plan_out: Any,
    plan_pos: Any, status: Any, finishing: Any, armed: Any, goal: Any, agent_ints: Any, pace: Any,
    consts: Any, finish_at_goal: bool, out_i: Any, out_f: Any, r0: int,
) -> tuple[int, int]:
    """Frame ``f`` after the separation / projection ``p`` (m, 2) of agents ``act``.

    Moves their positions (and the rest of their segments) to ``p``, writes their rows
    (id, type, frame into ``out_i[r0:]``, x, y into ``out_f[r0:]``) and applies the
    arrival and lifetime rules. ``agent_ints`` (N, 5): id, type, entry, expected,
    max_life; ``consts``: fps, goal_radius, pass_radius. Returns the new row count and the
    number of these agents that need a new segment.
    """
    th, tf = hist.shape[1], plan.shape[1]
    fps, goal_radius, pass_radius = consts[0], consts[1], consts[2]
    need = 0
    for a in range(act.shape[0]):
        i = act[a]
        dx, dy = p[a, 0] - hist[i, th - 1, 0], p[a, 1] - hist[i, th - 1, 1]
        if abs(dx) + abs(dy) > 0:  # the displacement is carried to the rest of the segment
            hist[i, th - 1, 0], hist[i, th - 1, 1] = p[a, 0], p[a, 1]
            for t in range(tf):
                plan[i, t, 0] += dx
                plan[i, t, 1] += dy
        px, py = hist[i, th - 1, 0], hist[i, th - 1, 1]
        r = r0 + a
        out_i[r, 0], out_i[r, 1], out_i[r, 2] = agent_ints[i, 0], agent_ints[i, 1], f
        out_f[r, 0], out_f[r, 1] = px, py
        # arrival, lifetime
        gx, gy = goal[i, 0], goal[i, 1]
        dgoal = np.sqrt((gx - px) * (gx - px) + (gy - py) * (gy - py))
        age = f - agent_ints[i, 2]
        expected = agent_ints[i, 3]
        has_prev = th >= 2 and hist_mask[i, th - 2]
        dseg, dprev = dgoal, np.inf
        if has_prev:
            qx, qy = hist[i, th - 2, 0], hist[i, th - 2, 1]
            # closest approach on the last step (a fast agent may step over the goal disc)
            sx, sy = px - qx, py - qy
            tt = min(max(((gx - qx) * sx + (gy - qy) * sy) / max(sx * sx + sy * sy, 1e-12), 0.0), 1.0)
            ex, ey = qx + tt * sx - gx, qy + tt * sy - gy
            dseg = np.sqrt(ex * ex + ey * ey)
            dprev = np.sqrt((gx - qx) * (gx - qx) + (gy - qy) * (gy - qy))
        # armed once it has been away from the goal, or has walked its expected travel time
        arm = armed[i] or age >= expected
        arrived = arm and (
            dseg < goal_radius or (dprev < pass_radius and dgoal > dprev + 0.01 and 2 * age >= expected)  # passed by
        )
        armed[i] = arm or dgoal > goal_radius
        arrived = arrived and not finishing[i]
        too_old = age >= agent_ints[i, 4]
        if (finish_at_goal and arrived and not too_old and dgoal < goal_radius and dgoal <= dprev
                and dgoal > 1e-6):
            # inside the goal disc and not moving away: walk the rest straight to the goal at the
            # agent's pace (a track ends at its goal; removing it 0.5 m early shortens it)
            step = max(pace[i] / fps, 1e-3)
            k = min(max(np.int64(np.ceil(dgoal / step)), 1), tf)
            for t in range(tf):
                frac = min((t + 1.0) / k, 1.0)
                plan[i, t, 0] = px + frac * (gx - px)
                plan[i, t, 1] = py + frac * (gy - py)
                plan_out[i, t] = t + 1 > k  # nothing is emitted after the goal
            plan_pos[i] = 0
            finishing[i] = True
        elif arrived or too_old:
            status[i] = _DONE
        elif plan_pos[i] >= tf and not finishing[i]:
            need += 1
    return r0 + act.shape[0], need


def _walk_on(hist: np.ndarray[Any, Any], mask: np.ndarray[Any, Any], steps: Any) -> np.ndarray[Any, Any]:
    """(n, S, 2) positions ``steps`` (S,) or (n, S) frames after the last of ``hist`` (n, T_h, 2) at its last velocity."""
    last = hist[:, -1]
    v = np.where(mask[:, -2:-1], last - hist[:, -2], 0.0) if hist.shape[1] >= 2 else np.zeros_like(last)
    k = np.broadcast_to(np.asarray(steps, np.float64), (hist.shape[0], np.shape(steps)[-1]))
    return last[:, None, :] + k[..., None] * v[:, None, :]


class Simulator:
    """The learned crowd simulator (orchestration around :class:`SimulatorNet`).

    Args:
        net: A trained :class:`SimulatorNet` (its config holds T_h, T_f, B,
            the navigation horizon and fps; its buffers hold the state centres).
        rules: :class:`RolloutRules` (sampling and life-cycle).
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
        return sim

    def save_pretrained(self, directory: str | Path, *, extra: dict[str, Any] | None = None) -> None:
        """Write the checkpoint (``config.json`` with version and config, ``weights.pt``).

        The fitted ``output_smoothing`` table (if any) is kept unless ``extra`` replaces it.
        """
        keep = {"output_smoothing": self.meta["output_smoothing"]} if "output_smoothing" in self.meta else {}
        self.net.save_pretrained(directory, extra={**keep, **(extra or {})})

    @property
    def output_smoothing(self) -> dict[str, float]:
        """Output smoothing (s) fitted per annotation kind on the training recordings (may be empty)."""
        table = self.meta.get("output_smoothing") or {}  # kinds -> s, plus the fit's scores and grid
        return {str(k): float(v) for k, v in table.items() if isinstance(v, (int, float))}

    def smoothing_for(self, annotation: str | None) -> float:
        """Output smoothing sigma (s) for tracks compared with ground truth of this annotation kind.

        The checkpoint's fitted value for ``annotation`` (see :func:`annotation_kind`), else
        ``rules.smoothing_s``.
        """
        if annotation is not None:
            if annotation not in ANNOTATION_KINDS:
                raise ValidationError(f"annotation must be one of {ANNOTATION_KINDS} or None, got {annotation!r}")
            table = self.output_smoothing
            if annotation in table:
                return table[annotation]
        return self.rules.smoothing_s

    def to(self, device: str | torch.device) -> Simulator:
        """Move the network to ``device`` (returns self)."""
        self.net.to(device)
        return self

    # ------------------------------------------------------------ rollout API
    def init_state(self, scene: Scene, *, population: Any = None, start_frame: int = 0) -> SimulationState:
        """An empty rollout for ``scene`` (which must carry a walkable mask)."""
        c = self.config
        th, tf = c.history, c.future
        return SimulationState(
            scene=scene, maps=scene_maps(scene, population=population), history=th, future=tf,
            n_states=c.n_states, frame=int(start_frame),
            hist=np.zeros((0, th, 2)), hist_mask=np.zeros((0, th), bool),
            plan=np.zeros((0, tf, 2)), plan_out=np.zeros((0, tf), bool),
        )

    def add_agents(
        self, state: SimulationState, agents: Sequence[AgentParams], navmesh: NavMeshLike
    ) -> None:
        """Queue agents; each enters at frame ``round(start_time x fps)`` (or now, if that has passed).

        Agents without ``agent_id`` get fresh ids. Start points off the navmesh
        are projected onto it.
        """
        if not agents:
            return
        fps = self.config.fps
        used = set(state.ids.tolist())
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
            state.params[aid] = p if p.agent_id == aid else p.model_copy(update={"agent_id": aid})
        n = len(agents)
        tf = state.future
        start = np.array([p.start for p in agents], np.float64)
        goal = np.array([p.end for p in agents], np.float64)
        pace = np.array([p.pace for p in agents], np.float64)
        inside = np.asarray(navmesh.contains(start), bool)
        if (~inside).any():
            start[~inside] = np.asarray(navmesh.nearest_walkable(start[~inside]), np.float64)
        entry = np.maximum(np.rint(np.array([p.start_time for p in agents]) * fps).astype(np.int64), state.frame)
        r = self.rules
        cnav = None
        if r.warm_start:  # one routing: the control points of the entry history and the path lengths
            cnav, plen = navmesh.control_points(start, goal, pace * self.config.nav_horizon_s, return_length=True)
        else:
            plen = navmesh.path_length(start, goal)
        plen = np.asarray(plen, np.float64)
        plen_f = np.where(np.isfinite(plen), plen, np.linalg.norm(goal - start, axis=1))
        life_s = np.clip(r.lifetime_factor * plen_f / pace, r.min_lifetime_s, r.max_lifetime_s)

        def cat(a: np.ndarray[Any, Any], b: Any) -> np.ndarray[Any, Any]:
            return np.concatenate([a, np.asarray(b, dtype=a.dtype)])

        state.ids = cat(state.ids, ids)
        state.types = cat(state.types, [int(p.agent_type) for p in agents])
        state.pace = cat(state.pace, pace)
        state.goal = cat(state.goal, goal)
        state.start = cat(state.start, start)
        state.entry = cat(state.entry, entry)
        state.status = cat(state.status, np.full(n, _PENDING))
        hist, hist_mask = self._entry_history(start, pace, cnav)
        state.hist = cat(state.hist, hist)
        state.hist_mask = cat(state.hist_mask, hist_mask)
        state.plan = cat(state.plan, np.zeros((n, tf, 2)))
        state.plan_out = cat(state.plan_out, np.zeros((n, tf), bool))
        state.plan_pos = cat(state.plan_pos, np.full(n, tf))
        state.prev_state = cat(state.prev_state, np.full(n, state.n_states))
        state.armed = cat(state.armed, np.linalg.norm(goal - start, axis=1) > r.goal_radius)
        state.best_remaining = cat(state.best_remaining, plen_f)
        state.last_progress = cat(state.last_progress, entry)
        state.max_life = cat(state.max_life, np.ceil(life_s * fps).astype(np.int64))
        state.expected = cat(state.expected, np.ceil(plen_f / pace * fps).astype(np.int64))
        state.finishing = cat(state.finishing, np.zeros(n, bool))
        state.external = cat(state.external, np.zeros(n, bool))
        state.ext_vel = cat(state.ext_vel, np.zeros((n, 2)))

    def _entry_history(
        self, start: np.ndarray[Any, Any], pace: np.ndarray[Any, Any], cnav: np.ndarray[Any, Any] | None
    ) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]]:
        """(n, T_h, 2) history and (n, T_h) mask an agent has when it enters.

        With ``warm_start`` (``cnav``: (n, 2) control points at the start) the agent
        arrives walking: a straight history at its pace towards its control point;
        else (``cnav`` None) one (masked-in) frame at its start.
        """
        c = self.config
        th = c.history
        hist = np.repeat(start[:, None, :], th, axis=1)
        mask = np.zeros((start.shape[0], th), bool)
        mask[:, -1] = True
        if cnav is not None:
            d = np.asarray(cnav, np.float64) - start
            u = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
            back = np.arange(th - 1, -1, -1, dtype=np.float64)  # T_h-1 .. 0 steps before entering
            hist = start[:, None, :] - back[None, :, None] * (pace / c.fps)[:, None, None] * u[:, None, :]
            mask[:] = True
        return hist, mask

    def set_external(
        self,
        state: SimulationState,
        positions: Any,
        velocities: Any = None,
    ) -> np.ndarray[Any, Any]:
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
            state: The rollout.
            positions: (M, 2) world positions (metres) at ``state.frame``.
            velocities: (M, 2) m/s, or ``None`` (standing).

        Returns:
            (M,) the external agents' ids.
        """
        try:
            p = np.asarray(positions, dtype=np.float64)
            v = None if velocities is None else np.asarray(velocities, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValidationError("external positions and velocities must be numeric (M, 2) arrays "
                                  "in m, m/s") from None
        if p.size and (p.ndim > 2 or p.shape[-1] != 2):
            raise ValidationError(f"external positions must be an (M, 2) array in m, got shape {p.shape}")
        p = p.reshape(-1, 2) if p.size else np.zeros((0, 2))
        v = np.zeros_like(p) if v is None else v
        if v.size == 0 and p.shape[0] == 0:
            v = np.zeros((0, 2))
        if v.shape != p.shape or not (np.isfinite(p).all() and np.isfinite(v).all()):
            raise ValidationError(
                f"external positions {p.shape} and velocities {v.shape} must be finite (M, 2) arrays in m, m/s"
            )
        m = p.shape[0]
        slots = np.flatnonzero(state.external & (state.status != _DONE))
        if slots.size != m:
            if slots.size:
                state.status[slots] = _DONE
                state.compact()
            if m:
                used = set(state.ids.tolist())
                ids: list[int] = []
                nxt = -1
                while len(ids) < m:
                    if nxt not in used:
                        ids.append(nxt)
                    nxt -= 1
                th, tf = state.history, state.future
                big = np.iinfo(np.int64).max // 4
                new = {
                    "ids": np.array(ids, np.int64), "types": np.zeros(m, np.int64),
                    "pace": np.maximum(np.linalg.norm(v, axis=1), 0.1), "goal": p.copy(), "start": p.copy(),
                    "entry": np.full(m, state.frame, np.int64), "status": np.full(m, _ACTIVE, np.int64),
                    "hist": np.zeros((m, th, 2)), "hist_mask": np.zeros((m, th), bool),
                    "plan": np.zeros((m, tf, 2)), "plan_out": np.zeros((m, tf), bool),
                    "plan_pos": np.zeros(m, np.int64), "prev_state": np.full(m, state.n_states, np.int64),
                    "armed": np.zeros(m, bool), "best_remaining": np.zeros(m),
                    "last_progress": np.full(m, state.frame - 1, np.int64), "max_life": np.full(m, big, np.int64),
                    "expected": np.full(m, big, np.int64), "finishing": np.zeros(m, bool),
                    "external": np.ones(m, bool), "ext_vel": v.copy(),
                }
                for name in _SLOT_FIELDS:
                    setattr(state, name, np.concatenate([getattr(state, name), new[name]]))
                slots = np.flatnonzero(state.external & (state.status != _DONE))
                # a past (frames frame - T_h .. frame - 1) consistent with the given velocity:
                # the network reads it as their motion; the next frame appends the current position
                back = np.arange(th, 0, -1, dtype=np.float64) / self.config.fps
                state.hist[slots] = p[:, None, :] - back[None, :, None] * v[:, None, :]
                state.hist_mask[slots] = True
                return state.ids[slots].copy()
            return np.zeros(0, np.int64)
        order = np.argsort(-state.ids[slots], kind="stable")  # ids -1, -2, ... <- rows 0, 1, ...
        slots = slots[order]
        state.start[slots] = p
        state.ext_vel[slots] = v
        state.entry[slots] = state.frame
        return state.ids[slots].copy()

    def step(
        self,
        state: SimulationState,
        navmesh: NavMeshLike,
        *,
        generator: torch.Generator | None = None,
        n_frames: int | None = None,
    ) -> None:
        """Advance the rollout by ``n_frames`` frames (default T_f), batching network calls per frame.

        The step's rows are appended to ``state.rows`` as one chunk (frame by frame).
        """
        st = state
        n = self.config.future if n_frames is None else int(n_frames)
        r = self.rules
        out_i = np.empty((n * st.ids.size, 3), np.int64)  # id, type, frame
        out_f = np.empty((n * st.ids.size, 2))  # x, y
        agent_ints = np.stack([st.ids, st.types, st.entry, st.expected, st.max_life], axis=1)
        consts = np.array([self.config.fps, r.goal_radius, r.pass_radius])
        n_rows = 0
        for _ in range(n):
            n_rows = self._frame(st, navmesh, generator, (out_i, out_f, n_rows, agent_ints, consts))
        if n_rows:
            st.rows.append((out_i[:n_rows, 0].copy(), out_i[:n_rows, 1].copy(), out_i[:n_rows, 2].copy(),
                            out_f[:n_rows, 0].copy(), out_f[:n_rows, 1].copy()))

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
        self, st: SimulationState, nav: NavMeshLike, gen: torch.Generator | None, rows: tuple[Any, ...]
    ) -> int:
        """Simulate frame ``st.frame``; ``rows``: the step's row buffers, row count and per-step constants.

        Returns the new row count.
        """
        f = st.frame
        r = self.rules
        tf = st.future
        out_i, out_f, n_rows, agent_ints, consts = rows
        ext = np.flatnonzero(st.external & (st.status == _ACTIVE)) if st.external.any() else np.zeros(0, np.int64)
        if ext.size:  # external agents move on their own line; they only show up as neighbours
            mv = ext[st.last_progress[ext] < f]  # last_progress: frame of an external's last history entry
            pos = st.start[mv] + st.ext_vel[mv] * ((f - st.entry[mv]) / self.config.fps)[:, None]
            st.hist[mv] = np.concatenate([st.hist[mv, 1:], pos[:, None]], axis=1)
            st.last_progress[mv] = f
        # phase-aligned: agents entering before the next multiple of T_f get their first segment
        # now, in the batch of this frame (planned as at their entry frame), instead of one
        # network call per entry frame
        nxt = f - f % tf + tf if r.phase_align else f + 1
        # 1) agents in the middle of a segment take its next point, 2) new agents enter
        act, n_ahead = _advance_kernel(f, nxt, st.status, st.external, st.finishing, st.entry, st.plan,
                                       st.plan_out, st.plan_pos, st.hist, st.hist_mask)
        n_need = 0
        if act.size:
            # minimum separation, then projection onto the walkable area; 3) arrival, lifetime
            p = _separate_kernel(st.hist[act, -1], st.hist[ext, -1], float(r.min_separation))
            p = np.asarray(nav.nearest_walkable(p), np.float64)  # points on the mesh stay as they are
            n_rows, n_need = _rules_kernel(
                f, act, p, st.hist, st.hist_mask, st.plan, st.plan_out, st.plan_pos, st.status, st.finishing,
                st.armed, st.goal, agent_ints, st.pace, consts, bool(r.finish_at_goal), out_i, out_f, n_rows,
            )
        if n_need or n_ahead:
            self._replan(st, nav, gen, nxt)
        st.frame = f + 1
        return int(n_rows)

    def _replan(self, st: SimulationState, nav: NavMeshLike, gen: torch.Generator | None, nxt: int) -> None:
        """4) New segments, in one batch, for the walking agents that need one and the pending
        agents entering before frame ``nxt`` (stall and unstick rules first)."""
        f = st.frame
        r = self.rules
        tf = st.future
        w = np.flatnonzero((st.status == _ACTIVE) & (st.plan_pos >= tf) & ~st.finishing & ~st.external)
        ahead = np.flatnonzero((st.status == _PENDING) & (st.plan_pos >= tf) & (st.entry < nxt))
        need = np.concatenate([w, ahead])
        if not need.size:
            return
        # one routing gives the control points and the remaining path lengths of the stall rule
        cnav, rem = nav.control_points(
            st.hist[need, -1], st.goal[need], st.pace[need] * self.config.nav_horizon_s, return_length=True
        )
        go = np.ones(need.size, bool)  # not removed by the stall rule
        stuck = None
        if w.size:
            rem = np.asarray(rem[: w.size], np.float64)
            better = rem < st.best_remaining[w] - r.stall_distance
            st.best_remaining[w] = np.where(better, rem, st.best_remaining[w])
            st.last_progress[w] = np.where(better, f, st.last_progress[w])
            waited = f - st.last_progress[w]
            stalled = waited > r.stall_s * self.config.fps
            st.status[w[stalled]] = _DONE
            go[: w.size] = ~stalled
            if r.unstick_s > 0:
                stuck = np.zeros(need.size, bool)
                stuck[: w.size] = waited >= r.unstick_s * self.config.fps
                stuck = stuck[go]
        need = need[go]
        if need.size:
            self._plan(st, need, np.asarray(cnav, np.float64)[go], gen, stuck=stuck)
            if r.phase_align:
                # keep the first k points of a segment started off-phase (an agent entering),
                # shifted to the end of the plan: it replans with everyone at the next multiple
                # of T_f, in one batch (~T_f / 2 times fewer network calls)
                begins = np.where(st.status[need] == _PENDING, st.entry[need], f)
                for keep in sorted(set((nxt - begins[begins > nxt - tf]).tolist())):
                    rows = need[nxt - begins == keep]
                    st.plan[rows, tf - keep :] = st.plan[rows, :keep].copy()
                    st.plan_out[rows, tf - keep :] = st.plan_out[rows, :keep].copy()
                    st.plan_pos[rows] = tf - keep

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
        at = np.where(st.status[idx] == _PENDING, st.entry[idx], st.frame)
        ahead = None
        for e in sorted(set(at.tolist())):  # np.unique costs ~5x more at these sizes
            rows = np.flatnonzero(at == e)
            if e == st.frame:
                cand = np.flatnonzero(st.status == _ACTIVE)
                c_xy, c_mask = st.hist[cand], st.hist_mask[cand]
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
            nb = gather_neighbours(pos[rows], st.ids[idx[rows]], c_xy[:, -1], st.ids[cand], k=k, radius=c.neighbour_radius)
            sel = np.maximum(nb, 0)  # (rows, K)
            npos[rows] = c_xy[sel]
            nmask[rows] = c_mask[sel] & (nb >= 0)[:, :, None]
        return npos, nmask

    def _tracks_ahead(self, st: SimulationState, n: int) -> tuple[np.ndarray[Any, Any], ...]:
        """Every agent's track over frames ``f - T_h + 1 .. f + n`` as known at frame ``f`` (now).

        Walking agents follow their plans (without the separation pushes still to
        come), external agents their lines, and pending agents walk on along their
        entry history (at their pace towards their control point) from their
        entry frame.

        Returns:
            ``(slots (M,), xy (M, T_h + n, 2), mask (M, T_h + n), alive (M, n + 1))``
            with ``alive[:, j]``: the agent is present at frame ``f + j``.
        """
        f, th, tf = st.frame, st.history, st.future
        walk = (st.status == _ACTIVE) & ~st.external
        ext = (st.status == _ACTIVE) & st.external
        pend = (st.status == _PENDING) & (st.entry <= f + n)
        slots = np.flatnonzero(walk | ext | pend)
        m = slots.size
        j = np.arange(1, n + 1)
        xy = np.concatenate([st.hist[slots], np.zeros((m, n, 2))], axis=1)
        mask = np.concatenate([st.hist_mask[slots], np.ones((m, n), bool)], axis=1)
        alive = np.ones((m, n + 1), bool)
        w = np.flatnonzero(walk[slots])
        if w.size:
            s = slots[w]
            k = st.plan_pos[s, None] + j[None, :] - 1  # plan index used at frame f + j
            kc = np.minimum(k, tf - 1)
            xy[w, th:] = np.take_along_axis(st.plan[s], kc[..., None], axis=1)
            out = np.take_along_axis(st.plan_out[s], kc, axis=1) | (k >= tf)  # left, or its (final) segment is over
            alive[w, 1:] = ~np.logical_or.accumulate(out, axis=1)
            # agents replanned in this very batch have no plan yet: they walk on at their last velocity
            re = np.flatnonzero((st.plan_pos[s] >= tf) & ~st.finishing[s])
            if re.size:
                xy[w[re], th:] = _walk_on(st.hist[s[re]], st.hist_mask[s[re]], j)
                alive[w[re]] = True
        x = np.flatnonzero(ext[slots])
        if x.size:
            s = slots[x]
            t = (f + j[None, :] - st.entry[s, None]) / self.config.fps
            xy[x, th:] = st.start[s, None, :] + st.ext_vel[s, None, :] * t[..., None]
        p = np.flatnonzero(pend[slots])
        if p.size:
            s = slots[p]
            e = st.entry[s]
            hist, hmask = st.hist[s], st.hist_mask[s]
            i = np.arange(th + n)[None, :] - (e - f)[:, None]  # index into the entry history (T_h - 1: entry)
            ic = np.clip(i, 0, th - 1)
            line = _walk_on(hist, hmask, np.maximum(i - (th - 1), 0))
            before = i < th
            xy[p] = np.where(before[..., None], np.take_along_axis(hist, ic[..., None], axis=1), line)
            mask[p] = np.where(before, np.take_along_axis(hmask, ic, axis=1) & (i >= 0), True)
            alive[p] = np.arange(n + 1)[None, :] >= (e - f)[:, None]
        return slots, xy, mask, alive

    @torch.inference_mode()
    def _plan(
        self, st: SimulationState, idx: np.ndarray[Any, Any], cnav: np.ndarray[Any, Any],
        gen: torch.Generator | None, *, stuck: np.ndarray[Any, Any] | None = None,
    ) -> None:
        """A new segment (``plan``, ``plan_out``, ``plan_pos = 0``, ``prev_state``) for agents ``idx``, one batch.

        Walking agents start it from their current position; pending agents
        (planned ahead) from their entry history, seeing their neighbours as they
        will be at their entry frame. ``cnav`` (len(idx), 2): their navigation
        control points. ``stuck`` (len(idx),): sample only walking states.
        """
        c = self.config
        r = self.rules
        th, tf, b = c.history, c.future, c.n_states
        pos = st.hist[idx, -1]
        goal = st.goal[idx]
        pace = st.pace[idx]
        hm = st.hist_mask[idx]
        has_prev = hm[:, -2] if th >= 2 else np.zeros(idx.size, bool)
        motion = np.where(has_prev[:, None], pos - st.hist[idx, -2 if th >= 2 else -1], goal - pos)
        fr = agent_frames(pos, cnav, motion)
        npos, nmask = self._neighbour_tracks(st, idx, pos)
        # the agent's history, its goal and its neighbours' tracks to the agent frame in one call
        loc = to_local(np.concatenate([st.hist[idx], goal[:, None, :], npos.reshape(idx.size, -1, 2)], axis=1), fr)
        hist, goal_local = loc[:, :th], loc[:, th]
        agent = agent_features(st.types[idx], pace, fr.scale, goal_local)
        nbr = np.where(nmask[..., None], loc[:, th + 1 :].reshape(npos.shape), 0.0)
        maps = st.maps.crops(fr, grid=c.map_grid, extent=c.map_extent)
        dev = self.device
        batch = SimBatch.from_numpy(
            {"hist": hist, "hist_mask": hm, "nbr": nbr, "nbr_mask": nmask, "agent": agent, "maps": maps,
             "scale": fr.scale, "prev_state": st.prev_state[idx]}, dev,
        )
        ctx = self.net.encode(batch)
        logits = self.net.transition_logits(ctx, batch.prev_state)
        prob = torch.softmax(logits.double() / r.temperature, dim=-1)
        prev = batch.prev_state
        known = prev < b
        if r.stickiness > 0 and bool(known.any()):
            onehot = torch.nn.functional.one_hot(prev.clamp(max=b - 1), b).double()
            mix = (1 - r.stickiness) * prob + r.stickiness * onehot
            prob = torch.where(known[:, None], mix, prob)
        if stuck is not None and stuck.any():
            # an agent that has not progressed for unstick_s walks on (a person who stood still
            # that long while having somewhere to go); the stall rule removes it if it still cannot
            walk = self._walking_states().to(prob.device)
            st_mask = torch.as_tensor(stuck, dtype=torch.bool, device=prob.device)[:, None] & ~walk[None, :]
            prob = prob.masked_fill(st_mask, 0.0)
            prob = prob / prob.sum(dim=-1, keepdim=True).clamp_min(1e-300)
        # sample on the CPU so that one CPU generator drives any device
        state = torch.multinomial(prob.cpu(), 1, generator=gen).squeeze(1).to(dev)
        fut = self.net.decode(ctx, state, batch.scale).double().cpu().numpy()
        if r.pace_control > 0:
            # the network under-reads paces far from its training data: pull the speed of
            # walking segments (> half the pace) towards the pace; standing segments stay
            steps = np.diff(np.concatenate([np.zeros((fut.shape[0], 1, 2)), fut], axis=1), axis=1)
            v = np.linalg.norm(steps, axis=-1).mean(axis=1) * c.fps
            lim = 1.0 + r.pace_control
            gain = np.where(v > 0.5 * pace, np.clip(pace / np.maximum(v, 1e-9), 1.0 / lim, lim), 1.0)
            fut = fut * gain[:, None, None]
        world = to_world(fut, fr)  # (n, T_f, 2)
        flat = world.reshape(-1, 2)
        px = st.scene.world_to_pixels(flat)
        out = (px[:, 0] < 0) | (px[:, 0] >= st.scene.width) | (px[:, 1] < 0) | (px[:, 1] >= st.scene.height)
        st.plan[idx] = world  # projected onto the navmesh frame by frame (_frame)
        st.plan_out[idx] = out.reshape(idx.size, tf)
        st.plan_pos[idx] = 0
        st.prev_state[idx] = state.cpu().numpy()

