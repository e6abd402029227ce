"""Sampling pieces of the emitter: the sampler interface, the M_A-based draws, and raw vectors -> agents.

A raw agent vector is the 7 numbers of :data:`~crowdes.emitter.AGENT_FIELDS`
(type id, appearance time in the window 0..1, pace m/s, start and end as
image-normalised ``(u, v)``).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
import torch

from crowdes._types import FloatArray
from crowdes.emitter._config import DEFAULT_PACE_RANGE, EmitterStats
from crowdes.emitter._features import uv_to_world
from crowdes.emitter._layout import Layout, appearance_at, appearance_weights, island_fix
from crowdes.params import AgentParams, AgentType
from crowdes.scene import Scene

__all__ = ["Sampler", "guided_pick", "raw_to_agents", "sample_ablation", "sample_cells"]


@runtime_checkable
class Sampler(Protocol):
    """A reverse-diffusion scheduler, as :class:`~crowdes.models.scheduler.DDIMScheduler` and
    :class:`~crowdes.models.scheduler.DPMSolverMultistepScheduler` are.

    The denoiser predicts the noise; the scheduler chooses the timesteps and takes
    the steps (:class:`~crowdes.models.scheduler.AgentDiffusionPipeline` runs the loop).
    """

    def set_timesteps(self, num_inference_steps: int) -> torch.Tensor:
        """Choose and return the (S,) decreasing int64 timesteps of a run of S steps."""
        ...

    def step(self, model_output: torch.Tensor, t: int, sample: torch.Tensor, *, eta: float = 0.0,
             generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """One reverse step from timestep ``t``: ``(x_prev, x0_pred)``."""
        ...


def sample_cells(weights: FloatArray, n: int, generator: torch.Generator | None) -> FloatArray:
    """(n, 2) normalised points: cells of the (R, R) ``weights`` drawn in proportion, uniform inside."""
    r = weights.shape[0]
    p = torch.as_tensor(weights.reshape(-1), dtype=torch.float64)
    idx = torch.multinomial(p, n, replacement=True, generator=generator).numpy()
    jitter = torch.rand((n, 2), generator=generator, dtype=torch.float64).numpy()
    uv: FloatArray = (np.stack([idx % r, idx // r], axis=1) + jitter) / r
    return uv


def sample_ablation(stats: EmitterStats, layout: Layout, n: int, generator: torch.Generator | None) -> FloatArray:
    """(n, 7) raw vectors without the diffusion model: starts and ends from M_A, types and paces from
    the training statistics, uniform appearance times."""
    wts = appearance_weights(layout)
    starts = sample_cells(wts, n, generator)
    ends = sample_cells(wts, n, generator)
    tp = torch.as_tensor(stats.type_probs, dtype=torch.float64)
    types = torch.multinomial(tp, n, replacement=True, generator=generator).numpy()
    u = torch.rand(n, generator=generator, dtype=torch.float64).numpy()
    paces = np.empty(n)
    for i, (t, q) in enumerate(zip(types.tolist(), u.tolist(), strict=True)):
        qs = np.asarray(stats.pace_quantiles.get(str(t), ()), dtype=np.float64)
        paces[i] = np.interp(q, np.linspace(0, 1, qs.size), qs) if qs.size else 1.2
    times = torch.rand(n, generator=generator, dtype=torch.float64).numpy()
    return np.column_stack([types, times, paces, starts, ends])


def guided_pick(layout: Layout, raw: FloatArray, generator: torch.Generator | None) -> FloatArray:
    """(k, n, 7) candidate raw vectors -> (n, 7): per agent slot one candidate, drawn with probability
    proportional to M_A(start) x M_A(end)."""
    k, n = raw.shape[0], raw.shape[1]
    w = appearance_at(layout, raw[..., 3:7].reshape(k, n, 2, 2)).prod(axis=-1)
    pick = torch.multinomial(torch.as_tensor(w.T), 1, generator=generator)[:, 0].numpy()
    chosen: FloatArray = raw[pick, np.arange(n)]
    return chosen


def raw_to_agents(scene: Scene, layout: Layout, stats: EmitterStats, raw: FloatArray, window_start: int,
                  w: int, fps: float) -> list[AgentParams]:
    """(N, 7) raw vectors -> validated agents in world metres.

    Types go to the nearest one seen in training, paces are clipped to the type's
    range, appearance frames to ``[0, w - 1]``; starts and ends are projected onto
    the walkable area and an end in another island than its start is moved into
    the start's (:func:`~crowdes.emitter._layout.island_fix`).
    """
    seen = [t for t in range(3) if stats.type_probs[t] > 0] or [0]
    # each of the 3 type ids -> the nearest one that occurred in training
    nearest = np.array([min(seen, key=lambda s, t=t: abs(s - t)) for t in range(3)])  # type: ignore[misc]
    types = nearest[np.clip(np.rint(raw[:, 0]), 0, 2).astype(np.int64)]
    paces = raw[:, 2].copy()
    for t in range(3):
        lo, hi = stats.pace_range.get(str(t), DEFAULT_PACE_RANGE[t])
        sel = types == t
        paces[sel] = np.clip(np.nan_to_num(paces[sel], nan=lo), lo, hi)
    # appearance frame in [0, w-1]: nothing falls off the window's end
    frames = np.clip(np.floor(np.nan_to_num(raw[:, 1], nan=0.5) * w), 0, w - 1).astype(np.int64)
    uv_s = np.nan_to_num(raw[:, 3:5], nan=0.5)
    uv_e = np.nan_to_num(raw[:, 5:7], nan=0.5)
    n = raw.shape[0]
    # starts and ends in one call each (both maps are per point)
    se = layout.navmesh.nearest_walkable(uv_to_world(scene, np.concatenate([uv_s, uv_e])))
    starts = se[:n]
    ends = island_fix(layout, starts, se[n:])
    out = []
    for i in range(raw.shape[0]):
        out.append(AgentParams(
            agent_type=AgentType(int(types[i])), pace=float(paces[i]),
            start_time=(window_start + int(frames[i])) / fps,
            start=(float(starts[i, 0]), float(starts[i, 1])),
            end=(float(ends[i, 0]), float(ends[i, 1])),
        ))
    return out

