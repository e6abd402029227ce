"""Training samples for the simulator: windows of history, future, neighbours and maps.

A sample is one (agent, frame t) of a recording resampled to the simulator's
fps: the history is the agent's positions at ``t - T_h + 1 .. t`` (masked
where it had not appeared yet), the target is ``t + 1 .. t + T_f``, the
neighbours are the k nearest agents present at frame t within r metres and
only their positions up to t are used (no future leakage). Everything is
expressed in the agent frame towards the navmesh control point at t.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from crowdes._types import FloatArray, IntArray
from crowdes.errors import ValidationError
from crowdes.models.simulator_net import SimulatorNetConfig, agent_features
from crowdes.scenario import CrowdScenario, track_pace
from crowdes.simulator import (
    AgentFrames,
    SceneMaps,
    agent_frames,
    assign_states,
    fit_states,
    gather_neighbours,
    normalise_segments,
    straight_control_points,
    to_local,
)

__all__ = ["Navigator", "SampleSet", "TrackArrays", "build_samples", "dense_tracks", "fit_state_model"]


class Navigator(Protocol):
    """What the simulator needs from a navigation mesh."""

    def control_points(self, positions: Any, goals: Any, distance: Any) -> Any: ...


@dataclass
class TrackArrays:
    """Dense (agent, frame) arrays of one recording (NaN where absent).

    Attributes:
        pos: (A, F, 2) positions in metres.
        valid: (A, F) bool.
        agent_type: (A,) ints; pace: (A,) m/s; goal: (A, 2) metres.
    """

    pos: FloatArray
    valid: np.ndarray[Any, np.dtype[np.bool_]]
    agent_type: IntArray
    pace: FloatArray
    goal: FloatArray


def dense_tracks(tracks: CrowdScenario, *, reverse: bool = False) -> TrackArrays:
    """Dense arrays of a world-metre scenario; ``reverse`` plays it backwards in time."""
    if tracks.coords != "world":
        raise ValidationError("simulator training needs world-metre tracks (coords='world')")
    starts, ends = tracks.agent_bounds
    a = starts.size
    f = tracks.n_frames
    pos = np.full((a, f, 2), np.nan)
    valid = np.zeros((a, f), bool)
    types = np.zeros(a, np.int64)
    pace = np.zeros(a)
    goal = np.zeros((a, 2))
    for i, (s, e) in enumerate(zip(starts.tolist(), ends.tolist(), strict=True)):
        fr = tracks.frame[s:e]
        xy = np.stack([tracks.x[s:e], tracks.y[s:e]], axis=1)
        if reverse:
            fr = (f - 1) - fr[::-1]
            xy = xy[::-1]
        pos[i, fr] = xy
        valid[i, fr] = True
        types[i] = tracks.agent_type[s]
        pace[i] = track_pace(xy, tracks.fps)
        goal[i] = xy[-1]
    return TrackArrays(pos=pos, valid=valid, agent_type=types, pace=pace, goal=goal)


def _runs(valid: np.ndarray[Any, Any]) -> tuple[IntArray, IntArray]:
    """(back, fwd): consecutive valid frames ending at / starting at each (a, t)."""
    a, f = valid.shape
    back = np.zeros((a, f), np.int64)
    fwd = np.zeros((a, f), np.int64)
    run = np.zeros(a, np.int64)
    for t in range(f):
        run = np.where(valid[:, t], run + 1, 0)
        back[:, t] = run
    run[:] = 0
    for t in range(f - 1, -1, -1):
        run = np.where(valid[:, t], run + 1, 0)
        fwd[:, t] = run
    return back, fwd


@dataclass
class SampleSet:
    """Training samples (numpy; map crops are cut on the fly from ``maps``).

    Attributes (N samples):
        hist (N, T_h, 2), hist_mask (N, T_h), nbr (N, K, T_h, 2), nbr_mask (N, K, T_h),
        agent (N, AGENT_DIM), future (N, T_f, 2) target in the agent frame (metres),
        scale (N,), origin (N, 2), rot (N, 2, 2), scene (N,) index into ``maps``,
        seg (N, D) K-means features, state / state_flip (N,) labels,
        prev / prev_flip (N,) previous-segment labels (B = unknown), group (N,) agent key.
    """

    hist: np.ndarray[Any, Any]
    hist_mask: np.ndarray[Any, Any]
    nbr: np.ndarray[Any, Any]
    nbr_mask: np.ndarray[Any, Any]
    agent: np.ndarray[Any, Any]
    future: np.ndarray[Any, Any]
    scale: np.ndarray[Any, Any]
    origin: np.ndarray[Any, Any]
    rot: np.ndarray[Any, Any]
    scene: np.ndarray[Any, Any]
    group: np.ndarray[Any, Any]
    prev_key: np.ndarray[Any, Any]
    maps: list[SceneMaps] = field(default_factory=list)
    state: np.ndarray[Any, Any] | None = None
    state_flip: np.ndarray[Any, Any] | None = None
    prev: np.ndarray[Any, Any] | None = None
    prev_flip: np.ndarray[Any, Any] | None = None

    def __len__(self) -> int:
        return int(self.hist.shape[0])

    def subset(self, idx: np.ndarray[Any, Any]) -> SampleSet:
        kw: dict[str, Any] = {}
        for k, v in self.__dict__.items():
            kw[k] = v if k == "maps" or v is None else v[idx]
        return SampleSet(**kw)


def _recording_samples(
    tr: TrackArrays,
    nav: Navigator,
    cfg: SimulatorNetConfig,
    *,
    scene_index: int,
    group_offset: int,
    stride: int,
) -> dict[str, np.ndarray[Any, Any]] | None:
    th, tf, k = cfg.history, cfg.future, cfg.n_neighbours
    _a_n, f_n = tr.valid.shape
    back, fwd = _runs(tr.valid)
    ok = tr.valid & (fwd >= tf + 1)
    if stride > 1:
        ok &= (np.arange(f_n)[None, :] % stride) == 0
    ai, ti = np.nonzero(ok)
    if ai.size == 0:
        return None
    n = ai.size
    pos_t = tr.pos[ai, ti]
    goal = tr.goal[ai]
    pace = tr.pace[ai]
    if cfg.navmesh_guidance:
        cnav = np.asarray(nav.control_points(pos_t, goal, pace * cfg.nav_horizon_s), np.float64)
    else:  # the ablation without the navigation mesh: straight towards the goal
        cnav = straight_control_points(pos_t, goal, pace * cfg.nav_horizon_s)
    # fallback direction: last motion, else towards the goal
    prev_t = np.maximum(ti - 1, 0)
    has_prev = back[ai, ti] >= 2
    motion = np.where(has_prev[:, None], pos_t - tr.pos[ai, prev_t], goal - pos_t)
    motion = np.nan_to_num(motion)
    fr = agent_frames(pos_t, cnav, motion)
    # history (T_h), padded with the earliest valid position
    offs = np.arange(-th + 1, 1)
    tt = ti[:, None] + offs[None, :]
    hmask = (back[ai, ti][:, None] > -offs[None, :])
    hx = tr.pos[ai[:, None], np.clip(tt, 0, f_n - 1)]
    first = np.argmax(hmask, axis=1)
    fill = hx[np.arange(n), first]
    hx = np.where(hmask[..., None], hx, fill[:, None, :])
    hist = to_local(hx, fr)
    fut = to_local(tr.pos[ai[:, None], ti[:, None] + np.arange(1, tf + 1)[None, :]], fr)
    goal_local = to_local(goal[:, None, :], fr)[:, 0]
    agent = agent_features(tr.agent_type[ai], pace, fr.scale, goal_local)
    # neighbours: per frame, among agents present at t, their PAST only
    nbr = np.zeros((n, k, th, 2))
    nmask = np.zeros((n, k, th), bool)
    if k > 0:
        order = np.argsort(ti, kind="stable")
        ts = ti[order]
        cut = np.flatnonzero(np.diff(ts)) + 1
        for grp in np.split(order, cut):
            t = int(ti[grp[0]])
            cand = np.flatnonzero(tr.valid[:, t])
            idx = gather_neighbours(
                tr.pos[ai[grp], t], ai[grp], tr.pos[cand, t], cand, k=k, radius=cfg.neighbour_radius
            )
            has = idx >= 0
            nid = np.where(has, cand[np.maximum(idx, 0)], 0)  # (g, K)
            tt_g = np.clip(t + offs, 0, f_n - 1)
            npos = tr.pos[nid[:, :, None], tt_g[None, None, :]]  # (g, K, T_h, 2)
            nval = tr.valid[nid[:, :, None], tt_g[None, None, :]] & has[:, :, None] & ((t + offs) >= 0)[None, None, :]
            sub = AgentFrames(fr.origin[grp], fr.rot[grp], fr.scale[grp])
            loc = to_local(np.nan_to_num(npos).reshape(len(grp), -1, 2), sub).reshape(npos.shape)
            nbr[grp] = np.where(nval[..., None], loc, 0.0)
            nmask[grp] = nval
    key = (group_offset + ai) * (f_n + tf + 1) + ti
    prev_key = np.where(ti - tf >= 0, (group_offset + ai) * (f_n + tf + 1) + (ti - tf), -1)
    return {
        "hist": hist.astype(np.float32),
        "hist_mask": hmask.astype(np.float32),
        "nbr": nbr.astype(np.float32),
        "nbr_mask": nmask.astype(np.float32),
        "agent": agent,
        "future": fut.astype(np.float32),
        "scale": fr.scale.astype(np.float32),
        "origin": fr.origin,
        "rot": fr.rot,
        "scene": np.full(n, scene_index, np.int64),
        "group": group_offset + ai,
        "key": key,
        "prev_key": prev_key,
    }


def build_samples(
    recordings: list[tuple[CrowdScenario, SceneMaps, Navigator]],
    cfg: SimulatorNetConfig,
    *,
    time_reversal: bool = True,
    stride: int = 1,
) -> SampleSet:
    """Samples of all recordings (tracks at ``cfg.fps``, world metres).

    Args:
        recordings: (tracks, scene maps, navmesh) triples.
        cfg: Network/geometry configuration (T_h, T_f, neighbours, horizon).
        time_reversal: Also add every recording played backwards (the goal
            becomes the first position) - a valid augmentation for walking.
        stride: Keep every ``stride``-th frame as a sample origin.
    """
    parts: list[dict[str, np.ndarray[Any, Any]]] = []
    maps: list[SceneMaps] = []
    group_offset = 0
    for tracks, m, nav in recordings:
        if abs(tracks.fps - cfg.fps) > 1e-9:
            raise ValidationError(f"tracks are at {tracks.fps} fps; resample them to {cfg.fps} fps first")
        maps.append(m)
        for rev in (False, True) if time_reversal else (False,):
            tr = dense_tracks(tracks, reverse=rev)
            part = _recording_samples(tr, nav, cfg, scene_index=len(maps) - 1, group_offset=group_offset, stride=stride)
            group_offset += tr.valid.shape[0]
            if part is not None:
                parts.append(part)
    if not parts:
        raise ValidationError(f"no agent in the training recordings is seen for {cfg.future + 1} consecutive frames")
    cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    keys = cat.pop("key")
    ss = SampleSet(maps=maps, **cat)
    # position of each sample's previous segment (t - T_f) among the samples, -1 if none
    order = np.argsort(keys, kind="stable")
    pos_in = np.searchsorted(keys[order], ss.prev_key)
    pos_in = np.clip(pos_in, 0, keys.size - 1)
    found = (ss.prev_key >= 0) & (keys[order][pos_in] == ss.prev_key)
    ss.prev_key = np.where(found, order[pos_in], -1)
    return ss


def fit_state_model(
    samples: SampleSet,
    cfg: SimulatorNetConfig,
    *,
    seed: int,
    max_points: int = 40000,
) -> tuple[FloatArray, FloatArray]:
    """Fit the B behaviour states and label every sample (in place).

    Returns:
        (centres (B, D), anchors (B, T_f, 2)): K-means centres in the
        clustering space and each state's mean normalised segment.
    """
    feats = normalise_segments(samples.future.astype(np.float64), samples.scale.astype(np.float64), cfg.state_mode)
    flip = samples.future.astype(np.float64) * np.array([1.0, -1.0])
    feats_flip = normalise_segments(flip, samples.scale.astype(np.float64), cfg.state_mode)
    rng = np.random.default_rng(seed)
    both = np.concatenate([feats, feats_flip])  # flips are valid samples: symmetric states
    pick = rng.choice(both.shape[0], size=min(max_points, both.shape[0]), replace=False)
    centres = fit_states(both[pick], cfg.n_states, seed=rng)
    samples.state = assign_states(feats, centres)
    samples.state_flip = assign_states(feats_flip, centres)
    b = cfg.n_states
    pk = samples.prev_key
    samples.prev = np.where(pk >= 0, samples.state[np.maximum(pk, 0)], b)
    samples.prev_flip = np.where(pk >= 0, samples.state_flip[np.maximum(pk, 0)], b)
    z = samples.future.astype(np.float64) / samples.scale[:, None, None]
    zf = z * np.array([1.0, -1.0])
    lab = np.concatenate([samples.state, samples.state_flip])
    zz = np.concatenate([z, zf])
    anchors = np.stack([zz[lab == s].mean(axis=0) if (lab == s).any() else np.zeros(z.shape[1:]) for s in range(b)])
    return centres, anchors
