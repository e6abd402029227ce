"""The population rule: how many agents a window emits (the target chain and its block stratification).

The paper draws ``N_P ~ Categorical(P)`` afresh every window and emits
``max(N_P - N_current, 0)`` (:func:`paper_count`). A stream with a
:class:`PopulationState` instead follows a target whose stationary law is P
(:func:`next_quantile`, :func:`chain_count`); why, and what it changes, is in
docs/emitter.md ("Population").
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from crowdes._types import FloatArray
from crowdes.emitter._config import FEEDBACK_CAP, FEEDBACK_GAIN, LEAVE_RATE, MAX_LEAVE
from crowdes.navmesh import NavMesh
from crowdes.params import AgentParams

__all__ = [
    "PopulationState",
    "block_latent_rho",
    "block_length",
    "chain_count",
    "feedback_update",
    "next_quantile",
    "paper_count",
    "update_leave_fraction",
]


@dataclass
class PopulationState:
    """The population rule's memory of one stream (one generation run).

    The target is ``N_P = F_P^-1(u)``, a quantile of P. With
    ``EmitterConfig.population_block`` = 1, ``u = Phi(z)`` for an AR(1) latent
    Gaussian ``z' = rho z + sqrt(1 - rho^2) eps`` (``rho`` =
    ``EmitterConfig.population_correlation`` per window), so every window's target
    is distributed as P. With blocks of B windows (:func:`block_length`) the
    latent is drawn B steps at a time, with the correlation of
    :func:`block_latent_rho`, and replaced by its ranks: the window with the k-th
    smallest ``z`` of the block gets ``u = (k + U) / B`` (``U`` uniform), so each
    block samples P stratified, in the latent's order. ``z`` has its own generator
    (seeded once per stream from the caller's), so runs with the same seed and
    different P follow the same quantile path.

    New agents appear spread over the window and a short trip can end inside it;
    the rule targets the population at the window's end, so the number asked
    from the model is ``(N_P - N_staying) / (1 - f)`` (stochastically rounded),
    ``f`` the running share of recently emitted agents whose trip (navmesh length
    / pace) ended inside their own window.

    With ``EmitterConfig.population_rule = "feedback"`` (the default) the count
    also subtracts ``FEEDBACK_GAIN`` (0.5) x ``excess``, the integral of the realised error: every window
    adds (the realised count) - (the previous window's target), clipped
    (:func:`feedback_update`). A low target cannot remove agents (the ratchet of
    ``max(N_P - N_staying, 0)``); the integral makes up for it by emitting fewer
    in later windows, so the realised time-average follows P's mean. An over-count
    drains only as its agents leave, so the integral's upper clip grows with
    ``stay_windows``, the running mean stay (navmesh trip / pace) of new agents in windows.

    Attributes:
        z: The latent Gaussian (None = start a new stream at the next window).
        target: The last target ``N_P`` (agents).
        leave_fraction: Running share ``f`` in [0, 1] of new agents leaving within their window.
        stay_windows: Running mean stay of new agents (navmesh trip length / pace), in windows
            (0 = none emitted yet).
        rng: The stream's own generator for ``z``, the block jitter and the rounding.
        quantiles: The quantiles ``u`` in [0, 1) still to use in the current block.
        excess: The integral of (realised - target), agents x windows (feedback rule).
        aimed: The target the last window aimed at (None: do not score the next window,
            e.g. after the warm-up, which aims at half).
        observed: The realised count of the last window, set by the caller: its mean
            over the window's frames (the generation run sets it); None = the agents
            present at the new window's start.

    """

    z: float | None = None
    target: int | None = None
    leave_fraction: float = 0.0
    stay_windows: float = 0.0
    rng: torch.Generator | None = field(default=None, repr=False)
    quantiles: list[float] = field(default_factory=list, repr=False)
    excess: float = 0.0
    aimed: int | None = None
    observed: float | None = None


def block_length(population_block: int, rho: float) -> int:
    """Windows per stratified block: ``population_block``, longer for a persistent target.

    A block must be long against the target's correlation time
    ``(1 + rho) / (1 - rho)`` windows, else ranking inside it cuts the persistence
    (each block must visit all of P): at least 10 correlation times.

    >>> block_length(20, 0.3), block_length(20, 0.95)
    (20, 390)
    """
    if population_block == 1:
        return 1
    return max(population_block, math.ceil(10.0 * (1.0 + rho) / max(1.0 - rho, 1e-3)))


@functools.lru_cache(maxsize=64)
def block_latent_rho(rho: float, block: int) -> float:
    """The latent AR(1) correlation whose within-block ranks have lag-1 correlation ``rho``.

    Ranking B latent steps against each other removes the block's common level, so
    their ranks persist less than the latent does. Solved by bisection on a fixed
    Monte-Carlo sample (common random numbers, its own seed: deterministic; about
    0.1 s once per (rho, B)); the lag-1 pairs of one period are the B - 1 inside a
    block and the one across its boundary.
    """
    if rho <= 0.0:
        return 0.0
    rng = np.random.default_rng(20261214)
    n = max(64, 80_000 // block)  # blocks sampled: the same number of pairs for any B
    eps = rng.standard_normal((n, 2 * block))
    jitter = rng.random((n, 2 * block))

    def lag1(r: float) -> float:
        z = np.empty_like(eps)
        z[:, 0] = eps[:, 0]
        c = math.sqrt(1.0 - r * r)
        for i in range(1, 2 * block):
            z[:, i] = r * z[:, i - 1] + c * eps[:, i]
        u = np.concatenate([np.argsort(np.argsort(z[:, k * block:(k + 1) * block], axis=1), axis=1)
                            for k in (0, 1)], axis=1)
        u = (u + jitter) / block - 0.5
        return float(np.mean(u[:, :block] * u[:, 1:block + 1]) * 12.0)

    lo, hi = rho, 0.995
    if lag1(hi) <= rho:
        return hi
    for _ in range(20):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if lag1(mid) < rho else (lo, mid)
    return 0.5 * (lo + hi)


def next_quantile(state: PopulationState, generator: torch.Generator | None, *, rho: float,
                  population_block: int, new_stream: bool) -> float:
    """The next window's quantile ``u`` of P on the stream's path (see :class:`PopulationState`).

    Args:
        state: The stream's state (updated in place).
        generator: The caller's generator; one draw from it seeds a new stream.
        rho: ``EmitterConfig.population_correlation``.
        population_block: ``EmitterConfig.population_block``.
        new_stream: Start a new stream (reseed, forget the latent and the leave fraction).

    Returns:
        ``u`` in [0, 1].
    """
    if new_stream:
        seed = int(torch.randint(0, 2**62, (1,), generator=generator).item())
        state.rng = torch.Generator().manual_seed(seed)
        state.z = None
        state.leave_fraction = 0.0
        state.stay_windows = 0.0
        state.quantiles = []
        state.excess, state.aimed = 0.0, None
    assert state.rng is not None

    def step(r: float) -> float:  # the AR(1) latent's next value (a fresh stream: its stationary draw)
        eps = float(torch.randn((), generator=state.rng, dtype=torch.float64))
        z = eps if state.z is None else r * state.z + math.sqrt(max(1.0 - r * r, 0.0)) * eps
        state.z = z
        return z

    if int(population_block) == 1:
        return 0.5 * math.erfc(-step(rho) / math.sqrt(2.0))  # Phi(z)
    b = block_length(int(population_block), rho)
    if not state.quantiles:  # a new block: the ranks of B latent steps, one per stratum of P
        r = block_latent_rho(rho, b)
        zs = np.array([step(r) for _ in range(b)])
        rank = np.argsort(np.argsort(zs, kind="stable"), kind="stable")
        jitter = torch.rand(b, generator=state.rng, dtype=torch.float64).numpy()
        state.quantiles = ((rank + jitter) / b).tolist()
    return float(state.quantiles.pop(0))


def paper_count(probs: FloatArray, n_current: int, generator: torch.Generator | None) -> int:
    """The paper's rule: ``max(N_P - N_current, 0)`` with ``N_P ~ Categorical(probs)`` drawn afresh."""
    p = torch.as_tensor(probs, dtype=torch.float64)
    n_p = int(torch.multinomial(p, 1, generator=generator).item())
    return max(n_p - int(n_current), 0)


def chain_count(state: PopulationState, probs: FloatArray, n_current: int, u: float, *,
                excess: float = 0.0) -> int:
    """Agents to emit for the stream's target ``F_P^-1(u)``, corrected for within-window departures.

    Sets ``state.target``; ``(N_P - N_current - excess) / (1 - f)`` (at least 0) stochastically
    rounded with ``state.rng`` (``f`` = ``state.leave_fraction``, capped; ``excess``: the feedback
    rule's integral, :func:`feedback_update`, 0 for the chain rule).
    """
    cdf = np.cumsum(probs)
    state.target = int(min(np.searchsorted(cdf, u * cdf[-1], side="left"), cdf.size - 1))
    n = max(state.target - int(n_current) - float(excess), 0.0)
    # ask for more to make up for new agents that will leave before the window ends
    v = float(torch.rand((), generator=state.rng, dtype=torch.float64))
    return math.floor(n / (1.0 - min(state.leave_fraction, MAX_LEAVE)) + v)


def feedback_update(state: PopulationState, probs: FloatArray, n_present: int) -> float:
    """Score the last window: fold (its realised count) - (its target) into ``state.excess``.

    The realised count is ``state.observed`` (the last window's mean count, then
    cleared) where the caller set it, else ``n_present``.

    Called at the start of a window, before its target is drawn. The integral is
    clipped below at -:data:`FEEDBACK_CAP` x (P's 99th percentile, at least 1 agent), so a target the
    crowd cannot reach (a full scene, a hook that drops agents) does not wind it up
    without bound, and above at that times ``max(1, state.stay_windows)``: an over-count
    (the ratchet: a low target cannot remove agents) drains only as its agents leave,
    and a clip shorter than their stay forgets part of it, so the realised mean ran
    above P on maps whose trips last many windows (a 200 m x 120 m street grid, trips
    of 2-3 min: +27-33 % with the symmetric clip; docs/emitter.md, "Population").

    Args:
        state: The stream's state (``excess`` updated in place).
        probs: (K,) P, the law of the target (agents 0 .. K-1).
        n_present: Agents in the scene now (walking).

    Returns:
        The integral to subtract from this window's count (agents).
    """
    if state.aimed is not None:
        cdf = np.cumsum(probs)
        cap = FEEDBACK_CAP * max(float(np.searchsorted(cdf, 0.99 * cdf[-1], side="left")), 1.0)
        seen = float(n_present) if state.observed is None else float(state.observed)
        state.excess = min(max(state.excess + (seen - state.aimed), -cap), cap * max(1.0, state.stay_windows))
    state.observed = None
    return FEEDBACK_GAIN * state.excess


def update_leave_fraction(state: PopulationState, navmesh: NavMesh, agents: Sequence[AgentParams],
                          t_end: float, *, window_s: float | None = None) -> None:
    """Fold the share of ``agents`` whose trip (navmesh length / pace) ends before ``t_end`` (s) into ``f``,
    and, given the window's length ``window_s`` (s), their mean trip in windows into ``stay_windows``
    (the first batch of a stream sets it)."""
    st = np.array([a.start for a in agents])
    en = np.array([a.end for a in agents])
    length = navmesh.path_length(st, en, snap=True)
    length = np.where(np.isfinite(length), length, np.linalg.norm(en - st, axis=1))
    trip = length / np.array([a.pace for a in agents])
    gone = np.array([a.start_time for a in agents]) + trip < t_end
    state.leave_fraction += LEAVE_RATE * (float(gone.mean()) - state.leave_fraction)
    if window_s is not None and window_s > 0:
        stay = float(np.mean(trip)) / float(window_s)
        rate = 1.0 if state.stay_windows <= 0.0 else LEAVE_RATE
        state.stay_windows += rate * (stay - state.stay_windows)
