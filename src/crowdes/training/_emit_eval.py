"""Evaluation of the emitter on held-out recordings (used by ``benchmarks/bench_emitter.py``).

* :func:`evaluate_layout` -- held-out map BCE and population-count EMD of the
  layout net next to a non-learned prior (appearance along the walkable image
  border, population map = walkable area, population ~ Poisson with mean
  proportional to the walkable area).
* :func:`rollout` -- emitter-only generation over a recording's length: the
  warm-up window, then one emission per window; agents walk their navmesh
  shortest path at their pace (an ideal walker stands in for the simulator,
  so the emitter is measured on its own).
* :func:`emitter_emds` -- exact EMDs (POT) between generated and real agents:
  joint (start, end) in metres (4-D), start points, paces, inter-arrival times
  and the per-second population count.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import ot
import torch

from crowdes._types import FloatArray
from crowdes.emitter import CurrentCrowd, Emitter, SamplingOptions, blur_normalise
from crowdes.params import AgentParams
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene
from crowdes.training._emit_data import layout_labels, relabel_semantics

__all__ = ["AgentSet", "agent_set_from_tracks", "emitter_emds", "evaluate_layout", "rollout"]


def _bce(p: FloatArray, y: FloatArray) -> float:
    p = np.clip(p, 1e-4, 1 - 1e-4)
    return float(-np.mean(y * np.log(p) + (1 - y) * np.log(1 - p)))


def _emd_counts(p: FloatArray, q: FloatArray) -> float:
    """W1 between two distributions on 0..K-1 (sum of |CDF differences|)."""
    n = max(p.size, q.size)
    pp = np.zeros(n)
    qq = np.zeros(n)
    pp[: p.size] = p / p.sum()
    qq[: q.size] = q / q.sum()
    return float(np.abs(np.cumsum(pp) - np.cumsum(qq)).sum())


def _poisson(mean: float, k: int) -> FloatArray:
    n = np.arange(k)
    lp = n * math.log(max(mean, 1e-9)) - mean - np.array([math.lgamma(v + 1) for v in n])
    p = np.exp(lp - lp.max())
    out: FloatArray = p / p.sum()
    return out


def prior_layout(scene_maps: FloatArray, *, blur_cells: float, border_cells: int = 2) -> tuple[FloatArray, FloatArray]:
    """Non-learned (M_A, M_P): walkable cells near the image border; walkable area."""
    walk = scene_maps[0] > 0.5
    r = walk.shape[0]
    near = np.zeros_like(walk)
    near[:border_cells] = near[-border_cells:] = True
    near[:, :border_cells] = near[:, -border_cells:] = True
    a = (walk & near).astype(np.float64)
    if a.sum() == 0:
        a = walk.astype(np.float64)
    del r
    return blur_normalise(a, blur_cells), blur_normalise(scene_maps[0], blur_cells)


def evaluate_layout(emitter: Emitter, recording: Any, *, seed: int = 0) -> dict[str, float]:
    """Held-out layout quality of ``emitter`` on one recording vs the non-learned prior.

    Returns:
        ``bce_a, bce_p`` (learned M_A, M_P), ``prior_bce_a, prior_bce_p``,
        ``bce_a_7class, bce_p_7class`` (learned, on a random 7-class relabelling
        of the same map), ``pop_emd, prior_pop_emd`` (agents), ``pop_mean_pred,
        prior_pop_mean, pop_mean_true``.
    """
    cfg = emitter.layout_net.config
    fps = emitter.config.fps
    tracks = recording.tracks if recording.tracks.fps == fps else recording.tracks.resample(fps)
    scene = recording.scene
    lay = emitter.layout(scene)
    y_a, y_p, hist = layout_labels(tracks, scene, resolution=cfg.resolution, max_population=cfg.max_population,
                                   blur_cells=emitter.config.map_blur_cells)
    pa, pp = prior_layout(lay.scene_maps, blur_cells=emitter.config.map_blur_cells)
    walk_m2 = float((lay.cell_area_m2 * lay.scene_maps[0]).sum())
    prior_p = _poisson(emitter.stats.density_per_m2 * walk_m2, cfg.max_population)
    # the same map with random 7-class semantics (the network has to ignore the relabelling)
    rel = relabel_semantics(lay.scene_maps, np.random.default_rng(seed))
    from crowdes.models.layout import LayoutNet

    s = LayoutNet.scene_scalars(walk_m2, float(lay.cell_area_m2.sum()))[None].to(emitter.device)
    with torch.no_grad():
        m7, _ = emitter.layout_net(torch.from_numpy(rel.astype(np.float32))[None].to(emitter.device), s)
    m7n = torch.sigmoid(m7[0]).cpu().numpy().astype(np.float64)
    k = np.arange(cfg.max_population)
    return {
        "bce_a": _bce(lay.appearance, y_a), "bce_p": _bce(lay.population_map, y_p),
        "prior_bce_a": _bce(pa, y_a), "prior_bce_p": _bce(pp, y_p),
        "bce_a_7class": _bce(m7n[0], y_a), "bce_p_7class": _bce(m7n[1], y_p),
        "pop_emd": _emd_counts(lay.population_probs, hist), "prior_pop_emd": _emd_counts(prior_p, hist),
        "pop_mean_pred": float((lay.population_probs * k).sum()), "prior_pop_mean": float((prior_p * k).sum()),
        "pop_mean_true": float((hist * k).sum()),
    }


@dataclass(frozen=True)
class AgentSet:
    """Agents of a scenario for the emitter-level EMDs (world metres, seconds).

    Attributes:
        start: (N, 2) start points of the agents that appear and leave inside the recording.
        end: (N, 2) their end points.
        pace: (N,) their paces (m/s).
        arrivals: (A,) sorted appearance times (s) of all agents appearing after time 0.
        population: (S,) agents present at each whole second 0..S-1.
    """

    start: FloatArray
    end: FloatArray
    pace: FloatArray
    arrivals: FloatArray
    population: FloatArray


def agent_set_from_tracks(tracks: CrowdScenario, *, n_frames: int) -> AgentSet:
    """The real agents of a recording (tracks at any fps, world metres)."""
    fps = tracks.fps
    s_idx, e_idx = tracks.agent_bounds
    f0, f1 = tracks.frame[s_idx], tracks.frame[e_idx - 1]
    xy = tracks.xy
    full = (f0 > 0) & (f1 < n_frames - 1) & (f1 > f0)
    paces = []
    for s, e in zip(s_idx[full].tolist(), e_idx[full].tolist(), strict=True):
        length = float(np.sum(np.linalg.norm(np.diff(xy[s:e], axis=0), axis=1)))
        paces.append(length / ((tracks.frame[e - 1] - tracks.frame[s]) / fps))
    n_sec = math.floor((n_frames - 1) / fps) + 1
    secs = np.arange(n_sec)
    pop = np.array([np.sum((f0 / fps <= s) & (f1 / fps >= s)) for s in secs], dtype=np.float64)
    return AgentSet(
        start=xy[s_idx[full]], end=xy[e_idx[full] - 1], pace=np.asarray(paces),
        arrivals=np.sort(f0[f0 > 0] / fps).astype(np.float64), population=pop,
    )


def rollout(
    emitter: Emitter, scene: Scene, *, n_frames: int, seed: int, diffusion: bool = True,
    num_inference_steps: int | None = None, paper_rule: bool = False,
) -> tuple[AgentSet, dict[str, float]]:
    """Emitter-only generation of ``n_frames`` frames (at the emitter fps) after a warm-up window.

    With ``paper_rule`` the population rule counts every current agent;
    otherwise the emitter is told the current agents' goals and paces and
    counts only those still present at the window's end.

    Returns:
        (agents, timing) with ``timing["emit_ms_per_window"]``.
    """
    fps = emitter.config.fps
    w = emitter.config.window_frames
    lay = emitter.layout(scene)
    nm = lay.navmesh
    gen = torch.Generator().manual_seed(seed)
    sampling = SamplingOptions(diffusion=diffusion, num_inference_steps=num_inference_steps)
    params: list[AgentParams] = []
    durations: list[float] = []
    t_emit = 0.0
    n_win = 0
    total = n_frames + w
    for k in range(math.ceil(total / w)):
        t = k * w / fps
        if params:
            st = np.array([p.start_time for p in params])
            du = np.array(durations)
            alive = np.flatnonzero((st <= t) & (st + du > t))
        else:
            alive = np.zeros(0, dtype=np.int64)
        if alive.size:
            s = np.array([params[i].start for i in alive.tolist()])
            g = np.array([params[i].end for i in alive.tolist()])
            dist = np.array([params[i].pace * (t - params[i].start_time) for i in alive.tolist()])
            cur = nm.control_points(s, g, dist)
            paces = np.array([params[i].pace for i in alive.tolist()])
        else:
            cur, g, paces = np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)
        crowd = CurrentCrowd(cur) if paper_rule else CurrentCrowd(cur, g, paces)
        t0 = time.perf_counter()
        new = emitter.emit(scene, lay, crowd, k * w, w, generator=gen, warmup=(k == 0), sampling=sampling)
        t_emit += time.perf_counter() - t0
        n_win += 1
        if new:
            s = np.array([p.start for p in new])
            g = np.array([p.end for p in new])
            length = nm.path_length(s, g)
            straight = np.linalg.norm(g - s, axis=1)
            length = np.where(np.isfinite(length), length, straight)
            for p, ln in zip(new, length.tolist(), strict=True):
                params.append(p)
                durations.append(max(ln / p.pace, 1.0 / fps))
    off = w / fps  # the warm-up window is discarded: scenario time 0 = end of warm-up
    horizon = n_frames / fps
    st = np.array([p.start_time for p in params]) - off
    en = st + np.array(durations)
    starts = np.array([p.start for p in params]).reshape(-1, 2)
    ends = np.array([p.end for p in params]).reshape(-1, 2)
    paces = np.array([p.pace for p in params])
    appear = (st >= 0) & (st < horizon - 1.0 / fps)
    full = appear & (en < horizon - 1.0 / fps)
    n_sec = math.floor((n_frames - 1) / fps) + 1
    secs = np.arange(n_sec)
    pop = np.array([np.sum((st <= s) & (en >= s)) for s in secs], dtype=np.float64)
    agents = AgentSet(start=starts[full], end=ends[full], pace=paces[full],
                      arrivals=np.sort(st[appear]), population=pop)
    return agents, {"emit_ms_per_window": 1000.0 * t_emit / max(n_win, 1)}


def _emd_nd(a: FloatArray, b: FloatArray) -> float:
    if a.shape[0] == 0 or b.shape[0] == 0:
        return float("nan")
    m = ot.dist(a, b, metric="euclidean")
    return float(ot.emd2(np.full(a.shape[0], 1.0 / a.shape[0]), np.full(b.shape[0], 1.0 / b.shape[0]), m,
                         numItermax=10_000_000))


def _emd_1d(a: FloatArray, b: FloatArray) -> float:
    if a.size == 0 or b.size == 0:
        return float("nan")
    return float(ot.wasserstein_1d(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64), p=1))


def emitter_emds(gen: AgentSet, real: AgentSet) -> dict[str, float]:
    """EMDs between generated and real agents (metres, m/s, seconds, agents)."""
    return {
        "joint": _emd_nd(np.hstack([gen.start, gen.end]), np.hstack([real.start, real.end])),
        "start": _emd_nd(gen.start, real.start),
        "pace": _emd_1d(gen.pace, real.pace),
        "interarrival": _emd_1d(np.diff(gen.arrivals), np.diff(real.arrivals)),
        "population": _emd_1d(gen.population, real.population),
        "pop_mean_gen": float(gen.population.mean()) if gen.population.size else float("nan"),
        "pop_mean_real": float(real.population.mean()) if real.population.size else float("nan"),
        "n_gen": float(gen.start.shape[0]),
        "n_real": float(real.start.shape[0]),
    }
