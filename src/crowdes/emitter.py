"""The crowd emitter: who enters the scene, when, where from, where to, how fast.

:class:`Emitter` bundles the three learned/derived pieces of the paper's crowd
emitter (section 3.2):

* the spatial layout (:meth:`Emitter.layout`): from the scene's walkable and
  semantic maps the :class:`~crowdes.models.layout.LayoutNet` predicts an
  appearance map M_A, a population density map M_P and the population
  distribution P over 0..K-1 agents (cached per scene);
* population sampling: each window a target ``N_P`` distributed as P (a
  chain per stream with the window-to-window persistence of the training
  recordings, :class:`PopulationState`) and
  ``max(N_P - N_current, 0)`` new agents (half in the warm-up window);
* the conditional diffusion model (:class:`~crowdes.models.denoiser.AgentDenoiser`,
  sampled by :class:`~crowdes.models.scheduler.DPMSolverMultistepScheduler` or
  :class:`~crowdes.models.scheduler.DDIMScheduler`) that generates the new
  agents' type, appearance time, pace, start and end *jointly*, conditioned on
  the maps and on where the current agents are. Its starts and ends are used
  (projected onto the walkable area, start and end in the same walkable
  island) -- never replaced by samples from M_A, unless the ``diffusion=False``
  ablation is asked for. M_A enters as a per-agent start proposal (a
  denoiser input) and as guidance (candidate sets resampled by M_A at their
  starts and ends).

Coordinates: the networks see positions normalised to the image,
``(u, v) = (col / width, row / height)``; everything returned is in world
metres. Times: ``window_start`` / ``window_frames`` are frames at the emitter's
``fps`` (5 by default); :attr:`AgentParams.start_time` is seconds.
"""

from __future__ import annotations

import functools
import json
import math
import weakref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
import torch.nn.functional as F
from pydantic import BaseModel, ConfigDict, Field, field_validator
from scipy import ndimage

from crowdes._types import FloatArray, IntArray
from crowdes.errors import CheckpointError, SceneError, ValidationError
from crowdes.models.denoiser import AgentDenoiser, DenoiserConfig
from crowdes.models.layout import LayoutNet, LayoutNetConfig
from crowdes.models.scheduler import (
    AgentDiffusionPipeline,
    DDIMScheduler,
    DPMSolverMultistepScheduler,
    SchedulerConfig,
)
from crowdes.navmesh import NavMesh
from crowdes.params import AgentParams, AgentType, normalised_shares
from crowdes.scene import Scene, SemanticClass

__all__ = [
    "AGENT_FIELDS",
    "CHECKPOINT_VERSION",
    "Emitter",
    "EmitterConfig",
    "EmitterStats",
    "Layout",
    "PopulationState",
    "block_length",
    "cell_areas",
    "global_condition",
    "positions_map",
    "scene_input_maps",
    "snap_beside",
]

CHECKPOINT_VERSION = 1
AGENT_FIELDS = ("agent_type", "time", "pace", "start_u", "start_v", "end_u", "end_v")
"""The 7 numbers per agent the diffusion model generates (before z-scoring):
type id, appearance time in the window (0..1), pace (m/s), start and end in
image-normalised coordinates (0..1)."""

_N_SEM = len(SemanticClass)
_WEIGHTS = "emitter.pt"
_CONFIG = "config.json"
_DEFAULT_PACE_RANGE = {0: (0.05, 3.5), 1: (0.5, 10.0), 2: (0.5, 20.0)}
_MAX_LEAVE = 0.5  # cap of the within-window departure correction (at most 2x the agents)
_LEAVE_RATE = 0.2  # update rate of the running leave fraction


def block_length(population_block: int, rho: float) -> int:
    """Windows per stratified block: ``population_block``, longer for a persistent target.

    A block must be long against the target's correlation time
    ``(1 + rho) / (1 - rho)`` windows, else ranking inside it cuts the persistence
    (each block must visit all of P): at least 10 correlation times (rho = 0.3:
    19 windows, so the default 20 applies; GCS's fitted 0.948: 375 windows, about an
    hour, where a shorter run keeps the plain chain's persistence).

    >>> block_length(20, 0.3), block_length(20, 0.95)
    (20, 390)
    """
    if population_block == 1:
        return 1
    return max(population_block, math.ceil(10.0 * (1.0 + rho) / max(1.0 - rho, 1e-3)))


@functools.lru_cache(maxsize=64)
def _block_latent_rho(rho: float, block: int) -> float:
    """The latent AR(1) correlation whose within-block ranks have lag-1 correlation ``rho``.

    Ranking B latent steps against each other removes the block's common level, so
    their ranks persist less than the latent does (rho = 0.3, B = 20: lag-1 0.21).
    Solved by bisection on a fixed Monte-Carlo sample (common random numbers,
    its own seed: deterministic; about 0.1 s once per (rho, B)); the lag-1 pairs
    of one period are the B - 1 inside a block and the one across its boundary.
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


class EmitterConfig(BaseModel):
    """Emission settings (stored in ``config.json``).

    Attributes:
        fps: Frame rate of the emitter's windows (frames per second).
        window_frames: Default T_w, frames per window.
        max_agents: Padding size: most agents emitted in one window.
        sampler: The reverse-diffusion solver: ``"dpmpp_2m"``
            (:class:`~crowdes.models.scheduler.DPMSolverMultistepScheduler`,
            DPM-Solver++(2M) from SNR 0.02, deterministic; the default) or
            ``"ddim"`` (:class:`~crowdes.models.scheduler.DDIMScheduler`, from
            t = M-1; what checkpoints saved before this field was added use).
        num_inference_steps: Default sampler steps (network evaluations per
            window): 5 (with ``"dpmpp_2m"`` as good as DDIM's 10 on the held-out
            ETH/UCY scenes, at half the cost).
        eta: Default DDIM stochasticity (0 = deterministic; ``"ddim"`` only).
        map_blur_cells: Gaussian sigma (cells) of the M_A / M_P labels.
        population_correlation: Per-window correlation ``rho`` of the latent
            Gaussian behind the stream's target population ``N_P`` (its law
            is P for any value in [0, 1)); 0 = an independent draw every window
            (the paper; see :class:`PopulationState`). ``crowdes train
            emitter`` fits it on the training recordings (the window-to-window
            persistence of their population,
            :func:`crowdes.training._emit_data.fit_population_correlation`):
            0.26-0.34 on the ETH/UCY splits, hence the default 0.3.
        population_block: Windows per stratified block of the target's
            quantile path (see :class:`PopulationState`; longer where the
            fitted ``population_correlation`` needs it, :func:`block_length`):
            within each block the quantiles of ``N_P`` cover P's strata once
            each, in the order of the AR(1) latent, so that even a short run's
            crowd sizes follow P. 1 = the plain AR(1) quantile chain (what
            checkpoints used before this field; a 12-minute run's mean crowd
            then varied by 0.6-1.1 agents from seed to seed on the ETH/UCY test
            scenes, 0.2-0.4 with 20). Must be 1 or >= 3.
        guidance_candidates: Appearance-map guidance of the diffusion model:
            draw this many candidate sets per window (one batch, the
            condition encoded once) and keep, for each agent slot, one
            candidate with probability proportional to M_A at its start times
            M_A at its end. This samples the product of the diffusion model's
            distribution and the layout's appearance likelihood; every start
            and end is still the diffusion model's. 1 = off; 4 by default
            (on the held-out ETH/UCY scenes it lowered the start EMD on 4 of 5
            splits for about +25 % CPU per window).
        group_size_probs: Probability of a group of 1, 2, 3, ... people
            walking together (per group, not per agent). The agents a window
            emits are split into groups of sizes drawn from this law; the
            diffusion model generates one agent per group (its type, time,
            pace, start and end) and the other members walk beside it: same
            type and pace, start and end offset sideways by
            ``group_spacing_m`` (alternating sides), appearance up to a few
            ``group_time_s`` later. ``(1.0,)`` = no groups (checkpoints saved
            before this field). ``crowdes train emitter`` fits it on the
            training recordings (:func:`crowdes.training._emit_data.fit_groups`:
            35-57 % of the ETH/UCY pedestrians walk in groups, mostly pairs).
        group_spacing_m: Side-by-side distance between group members in metres.
        group_time_s: Mean delay in seconds between the appearance of a group's
            first member and each other one (half-normal).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    fps: float = Field(default=5.0, gt=0.0)
    window_frames: int = Field(default=50, ge=1)
    max_agents: int = Field(default=64, ge=1)
    sampler: Literal["ddim", "dpmpp_2m"] = "dpmpp_2m"
    num_inference_steps: int = Field(default=5, ge=1)
    eta: float = Field(default=0.0, ge=0.0, le=1.0)
    map_blur_cells: float = Field(default=1.0, ge=0.0)
    population_correlation: float = Field(default=0.3, ge=0.0, lt=1.0)
    population_block: int = Field(default=20, ge=1, le=1000)
    guidance_candidates: int = Field(default=4, ge=1, le=32)
    group_size_probs: tuple[float, ...] = Field(default=(1.0,), min_length=1, max_length=8)
    group_spacing_m: float = Field(default=0.75, gt=0.0, le=5.0)
    group_time_s: float = Field(default=0.15, ge=0.0, le=10.0)

    @field_validator("population_block")
    @classmethod
    def _check_block(cls, v: int) -> int:
        if v == 2:
            raise ValueError("population_block must be 1 (no blocks) or at least 3 windows, got 2")
        return v

    @field_validator("group_size_probs")
    @classmethod
    def _check_group_sizes(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        return normalised_shares(v, "group_size_probs")


@dataclass
class PopulationState:
    """The population rule's memory of one stream (one generation run).

    The paper draws ``N_P ~ Categorical(P)`` afresh every window and emits
    ``max(N_P - N_current, 0)``. Agents live longer than a window, so a low
    draw cannot remove anyone while a high draw adds agents at once: the
    realised population ratchets towards the upper quantiles of P (measured on
    the ETH split, without the departure correction below: P's mean 15.5,
    realised 19.5). Here the target is a Markov chain whose stationary law is
    P: ``N_P = F_P^-1(Phi(z))``
    (the P-quantile of a latent Gaussian) with ``z`` an AR(1) process,
    ``z' = rho z + sqrt(1 - rho^2) eps`` (``rho`` =
    ``EmitterConfig.population_correlation`` per window, fitted on the
    training recordings). Each window's target is distributed exactly as P,
    so the time-average follows P. Measured (test scenes of ZARA1 and HOTEL,
    4 seeds x 15 min): realised mean population / P's mean = 1.00 and 1.07
    with rho = 0, 1.01 and 1.06 with rho = 0.3 (the fitted value), but 0.82
    and 0.68 with rho = 0.9 (a slow target leaves long stretches below it).
    Where agents stay several windows a fast-changing target does ratchet
    (agents living 4 windows, P half 2 / half 10: realised 8.0 with rho = 0.3,
    6 with 0.9; tests/test_emitter.py). ``z`` has
    its own generator (seeded once per stream from the caller's), so two runs
    with the same seed and different P (a population multiplier, a schedule)
    follow the same quantile path.

    Stratified blocks (B = ``EmitterConfig.population_block`` windows, 20 by
    default, longer for a slow chain: :func:`block_length`): the plain chain
    leaves a finite run's crowd sizes far from P by chance (a 12-minute run is
    72 windows; with rho = 0.3 the mean quantile of a run varies by about 0.15
    sd, and one seed in 20 on the HOTEL test scene ran at 7.8 agents for P's
    5.0). So the latent path is drawn B windows at a time and replaced by its
    ranks: the window with the k-th smallest ``z`` of the block gets the
    quantile ``u = (k + U) / B`` (``U`` uniform), ``N_P = F_P^-1(u)``. Each
    block's targets then sample P stratified (one draw from each 1/B of its
    mass, so the time-average over a block is P exactly), and their order
    follows the latent path. Ranking removes the block's common level, which
    lowers the persistence (latent rho = 0.3, B = 20: lag-1 of the quantiles
    0.21), so the latent runs with the correlation whose ranks have lag-1 =
    the fitted rho (:func:`_block_latent_rho`: 0.43 for 0.3; measured lag-1
    0.31, lag-2 0.06 vs the plain chain's 0.29 / 0.09). B = 20 (200 s) rather
    than 10, which needs a latent 0.63 and leaves lag-2 at 0.02. Measured
    against P itself (no ground truth involved: exact EMD between a run's
    per-second counts and P, 20 seeds per ETH/UCY test scene, full pipeline;
    ``benchmarks/bench_population.py``): B = 1 -> 20 lowers it
    from 0.79 / 0.82 / 0.68 / 1.14 / 1.10 to 0.51 / 0.47 / 0.62 / 0.57 /
    0.57 agents (HOTEL, ETH, UNIV, ZARA1, ZARA2), and the seed-to-seed sd of
    a run's mean crowd from 0.68 / 0.58 / 0.56 / 1.07 / 0.82 to 0.27 / 0.17 /
    0.39 / 0.35 / 0.29 agents.

    New agents appear spread over the window and a short trip can end before
    the window does; the rule targets the population at the window's end, so
    the number asked from the model is ``(N_P - N_staying) / (1 - f)``
    (stochastically rounded), where ``f`` is the running share of recently
    emitted agents whose trip (navmesh length / pace) ended inside their own
    window.

    Attributes:
        z: The latent Gaussian (None = start a new stream at the next window).
        target: The last target ``N_P``.
        leave_fraction: Running share ``f`` of new agents leaving within their window.
        rng: The stream's own generator for ``z`` and the rounding.
        quantiles: The quantiles ``u`` still to use in the current block.
    """

    z: float | None = None
    target: int | None = None
    leave_fraction: float = 0.0
    rng: torch.Generator | None = field(default=None, repr=False)
    quantiles: list[float] = field(default_factory=list, repr=False)


class EmitterStats(BaseModel):
    """Training statistics the emitter needs at run time (stored in ``config.json``).

    Attributes:
        mean: (7,) mean of the agent vector (:data:`AGENT_FIELDS`).
        std: (7,) standard deviation (floored, so constant fields stay finite).
        type_probs: (3,) share of each :class:`AgentType` among training agents.
        pace_quantiles: Per type id (as text): 101 pace quantiles (m/s), empty if unseen.
        pace_range: Per type id: (low, high) pace clip range in m/s.
        density_per_m2: Mean agents per walkable square metre in training (prior).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    mean: tuple[float, ...]
    std: tuple[float, ...]
    type_probs: tuple[float, float, float]
    pace_quantiles: dict[str, tuple[float, ...]]
    pace_range: dict[str, tuple[float, float]]
    density_per_m2: float = Field(gt=0.0)


# ---------------------------------------------------------------------------- maps


def cell_areas(scene: Scene, resolution: int) -> FloatArray:
    """(R, R) world area in m^2 of each cell of the R x R grid over the image."""
    r = resolution
    cols = np.linspace(0.0, scene.width, r + 1)
    rows = np.linspace(0.0, scene.height, r + 1)
    gc, gr = np.meshgrid(cols, rows)
    w = scene.pixels_to_world(np.stack([gc.ravel(), gr.ravel()], axis=1)).reshape(r + 1, r + 1, 2)
    a, b, c, d = w[:-1, :-1], w[:-1, 1:], w[1:, 1:], w[1:, :-1]
    x = np.stack([a[..., 0], b[..., 0], c[..., 0], d[..., 0]])
    y = np.stack([a[..., 1], b[..., 1], c[..., 1], d[..., 1]])
    area: FloatArray = 0.5 * np.abs(np.sum(x * np.roll(y, -1, axis=0) - np.roll(x, -1, axis=0) * y, axis=0))
    return area


def scene_input_maps(scene: Scene, resolution: int) -> FloatArray:
    """(9, R, R) network input M_S: walkable fraction, 7 class fractions, known flag.

    The class channels are zero when ``scene.semantics_known`` is False (a bare
    walkable mask says nothing about classes).

    Raises:
        SceneError: the scene has no walkable/semantic map.
    """
    if scene.walkable is None or scene.semantic is None:
        raise SceneError(
            f"scene {scene.name or ''!s}: the emitter needs a walkable or semantic map "
            "(build the scene with Scene.from_semantic / from_walkable / from_image)"
        )
    walk = torch.from_numpy(np.ascontiguousarray(scene.walkable, dtype=np.float32))[None, None]
    chans = [F.adaptive_avg_pool2d(walk, resolution)[0, 0]]
    if scene.semantics_known:
        sem = torch.from_numpy(np.asarray(scene.semantic, dtype=np.int64))
        onehot = F.one_hot(sem, _N_SEM).permute(2, 0, 1).to(torch.float32)[None]
        chans.extend(F.adaptive_avg_pool2d(onehot, resolution)[0])
        flag = 1.0
    else:
        chans.extend(torch.zeros(_N_SEM, resolution, resolution))
        flag = 0.0
    chans.append(torch.full((resolution, resolution), flag))
    return torch.stack(chans).numpy().astype(np.float64)


def positions_map(uv: FloatArray, resolution: int) -> FloatArray:
    """(R, R) binary map M_D of the cells holding at least one of the (N, 2) normalised points."""
    m = np.zeros((resolution, resolution), dtype=np.float64)
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    ok = np.all((uv >= 0.0) & (uv < 1.0), axis=1)
    if ok.any():
        ij = np.floor(uv[ok] * resolution).astype(np.int64)
        m[ij[:, 1], ij[:, 0]] = 1.0
    return m


def global_condition(width_m: float, height_m: float, n_new: int, n_current: int) -> FloatArray:
    """(4,) scene-level scalars of the denoiser: log scene size (m), log set sizes."""
    return np.array(
        [math.log(max(width_m, 1e-3)) / 3.0, math.log(max(height_m, 1e-3)) / 3.0,
         math.log1p(n_new) / 3.0, math.log1p(n_current) / 3.0],
        dtype=np.float64,
    )


def scene_extent_m(scene: Scene) -> tuple[float, float]:
    """Mean world length (m) of the image's horizontal and vertical edges."""
    w, h = scene.width, scene.height
    c = scene.pixels_to_world(np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]]))
    width_m = 0.5 * (np.linalg.norm(c[1] - c[0]) + np.linalg.norm(c[2] - c[3]))
    height_m = 0.5 * (np.linalg.norm(c[3] - c[0]) + np.linalg.norm(c[2] - c[1]))
    return float(width_m), float(height_m)


@dataclass(frozen=True, eq=False)
class Layout:
    """The spatial layout of one scene (maps on an R x R grid over the image).

    Attributes:
        scene_maps: (9, R, R) M_S input (walkable, 7 class fractions, known flag).
        appearance: (R, R) M_A in [0, 1]: where agents appear / leave.
        population_map: (R, R) M_P in [0, 1]: where agents are.
        population_probs: (K,) P: probability of 0..K-1 agents in the scene.
        cell_area_m2: (R, R) world area of each cell, m^2.
        navmesh: The scene's walkable navigation mesh (world metres).
        extent_m: (width, height) of the image in metres.
    """

    scene_maps: FloatArray
    appearance: FloatArray
    population_map: FloatArray
    population_probs: FloatArray
    cell_area_m2: FloatArray
    navmesh: NavMesh
    extent_m: tuple[float, float]
    _centroids: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def resolution(self) -> int:
        """R."""
        return int(self.appearance.shape[0])

    @property
    def expected_population(self) -> float:
        """Mean of P (agents)."""
        return float(np.dot(np.arange(self.population_probs.size), self.population_probs))

    def condition_maps(self, current_uv: FloatArray) -> FloatArray:
        """(12, R, R) C_e = {M_S, M_A, M_P, M_D} for current agents at (N, 2) normalised positions."""
        r = self.resolution
        return np.concatenate(
            [self.scene_maps, self.appearance[None], self.population_map[None],
             positions_map(current_uv, r)[None]]
        )

    def with_probs(self, probs: Any) -> Layout:
        """A copy with another population distribution P (e.g. a user's)."""
        p = np.asarray(probs, dtype=np.float64).reshape(-1)
        if p.size < 1 or not np.all(np.isfinite(p)) or (p < 0).any() or p.sum() <= 0:
            raise ValidationError(f"population probabilities must be finite, >= 0 and not all 0, got {p[:8]}")
        return Layout(self.scene_maps, self.appearance, self.population_map, p / p.sum(),
                      self.cell_area_m2, self.navmesh, self.extent_m)


# ---------------------------------------------------------------------------- emitter


class Emitter:
    """Crowd emitter: layout prediction, population sampling and diffusion emission.

    Args:
        layout_net: The spatial layout network.
        denoiser: The agent denoiser.
        scheduler: The noise schedule (``num_train_timesteps`` must match training).
        stats: Training statistics (z-scoring, pace ranges, ablation samplers).
        config: Emission settings.
    """

    def __init__(
        self,
        layout_net: LayoutNet,
        denoiser: AgentDenoiser,
        scheduler: DDIMScheduler,
        stats: EmitterStats,
        config: EmitterConfig | None = None,
        *,
        training_info: dict[str, Any] | None = None,
    ) -> None:
        self.layout_net = layout_net.eval()
        self.denoiser = denoiser.eval()
        self.scheduler = scheduler
        self._pipelines = {
            "ddim": AgentDiffusionPipeline(self.denoiser, scheduler),
            "dpmpp_2m": AgentDiffusionPipeline(self.denoiser, DPMSolverMultistepScheduler(scheduler.config)),
        }
        self.stats = stats
        self.config = config or EmitterConfig()
        self.training_info = dict(training_info or {})
        self.device = torch.device("cpu")
        self._mean = np.asarray(stats.mean, dtype=np.float64)
        self._std = np.asarray(stats.std, dtype=np.float64)
        self._layouts: weakref.WeakKeyDictionary[Scene, Layout] = weakref.WeakKeyDictionary()
        # population-rule state per stream, keyed by the stream's generator (see emit)
        self._pop_states: weakref.WeakKeyDictionary[torch.Generator, PopulationState] = (
            weakref.WeakKeyDictionary()
        )

    @property
    def pipeline(self) -> AgentDiffusionPipeline:
        """The sampling loop of ``config.sampler``."""
        return self._pipelines[self.config.sampler]

    # -------------------------------------------------------------- persistence
    def to(self, device: str | torch.device) -> Emitter:
        """Move the networks to ``device`` (``"cpu"``, ``"cuda"``...); returns self."""
        dev = torch.device(device)
        self.layout_net.to(dev)
        self.denoiser.to(dev)
        self.device = dev
        return self

    def save_pretrained(self, path: str | Path) -> None:
        """Write ``config.json`` (versioned) and ``emitter.pt`` (weights) into directory ``path``."""
        d = Path(path)
        d.mkdir(parents=True, exist_ok=True)
        cfg = {
            "format": "crowdes-emitter",
            "version": CHECKPOINT_VERSION,
            "emitter": self.config.model_dump(),
            "layout_net": self.layout_net.config.model_dump(),
            "denoiser": self.denoiser.config.model_dump(),
            "scheduler": self.scheduler.config.model_dump(),
            "stats": self.stats.model_dump(),
            "training": self.training_info,
        }
        (d / _CONFIG).write_text(json.dumps(cfg, indent=1), encoding="utf-8")
        state = {
            "layout_net": {k: v.detach().cpu() for k, v in self.layout_net.state_dict().items()},
            "denoiser": {k: v.detach().cpu() for k, v in self.denoiser.state_dict().items()},
        }
        torch.save(state, d / _WEIGHTS)

    @classmethod
    def from_pretrained(cls, path: str | Path, *, device: str | torch.device | None = None) -> Emitter:
        """Load a checkpoint directory written by :meth:`save_pretrained`.

        Raises:
            CheckpointError: missing files, unknown format/version, inconsistent weights.
        """
        d = Path(path)
        cfg_path = d / _CONFIG
        if not cfg_path.is_file() or not (d / _WEIGHTS).is_file():
            raise CheckpointError(f"{d}: not an emitter checkpoint (need {_CONFIG} and {_WEIGHTS})")
        try:
            cfg = json.loads(cfg_path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise CheckpointError(f"{cfg_path}: unreadable config: {exc}") from None
        if not isinstance(cfg, dict) or cfg.get("format") != "crowdes-emitter":
            raise CheckpointError(f"{cfg_path}: not a crowdes emitter config (format {cfg.get('format')!r})")
        if cfg.get("version") != CHECKPOINT_VERSION:
            raise CheckpointError(
                f"{cfg_path}: checkpoint version {cfg.get('version')!r} is not supported "
                f"(this crowdes reads version {CHECKPOINT_VERSION})"
            )
        try:
            layout_net = LayoutNet(LayoutNetConfig(**cfg["layout_net"]))
            denoiser = AgentDenoiser(DenoiserConfig(**cfg["denoiser"]))
            scheduler = DDIMScheduler(SchedulerConfig(**cfg["scheduler"]))
            stats = EmitterStats(**cfg["stats"])
            # checkpoints saved before the sampler field chose their steps for DDIM
            config = EmitterConfig(**{"sampler": "ddim", **cfg["emitter"]})
        except (KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(f"{cfg_path}: invalid config: {exc}") from None
        try:
            state = torch.load(d / _WEIGHTS, map_location="cpu", weights_only=True)
            layout_net.load_state_dict(state["layout_net"])
            denoiser.load_state_dict(state["denoiser"])
        except (OSError, RuntimeError, KeyError, EOFError) as exc:
            raise CheckpointError(f"{d / _WEIGHTS}: weights do not match the config: {exc}") from None
        em = cls(layout_net, denoiser, scheduler, stats, config, training_info=cfg.get("training"))
        if device is not None:
            em.to(device)
        return em

    # ------------------------------------------------------------------ layout
    def layout(self, scene: Scene, *, navmesh: NavMesh | None = None) -> Layout:
        """Predict (and cache, per scene object) the spatial layout of ``scene``.

        Args:
            scene: A scene with a walkable or semantic map.
            navmesh: The scene's navmesh if already built (else built from
                ``scene.walkable`` with the scene's homography).
        """
        cached = self._layouts.get(scene)
        if cached is not None:
            return cached
        r = self.layout_net.config.resolution
        maps_in = scene_input_maps(scene, r)
        areas = cell_areas(scene, r)
        walk_m2 = float((areas * maps_in[0]).sum())
        if walk_m2 <= 0:
            raise SceneError(f"scene {scene.name or ''!s} has no walkable area")
        scal = LayoutNet.scene_scalars(walk_m2, float(areas.sum()))[None].to(self.device)
        x = torch.from_numpy(maps_in.astype(np.float32))[None].to(self.device)
        with torch.no_grad():
            maps, logp = self.layout_net(x, scal)
        m = torch.sigmoid(maps[0]).cpu().numpy().astype(np.float64)
        probs = logp[0].exp().cpu().numpy().astype(np.float64)
        if navmesh is None:
            assert scene.walkable is not None  # checked by scene_input_maps
            navmesh = NavMesh.from_mask(scene.walkable, homography=scene.homography)
        lay = Layout(
            scene_maps=maps_in, appearance=m[0], population_map=m[1], population_probs=probs / probs.sum(),
            cell_area_m2=areas, navmesh=navmesh, extent_m=scene_extent_m(scene),
        )
        self._layouts[scene] = lay
        return lay

    # ---------------------------------------------------------------- emission
    def sample_population(
        self, layout: Layout, n_current: int, *, generator: torch.Generator | None = None,
        warmup: bool = False, state: PopulationState | None = None,
    ) -> int:
        """Number of agents to emit in a window: ``max(N_P - N_current, 0)``.

        ``N_P ~ Categorical(P)``, drawn afresh without a ``state`` (the paper);
        with a ``state`` the target is the stream's slowly mixing chain with
        stationary law P and the count makes up for new agents expected to
        leave within the window (see :class:`PopulationState`; a new stream
        starts at ``warmup=True``). Half (rounded up) in the warm-up window; at
        most ``config.max_agents``.
        """
        probs = torch.as_tensor(layout.population_probs, dtype=torch.float64)
        if state is None:
            n_p = int(torch.multinomial(probs, 1, generator=generator).item())
            n = max(n_p - int(n_current), 0)
        else:
            u = self._next_quantile(state, generator, new_stream=warmup or state.z is None or state.rng is None)
            cdf = np.cumsum(layout.population_probs)
            state.target = int(min(np.searchsorted(cdf, u * cdf[-1], side="left"), cdf.size - 1))
            n = max(state.target - int(n_current), 0)
            # ask for more to make up for new agents that will leave before the window ends
            v = float(torch.rand((), generator=state.rng, dtype=torch.float64))
            n = math.floor(n / (1.0 - min(state.leave_fraction, _MAX_LEAVE)) + v)
        if warmup:
            n = (n + 1) // 2
        return min(n, self.config.max_agents)

    def _next_quantile(self, state: PopulationState, generator: torch.Generator | None, *,
                       new_stream: bool) -> float:
        """The next window's quantile ``u`` of P on the stream's path (see :class:`PopulationState`)."""
        rho = float(self.config.population_correlation)
        if new_stream:
            seed = int(torch.randint(0, 2**62, (1,), generator=generator).item())
            state.rng = torch.Generator().manual_seed(seed)
            state.z = None
            state.leave_fraction = 0.0
            state.quantiles = []
        assert state.rng is not None

        def step(r: float) -> float:  # the AR(1) latent's next value (a fresh stream: its stationary draw)
            eps = float(torch.randn((), generator=state.rng, dtype=torch.float64))
            z = eps if state.z is None else r * state.z + math.sqrt(max(1.0 - r * r, 0.0)) * eps
            state.z = z
            return z

        if int(self.config.population_block) == 1:
            return 0.5 * math.erfc(-step(rho) / math.sqrt(2.0))  # Phi(z)
        b = block_length(int(self.config.population_block), rho)
        if not state.quantiles:  # a new block: the ranks of B latent steps, one per stratum of P
            r = _block_latent_rho(rho, b)
            zs = np.array([step(r) for _ in range(b)])
            rank = np.argsort(np.argsort(zs, kind="stable"), kind="stable")
            jitter = torch.rand(b, generator=state.rng, dtype=torch.float64).numpy()
            state.quantiles = ((rank + jitter) / b).tolist()
        return float(state.quantiles.pop(0))

    def emit(
        self,
        scene: Scene,
        layout: Layout,
        current_positions: Any,
        window_start: int,
        window_frames: int | None = None,
        controls: Any = None,
        generator: torch.Generator | None = None,
        *,
        warmup: bool = False,
        n_agents: int | None = None,
        diffusion: bool = True,
        num_inference_steps: int | None = None,
        eta: float | None = None,
        current_goals: Any = None,
        current_paces: Any = None,
        population_state: PopulationState | None = None,
        group_size_probs: Any = None,
    ) -> list[AgentParams]:
        """Emit the agents entering during one window.

        Args:
            scene: The scene (for the pixel <-> world mapping).
            layout: ``self.layout(scene)`` (or a modified copy).
            current_positions: (N, 2) world positions of the agents in the scene now.
            window_start: First frame of the window (at ``config.fps``, from frame 0).
            window_frames: Frames in the window (default ``config.window_frames``).
            controls: Reserved for user controls (the facade's ``Controls``); must be None.
            generator: CPU ``torch.Generator``: all randomness comes from it.
            warmup: Warm-up window (emit half the population; the caller discards it).
            n_agents: Emit exactly this many agents instead of sampling the population.
            diffusion: False = ablation: starts/ends from M_A, types/paces from
                training statistics, uniform appearance times.
            num_inference_steps: Sampler steps (default ``config.num_inference_steps``).
            eta: DDIM stochasticity (default ``config.eta``; ``"ddim"`` sampler only).
            current_goals: Optional (N, 2) goals of the current agents, with
                ``current_paces`` (N,) m/s: then ``N_current`` in the population
                rule counts only the agents that will still be in the scene at the
                window's end (remaining navmesh path / pace > window length), so
                that agents about to leave are replaced in time and the population
                follows P instead of settling below it. Without them, all current
                agents count (the paper's rule).
            population_state: The stream's :class:`PopulationState` (the
                persistent target ``N_P``). Default: one kept per ``generator``
                object (a stream = one generator, reset by ``warmup=True``), so
                a caller that passes the same generator window after window gets
                the persistent target without passing anything; with
                ``generator=None`` and no state, ``N_P`` is redrawn every window.
            group_size_probs: Law of the group sizes 1, 2, ... for this call
                (default ``config.group_size_probs``; ``(1.0,)`` = no groups).

        Returns:
            Validated :class:`AgentParams`, world metres, ``start_time`` in seconds,
            every appearance frame inside ``[window_start, window_start + window_frames)``;
            members of a group share a ``group_id`` (0, 1, ... within the call; the
            group's first member comes first).
        """
        if controls is not None:
            raise ValidationError("Emitter.emit: controls are not supported yet; pass controls=None")
        w = self.config.window_frames if window_frames is None else window_frames
        if isinstance(w, bool) or int(w) != w or int(w) < 1:
            raise ValidationError(f"window_frames must be a positive integer, got {window_frames!r}")
        w = int(w)
        if isinstance(window_start, bool) or int(window_start) != window_start or window_start < 0:
            raise ValidationError(f"window_start must be an integer frame >= 0, got {window_start!r}")
        cur = np.asarray(current_positions, dtype=np.float64)
        if cur.size == 0:
            cur = np.zeros((0, 2))
        if cur.ndim != 2 or cur.shape[1] != 2 or not np.all(np.isfinite(cur)):
            raise ValidationError(
                f"current_positions must be a finite (N, 2) array of world metres, got shape {cur.shape}"
            )
        state = None
        if n_agents is None:
            n_count = cur.shape[0]
            if current_goals is not None or current_paces is not None:
                n_count = self._n_staying(layout, cur, current_goals, current_paces, w / self.config.fps)
            state = population_state
            if state is None and generator is not None:
                state = self._pop_states.get(generator)
                if state is None:
                    state = self._pop_states[generator] = PopulationState()
            n = self.sample_population(layout, n_count, generator=generator, warmup=warmup, state=state)
        else:
            if isinstance(n_agents, bool) or int(n_agents) != n_agents or n_agents < 0:
                raise ValidationError(f"n_agents must be a non-negative integer, got {n_agents!r}")
            n = min(int(n_agents), self.config.max_agents)
        if n == 0:
            return []
        cur_uv = self._world_to_uv(scene, cur)
        sizes = self._group_sizes(n, generator, group_size_probs)
        if diffusion:
            raw = self._sample_diffusion(layout, cur_uv, sizes.size, generator,
                                         num_inference_steps or self.config.num_inference_steps,
                                         self.config.eta if eta is None else float(eta))
        else:
            raw = self._sample_ablation(layout, sizes.size, generator)
        groups = None
        if sizes.size < n:
            raw = self._expand_groups(scene, layout, raw, sizes, w, generator)
            gid = np.repeat(np.arange(sizes.size), sizes)
            groups = np.where(sizes[gid] > 1, gid, -1)
        out = self._postprocess(scene, layout, raw, int(window_start), w, generator)
        if groups is not None:  # window-local group index of each member of a group of 2+
            out = [a if g < 0 else a.model_copy(update={"group_id": int(g)}) for a, g in zip(out, groups.tolist(),
                                                                                          strict=True)]
        if state is not None and out:
            st = np.array([a.start for a in out])
            en = np.array([a.end for a in out])
            length = layout.navmesh.path_length(st, en, snap=True)
            length = np.where(np.isfinite(length), length, np.linalg.norm(en - st, axis=1))
            t_end = (int(window_start) + w) / self.config.fps
            gone = np.array([a.start_time for a in out]) + length / np.array([a.pace for a in out]) < t_end
            state.leave_fraction += _LEAVE_RATE * (float(gone.mean()) - state.leave_fraction)
        return out

    # --------------------------------------------------------------- internals
    def _group_sizes(self, n: int, generator: torch.Generator | None, probs: Any = None) -> IntArray:
        """Split ``n`` agents into groups with sizes drawn from ``probs`` (default
        ``config.group_size_probs``; the last group cut to fit). Without groups: ``n`` ones, no
        random draw."""
        if probs is None:
            probs = self.config.group_size_probs
        else:
            probs = EmitterConfig(group_size_probs=tuple(probs)).group_size_probs  # validated
        if len(probs) == 1 or max(probs[1:]) == 0.0:
            return np.ones(n, dtype=np.int64)
        draw = torch.multinomial(torch.tensor(probs, dtype=torch.float64), n, replacement=True,
                                 generator=generator).numpy() + 1
        ends = np.cumsum(draw)
        k = int(np.searchsorted(ends, n))  # groups 0..k cover n agents
        sizes = draw[: k + 1].copy()
        sizes[-1] -= int(ends[k]) - n
        return sizes.astype(np.int64)

    def _expand_groups(
        self, scene: Scene, layout: Layout, lead: FloatArray, sizes: IntArray, w: int,
        generator: torch.Generator | None,
    ) -> FloatArray:
        """(G, 7) raw vectors of the groups' first members -> (sum(sizes), 7): the others walk
        beside them (same type and pace; start and end shifted sideways in world metres by
        multiples of ``group_spacing_m``, alternating sides, on the other side where that is
        not walkable ground of the same island, else on the first member's point; a
        half-normal appearance delay)."""
        cfg = self.config
        nav = layout.navmesh
        rep = np.repeat(np.arange(sizes.size), sizes)
        rank = np.concatenate([np.arange(k) for k in sizes.tolist()])
        out = lead[rep].copy()
        follow = np.flatnonzero(rank > 0)
        delay = torch.randn(follow.size, generator=generator, dtype=torch.float64).abs().numpy()
        out[follow, 1] = np.minimum(out[follow, 1] + delay * cfg.group_time_s * cfg.fps / w, 1.0 - 0.5 / w)
        g = sizes.size
        world = nav.nearest_walkable(self._uv_to_world(
            scene, np.nan_to_num(np.concatenate([lead[:, 3:5], lead[:, 5:7]]), nan=0.5)))
        ws, we = world[:g], world[g:]
        d = we - ws
        norm = np.linalg.norm(d, axis=1, keepdims=True)
        side = np.where(norm > 1e-6, np.column_stack([-d[:, 1], d[:, 0]]) / np.maximum(norm, 1e-6), [[0.0, 1.0]])
        r = rank[follow]
        shift = (np.where(r % 2 == 1, 1.0, -1.0) * ((r + 1) // 2) * cfg.group_spacing_m)[:, None] * side[rep[follow]]
        home = nav.component(ws)[rep[follow]]
        for col, base in ((3, ws), (5, we)):
            p0 = base[rep[follow]]
            best = p0.copy()
            todo = np.ones(follow.size, dtype=bool)
            for sign in (1.0, -1.0):  # this side, else the other
                snap, ok = snap_beside(nav, p0 + sign * shift, home, 0.25 * cfg.group_spacing_m)
                ok &= todo
                best[ok] = snap[ok]
                todo &= ~ok
            out[follow, col:col + 2] = self._world_to_uv(scene, best)
        return out

    @staticmethod
    def _n_staying(layout: Layout, cur: FloatArray, goals: Any, paces: Any, seconds: float) -> int:
        if goals is None or paces is None:
            raise ValidationError("current_goals and current_paces must be given together")
        g = np.asarray(goals, dtype=np.float64).reshape(-1, 2) if np.size(goals) else np.zeros((0, 2))
        v = np.asarray(paces, dtype=np.float64).reshape(-1)
        if g.shape[0] != cur.shape[0] or v.shape[0] != cur.shape[0]:
            raise ValidationError(
                f"current_goals {g.shape} and current_paces {v.shape} must match current_positions {cur.shape}"
            )
        if not (np.all(np.isfinite(g)) and np.all(np.isfinite(v)) and np.all(v > 0)):
            raise ValidationError("current_goals must be finite and current_paces finite and > 0")
        if cur.shape[0] == 0:
            return 0
        length = layout.navmesh.path_length(cur, g, snap=True)
        length = np.where(np.isfinite(length), length, np.linalg.norm(g - cur, axis=1))
        return int(np.sum(length / v > seconds))

    @staticmethod
    def _world_to_uv(scene: Scene, xy: FloatArray) -> FloatArray:
        if xy.shape[0] == 0:
            return np.zeros((0, 2))
        px = scene.world_to_pixels(xy)
        return px / np.array([scene.width, scene.height], dtype=np.float64)

    @staticmethod
    def _uv_to_world(scene: Scene, uv: FloatArray) -> FloatArray:
        return scene.pixels_to_world(uv * np.array([scene.width, scene.height], dtype=np.float64))

    def _sample_diffusion(
        self, layout: Layout, cur_uv: FloatArray, n: int, generator: torch.Generator | None,
        steps: int, eta: float,
    ) -> FloatArray:
        cache = layout._centroids
        if "cond_static" not in cache:  # the maps of C_e that do not change between windows
            cache["cond_static"] = torch.from_numpy(layout.condition_maps(np.zeros((0, 2)))[:-1].astype(np.float32))
        m_d = torch.from_numpy(positions_map(cur_uv, layout.resolution).astype(np.float32))
        cond = torch.cat([cache["cond_static"], m_d[None]])[None].to(self.device)
        g = global_condition(layout.extent_m[0], layout.extent_m[1], n, cur_uv.shape[0])
        gc = torch.from_numpy(g.astype(np.float32))[None].to(self.device)
        mask = torch.ones((1, n), dtype=torch.bool, device=self.device)
        k = int(self.config.guidance_candidates)
        anchor = None
        if self.denoiser.config.start_anchor:
            # start proposals drawn from the scene's own M_A (walkable cells), one per candidate agent
            uv = self._sample_cells(self._appearance_weights(layout), k * n, generator).reshape(k, n, 2)
            anchor = torch.from_numpy(((uv - self._mean[3:5]) / self._std[3:5]).astype(np.float32)).to(self.device)
        z = self.pipeline(cond, gc, mask, num_inference_steps=steps, eta=eta, generator=generator,
                          num_samples=k, anchor=anchor)
        raw: FloatArray = z.cpu().numpy().astype(np.float64) * self._std + self._mean  # (k, n, 7)
        if k == 1:
            out: FloatArray = raw[0]
            return out
        w = self._appearance_at(layout, raw[..., 3:7].reshape(k, n, 2, 2)).prod(axis=-1)  # M_A(start) M_A(end)
        pick = torch.multinomial(torch.as_tensor(w.T), 1, generator=generator)[:, 0].numpy()
        chosen: FloatArray = raw[pick, np.arange(n)]
        return chosen

    @staticmethod
    def _appearance_at(layout: Layout, uv: FloatArray) -> FloatArray:
        """M_A (restricted to walkable cells, floored at 1e-3) at the cells of (..., 2) normalised points."""
        cache = layout._centroids
        if "ma" not in cache:
            cache["ma"] = np.maximum(layout.appearance * (layout.scene_maps[0] > 0), 1e-3)
        ma = cache["ma"]
        r = ma.shape[0]
        ij = np.floor(np.nan_to_num(uv, nan=-1.0) * r).astype(np.int64)
        ok = np.all((ij >= 0) & (ij < r), axis=-1)
        ij = np.clip(ij, 0, r - 1)
        val: FloatArray = np.where(ok, ma[ij[..., 1], ij[..., 0]], 1e-3)
        return val

    def _sample_cells(self, weights: FloatArray, n: int, generator: torch.Generator | None) -> FloatArray:
        r = weights.shape[0]
        p = torch.as_tensor(weights.reshape(-1), dtype=torch.float64)
        idx = torch.multinomial(p, n, replacement=True, generator=generator).numpy()
        jitter = torch.rand((n, 2), generator=generator, dtype=torch.float64).numpy()
        uv: FloatArray = (np.stack([idx % r, idx // r], axis=1) + jitter) / r
        return uv

    @staticmethod
    def _appearance_weights(layout: Layout) -> FloatArray:
        """M_A restricted to walkable cells (the walkable map if that is empty); cached per layout."""
        cache = layout._centroids
        if "wts" not in cache:
            wts = layout.appearance * (layout.scene_maps[0] > 0)
            cache["wts"] = wts if wts.sum() > 0 else layout.scene_maps[0].copy()
        out: FloatArray = cache["wts"]
        return out

    def _sample_ablation(self, layout: Layout, n: int, generator: torch.Generator | None) -> FloatArray:
        st = self.stats
        wts = self._appearance_weights(layout)
        starts = self._sample_cells(wts, n, generator)
        ends = self._sample_cells(wts, n, generator)
        tp = torch.as_tensor(st.type_probs, dtype=torch.float64)
        types = torch.multinomial(tp, n, replacement=True, generator=generator).numpy()
        u = torch.rand(n, generator=generator, dtype=torch.float64).numpy()
        paces = np.empty(n)
        for i, (t, q) in enumerate(zip(types.tolist(), u.tolist(), strict=True)):
            qs = np.asarray(st.pace_quantiles.get(str(t), ()), dtype=np.float64)
            paces[i] = np.interp(q, np.linspace(0, 1, qs.size), qs) if qs.size else 1.2
        times = torch.rand(n, generator=generator, dtype=torch.float64).numpy()
        return np.column_stack([types, times, paces, starts, ends])

    def _island_fix(self, layout: Layout, starts: FloatArray, ends: FloatArray) -> FloatArray:
        """Move ends that lie in another walkable island than their start into the start's island."""
        nm = layout.navmesh
        n = starts.shape[0]
        comp = nm.component(np.concatenate([starts, ends]))  # one call: the look-up is per point
        cs, ce = comp[:n], comp[n:]
        bad = np.flatnonzero((cs != ce) & (cs >= 0))
        if bad.size == 0:
            return ends
        cache = layout._centroids
        if "xy" not in cache:
            tri = np.asarray(nm.vertices)[np.asarray(nm.triangles)]
            cen = tri.mean(axis=1)
            cache["xy"] = cen
            cache["comp"] = nm.component(cen)
        cen, comp = cache["xy"], cache["comp"]
        ends = ends.copy()
        for i in bad.tolist():
            cand = cen[comp == cs[i]]
            if cand.shape[0] == 0:
                ends[i] = starts[i]
                continue
            ends[i] = cand[np.argmin(np.sum((cand - ends[i]) ** 2, axis=1))]
        return ends

    def _postprocess(
        self, scene: Scene, layout: Layout, raw: FloatArray, window_start: int, w: int,
        generator: torch.Generator | None,
    ) -> list[AgentParams]:
        st = self.stats
        seen = [t for t in range(3) if st.type_probs[t] > 0] or [0]
        # each of the 3 type ids -> the nearest one that occurred in training
        nearest = np.array([min(seen, key=lambda s, t=t: abs(s - t)) for t in range(3)])  # type: ignore[misc]
        types = nearest[np.clip(np.rint(raw[:, 0]), 0, 2).astype(np.int64)]
        paces = raw[:, 2].copy()
        for t in range(3):
            lo, hi = st.pace_range.get(str(t), _DEFAULT_PACE_RANGE[t])
            sel = types == t
            paces[sel] = np.clip(np.nan_to_num(paces[sel], nan=lo), lo, hi)
        # appearance frame in [0, w-1]: nothing falls off the window's end
        frames = np.clip(np.floor(np.nan_to_num(raw[:, 1], nan=0.5) * w), 0, w - 1).astype(np.int64)
        uv_s = np.nan_to_num(raw[:, 3:5], nan=0.5)
        uv_e = np.nan_to_num(raw[:, 5:7], nan=0.5)
        n = raw.shape[0]
        # starts and ends in one call each (both maps are per point)
        se = layout.navmesh.nearest_walkable(self._uv_to_world(scene, np.concatenate([uv_s, uv_e])))
        starts = se[:n]
        ends = self._island_fix(layout, starts, se[n:])
        fps = self.config.fps
        out = []
        for i in range(raw.shape[0]):
            out.append(AgentParams(
                agent_type=AgentType(int(types[i])), pace=float(paces[i]),
                start_time=(window_start + int(frames[i])) / fps,
                start=(float(starts[i, 0]), float(starts[i, 1])),
                end=(float(ends[i, 0]), float(ends[i, 1])),
            ))
        return out


def snap_beside(nav: NavMesh, points: FloatArray, home: Any, tol: float) -> tuple[FloatArray, Any]:
    """Snap (N, 2) world points (m) onto the walkable area and say which are usable beside someone.

    Args:
        nav: The scene's navmesh.
        points: (N, 2) candidate points (world metres).
        home: (N,) walkable island each point must lie on (``nav.component`` ids).
        tol: Largest snap distance (m): a point moved further was across a wall or off the map.

    Returns:
        ``(snapped, ok)``: (N, 2) snapped points and the (N,) mask of those moved by less
        than ``tol`` onto island ``home``.
    """
    snap = np.asarray(nav.nearest_walkable(points), dtype=np.float64)
    ok = (np.linalg.norm(snap - points, axis=1) < tol) & (nav.component(snap) == home)
    return snap, ok


def blur_normalise(counts: FloatArray, sigma: float) -> FloatArray:
    """Gaussian blur (sigma in cells) then divide by the maximum (all-zero stays zero)."""
    b = ndimage.gaussian_filter(np.asarray(counts, dtype=np.float64), sigma, mode="constant") if sigma > 0 else counts
    mx = float(b.max())
    return b / mx if mx > 0 else b
