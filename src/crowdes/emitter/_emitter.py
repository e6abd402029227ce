"""The :class:`Emitter`: checkpoints, the spatial layout, the population rule and the sampling of new agents.

:class:`Emitter` bundles the three pieces of the paper's crowd emitter (section 3.2):

* the spatial layout (:meth:`Emitter.layout`): from the scene's walkable and
  semantic maps the :class:`~crowdes.models.layout.LayoutNet` predicts an
  appearance map M_A, a population density map M_P and the population
  distribution P over 0..K-1 agents (cached per scene);
* population sampling (:meth:`Emitter.sample_population`): each window a target
  ``N_P`` distributed as P and ``max(N_P - N_current, 0)`` new agents (half in
  the warm-up window; see :class:`~crowdes.emitter.PopulationState`);
* the conditional diffusion model (:class:`~crowdes.models.denoiser.AgentDenoiser`,
  stepped by an injected or configured scheduler) that generates the new agents'
  type, appearance time, pace, start and end *jointly*, conditioned on the maps
  and on where the current agents are. Its starts and ends are projected onto
  the walkable area (start and end in the same walkable island), never replaced
  by samples from M_A unless the ``diffusion=False`` ablation is asked for. M_A
  enters (to ``EmitterConfig.appearance_power``) as a per-agent start proposal (a denoiser input) and as
  guidance (candidate sets resampled by M_A at their starts and ends).

Coordinates: the networks see ``(u, v) = (col / width, row / height)``; everything returned is in world
metres. Times: ``window_start`` / ``window_frames`` are frames at the emitter's ``fps``; ``start_time`` seconds.
"""

from __future__ import annotations

import json
import weakref
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch

from crowdes._types import FloatArray, IntArray
from crowdes.emitter._args import check_window, current_crowd, sampling_options
from crowdes.emitter._classes import walking_scene
from crowdes.emitter._config import CHECKPOINT_VERSION, EmitterConfig, EmitterStats, SamplingOptions
from crowdes.emitter._crowd import CurrentCrowd
from crowdes.emitter._features import (
    global_condition,
    positions_map,
    world_to_uv,
)
from crowdes.emitter._groups import expand_groups, group_ids, group_sizes
from crowdes.emitter._layout import Layout, appearance_weights
from crowdes.emitter._openings import snap_to_openings
from crowdes.emitter._population import (
    PopulationState,
    chain_count,
    feedback_update,
    next_quantile,
    paper_count,
    update_leave_fraction,
)
from crowdes.emitter._predict import predict_layout
from crowdes.emitter._sampling import (
    Sampler,
    guided_pick,
    raw_to_agents,
    sample_ablation,
    sample_cells,
)
from crowdes.errors import CheckpointError, ValidationError
from crowdes.models.cvae import AgentCVAE, CVAEPipeline
from crowdes.models.denoiser import AgentDenoiser, DenoiserConfig
from crowdes.models.layout import LayoutNet, LayoutNetConfig
from crowdes.models.scheduler import (
    AgentDiffusionPipeline,
    DDIMScheduler,
    DPMSolverMultistepScheduler,
    SchedulerConfig,
)
from crowdes.navmesh import NavMesh
from crowdes.params import AgentParams
from crowdes.scene import Scene

__all__ = ["BACKBONES", "Emitter"]

_WEIGHTS = "emitter.pt"
_CONFIG = "config.json"
BACKBONES = ("diffusion", "vae")
"""The emitter's generative backbones: the conditional diffusion model or the VAE baseline's CVAE."""


class Emitter:
    """Crowd emitter: layout prediction, population sampling and diffusion emission.

    Args:
        layout_net: The spatial layout network.
        denoiser: The agent denoiser (predicts the noise), or an
            :class:`~crowdes.models.cvae.AgentCVAE` (the VAE baseline's
            backbone: :attr:`backbone` is then ``"vae"`` and sampling decodes
            prior samples in one step, behind the same pipeline interface).
        scheduler: The noise schedule the denoiser was trained with (a
            :class:`~crowdes.models.scheduler.DDIMScheduler`; its config is saved
            with the checkpoint, ``num_train_timesteps`` must match training).
        stats: Training statistics (z-scoring, pace ranges, ablation samplers).
        config: Emission settings.
        training_info: Free-form training record saved with the checkpoint.
        sampler: The scheduler that steps the reverse diffusion: any object with
            ``set_timesteps`` / ``step`` (:class:`~crowdes.emitter.Sampler`, e.g. a
            :class:`~crowdes.models.scheduler.DPMSolverMultistepScheduler`). Default:
            ``config.sampler``'s, built on ``scheduler``'s noise schedule.
    """

    def __init__(
        self,
        layout_net: LayoutNet,
        denoiser: AgentDenoiser | AgentCVAE,
        scheduler: DDIMScheduler,
        stats: EmitterStats,
        config: EmitterConfig | None = None,
        *,
        training_info: dict[str, Any] | None = None,
        sampler: Sampler | None = None,
    ) -> None:
        self.layout_net = layout_net.eval()
        self.denoiser = denoiser.eval()
        self.scheduler = scheduler
        self.sampler = sampler
        self.backbone = "vae" if isinstance(denoiser, AgentCVAE) else "diffusion"
        self._pipelines: dict[str, Any]
        if isinstance(denoiser, AgentCVAE):
            if sampler is not None:
                raise ValidationError("a VAE-backbone emitter takes no diffusion sampler (sampler=...)")
            vae_pipe = CVAEPipeline(denoiser)
            self._pipelines = {"ddim": vae_pipe, "dpmpp_2m": vae_pipe}
        else:
            self._pipelines = {
                "ddim": AgentDiffusionPipeline(self.denoiser, scheduler),
                "dpmpp_2m": AgentDiffusionPipeline(self.denoiser, DPMSolverMultistepScheduler(scheduler.config)),
            }
        self._injected = None if sampler is None else AgentDiffusionPipeline(self.denoiser, cast(Any, sampler))
        self.stats = stats
        self.config = config or EmitterConfig()
        self.training_info = dict(training_info or {})
        self.device = torch.device("cpu")
        self._mean = np.asarray(stats.mean, dtype=np.float64)
        self._std = np.asarray(stats.std, dtype=np.float64)
        # population-rule state per stream, keyed by the stream's generator (see emit)
        self._pop_states: weakref.WeakKeyDictionary[torch.Generator, PopulationState] = (
            weakref.WeakKeyDictionary()
        )

    def __getstate__(self) -> dict[str, Any]:
        # the per-scene / per-generator caches are weak references (not picklable): a copy starts empty
        return {k: v for k, v in self.__dict__.items() if k not in ("_layouts", "_walk_scenes", "_pop_states")}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.config = self._config  # fresh layout / walking-scene caches
        self._pop_states = weakref.WeakKeyDictionary()

    @property
    def config(self) -> EmitterConfig:
        """Emission settings; new ones drop the layouts and walking scenes cached under the old."""
        return self._config

    @config.setter
    def config(self, value: EmitterConfig) -> None:
        self._config = value
        self._layouts: weakref.WeakKeyDictionary[Scene, Layout] = weakref.WeakKeyDictionary()
        self._walk_scenes: weakref.WeakKeyDictionary[Scene, Scene] = weakref.WeakKeyDictionary()

    @property
    def pipeline(self) -> Any:
        """The sampling loop: the injected ``sampler``'s, else that of ``config.sampler``
        (a :class:`~crowdes.models.cvae.CVAEPipeline` for the VAE backbone)."""
        return self._injected if self._injected is not None else self._pipelines[self.config.sampler]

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
            "backbone": self.backbone,
            "emitter": self.config.model_dump(),
            "layout_net": self.layout_net.config.model_dump(),
            "denoiser": self.denoiser.config.model_dump(),
            "scheduler": self.scheduler.config.model_dump(),
            "stats": self.stats.model_dump(),
            "training": self.training_info,
        }
        (d / _CONFIG).write_text(json.dumps(cfg, indent=1), encoding="utf-8")
        nets = {"layout_net": self.layout_net, "denoiser": self.denoiser}
        torch.save({n: {k: v.detach().cpu() for k, v in m.state_dict().items()} for n, m in nets.items()}, d / _WEIGHTS)

    @classmethod
    def from_pretrained(cls, path: str | Path, *, device: str | torch.device | None = None,
                        sampler: Sampler | None = None) -> Emitter:
        """Load a checkpoint directory written by :meth:`save_pretrained`.

        ``device`` moves the networks there; ``sampler`` is passed to the constructor.
        The config's ``backbone`` (``"diffusion"`` or ``"vae"``; checkpoints
        written before the field are ``"diffusion"``) chooses the network.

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
        backbone = cfg.get("backbone", "diffusion")
        if backbone not in BACKBONES:
            raise CheckpointError(f"{cfg_path}: unknown backbone {backbone!r} (expected one of {', '.join(BACKBONES)})")
        try:
            layout_net = LayoutNet(LayoutNetConfig(**cfg["layout_net"]))
            dcfg = DenoiserConfig(**cfg["denoiser"])
            denoiser: AgentDenoiser | AgentCVAE = AgentCVAE(dcfg) if backbone == "vae" else AgentDenoiser(dcfg)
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
        em = cls(layout_net, denoiser, scheduler, stats, config, training_info=cfg.get("training"), sampler=sampler)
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
        lay = predict_layout(self.layout_net, scene, self.config, device=self.device, navmesh=navmesh)
        self._layouts[scene] = lay
        return lay

    def walking_scene(self, scene: Scene) -> Scene:
        """``scene`` restricted to the semantic classes people walk on (``config.class_walk_ratio`` below
        ``config.class_min_ratio`` dropped; :func:`~crowdes.emitter.walking_scene`), cached per scene.

        The scene itself where its semantics are unknown or nothing is learned.
        """
        cfg = self.config
        if cfg.class_walk_ratio is None or cfg.class_min_ratio <= 0 or not scene.semantics_known:
            return scene
        out = self._walk_scenes.get(scene)
        if out is None:
            out = walking_scene(scene, cfg.class_walk_ratio, float(cfg.class_min_ratio))
            self._walk_scenes[scene] = out
        return out

    # ---------------------------------------------------------------- emission
    def sample_population(
        self, layout: Layout, n_current: int, *, generator: torch.Generator | None = None,
        warmup: bool = False, state: PopulationState | None = None, n_present: int | None = None,
    ) -> int:
        """Number of agents to emit in a window: ``max(N_P - N_current, 0)``.

        ``N_P ~ Categorical(P)``, drawn afresh without a ``state`` or with
        ``config.population_rule = "paper"`` (the paper); with a ``state`` the
        target is the stream's slowly mixing chain with stationary law P and the
        count makes up for new agents expected to leave within the window (see
        :class:`~crowdes.emitter.PopulationState`; a new stream starts at
        ``warmup=True``); the ``"feedback"`` rule also takes off the integral of
        the realised excess, scored from ``n_present``. Half (rounded up) in the
        warm-up window; at most ``config.max_agents``.

        Args:
            layout: The scene's layout (its P).
            n_current: Agents counted as present (e.g. :meth:`CurrentCrowd.n_staying`).
            generator: Source of the draws (seeds a new stream's own generator).
            warmup: The warm-up window (a new stream; half the count).
            state: The stream's population state, or None for the paper's rule.
            n_present: Agents in the scene now (all of them), for the ``"feedback"``
                rule's integral; None = do not score the last window.
        """
        rule = self.config.population_rule
        if state is None or rule == "paper":
            n = paper_count(layout.population_probs, n_current, generator)
        else:
            new_stream = warmup or state.z is None or state.rng is None
            u = self._next_quantile(state, generator, new_stream=new_stream)
            excess = 0.0
            if rule == "feedback" and n_present is not None and not new_stream:
                excess = feedback_update(state, layout.population_probs, n_present)
            n = chain_count(state, layout.population_probs, n_current, u, excess=excess)
            state.aimed = None if warmup or rule != "feedback" else state.target
        if warmup:
            n = (n + 1) // 2
        return min(n, self.config.max_agents)

    def _next_quantile(self, state: PopulationState, generator: torch.Generator | None, *,
                       new_stream: bool) -> float:
        """The next window's quantile of P on the stream's path (:func:`~crowdes.emitter.next_quantile`)."""
        return next_quantile(state, generator, rho=float(self.config.population_correlation),
                             population_block=int(self.config.population_block), new_stream=new_stream)

    def emit(
        self,
        scene: Scene,
        layout: Layout,
        crowd: CurrentCrowd | Any,
        window_start: int,
        window_frames: int | None = None,
        *,
        generator: torch.Generator | None = None,
        warmup: bool = False,
        n_agents: int | None = None,
        population_state: PopulationState | None = None,
        group_size_probs: Any = None,
        sampling: SamplingOptions | None = None,
        **legacy: Any,
    ) -> list[AgentParams]:
        """Emit the agents entering during one window.

        Args:
            scene: The scene (for the pixel <-> world mapping).
            layout: ``self.layout(scene)`` (or a modified copy).
            crowd: The agents in the scene now: a :class:`CurrentCrowd`, or their
                (N, 2) world positions (= ``CurrentCrowd(positions)``). With goals
                and paces, ``N_current`` in the population rule counts only the
                agents still in the scene at the window's end
                (:meth:`CurrentCrowd.n_staying`), so that agents about to leave are
                replaced in time; without them all current agents count (the
                paper's rule).
            window_start: First frame of the window (at ``config.fps``, from frame 0).
            window_frames: Frames in the window (default ``config.window_frames``).
            generator: CPU ``torch.Generator``: all randomness comes from it.
            warmup: Warm-up window (emit half the population; the caller discards it).
            n_agents: Emit exactly this many agents instead of sampling the population.
            population_state: The stream's :class:`~crowdes.emitter.PopulationState`
                (the persistent target ``N_P``). Default: one kept per ``generator``
                object (a stream = one generator, reset by ``warmup=True``); with
                ``generator=None`` and no state, ``N_P`` is redrawn every window.
            group_size_probs: Law of the group sizes 1, 2, ... for this call
                (default ``config.group_size_probs``; ``(1.0,)`` = no groups).
            sampling: The sampler knobs (:class:`SamplingOptions`; default: the
                diffusion model with ``config``'s steps and ``eta``).
            **legacy: The keywords of the earlier signature, still accepted:
                ``current_goals`` / ``current_paces`` (with positions as ``crowd``;
                = ``CurrentCrowd(positions, goals, paces)``), ``diffusion``,
                ``num_inference_steps``, ``eta`` (= ``SamplingOptions(...)``) and
                ``controls`` (must be None).

        Returns:
            Validated :class:`AgentParams`, world metres, ``start_time`` in seconds,
            every appearance frame inside ``[window_start, window_start + window_frames)``;
            members of a group share a ``group_id`` (0, 1, ... within the call; the
            group's first member comes first).

        Raises:
            ValidationError: a bad window, crowd, ``n_agents``, a ``controls`` value,
                or the new and the old form of an argument given together.
        """
        opts = sampling_options(sampling, legacy)
        w = check_window(window_start, window_frames, self.config.window_frames)
        cur = current_crowd(crowd, legacy)
        state = None
        if n_agents is None:
            state = population_state
            if state is None and generator is not None:
                state = self._pop_states.get(generator)
                if state is None:
                    state = self._pop_states[generator] = PopulationState()
            paper = self.config.population_rule == "paper"
            n_count = len(cur) if paper else cur.n_staying(layout.navmesh, w / self.config.fps)
            n = self.sample_population(layout, n_count, generator=generator, warmup=warmup, state=state,
                                       n_present=len(cur))
        else:
            if isinstance(n_agents, bool) or int(n_agents) != n_agents or n_agents < 0:
                raise ValidationError(f"n_agents must be a non-negative integer, got {n_agents!r}")
            n = min(int(n_agents), self.config.max_agents)
        if n == 0:
            return []
        out = self._sample_agents(scene, layout, cur, n, int(window_start), w, generator, opts, group_size_probs)
        if state is not None and out:
            update_leave_fraction(state, layout.navmesh, out, (int(window_start) + w) / self.config.fps,
                                  window_s=w / self.config.fps)
        return out

    # --------------------------------------------------------------- internals
    def _sample_agents(
        self, scene: Scene, layout: Layout, cur: CurrentCrowd, n: int, window_start: int, w: int,
        generator: torch.Generator | None, opts: SamplingOptions, group_size_probs: Any,
    ) -> list[AgentParams]:
        """``n`` new agents of one window: group sizes, one raw vector per group, the members, validation."""
        cur_uv = world_to_uv(scene, cur.positions)
        sizes = self._group_sizes(n, generator, group_size_probs)
        if opts.diffusion:
            raw = self._sample_diffusion(layout, cur_uv, sizes.size, generator,
                                         opts.num_inference_steps or self.config.num_inference_steps,
                                         self.config.eta if opts.eta is None else float(opts.eta))
        else:
            raw = sample_ablation(self.stats, layout, sizes.size, generator)
        raw = snap_to_openings(scene, layout, raw, generator, prob=float(self.config.opening_snap),
                               radius_m=float(self.config.opening_radius_m), fraction=self.config.opening_fraction)
        groups = None
        if sizes.size < n:
            cfg = self.config
            raw = expand_groups(scene, layout, raw, sizes, w, generator, fps=cfg.fps,
                                spacing_m=cfg.group_spacing_m, time_s=cfg.group_time_s)
            groups = group_ids(sizes)
            # members offset beside a first member at an opening may stand farther from it
            raw = snap_to_openings(scene, layout, raw, generator, prob=float(cfg.opening_snap),
                                   radius_m=float(cfg.opening_radius_m), fraction=cfg.opening_fraction)
        out = raw_to_agents(scene, layout, self.stats, raw, window_start, w, self.config.fps)
        if groups is not None:  # window-local group index of each member of a group of 2+
            out = [a if g < 0 else a.model_copy(update={"group_id": int(g)})
                   for a, g in zip(out, groups.tolist(), strict=True)]
        return out

    def _group_sizes(self, n: int, generator: torch.Generator | None, probs: Any = None) -> IntArray:
        """Group sizes of ``n`` agents (:func:`~crowdes.emitter._groups.group_sizes`) drawn from
        ``probs`` (validated; default ``config.group_size_probs``)."""
        if probs is None:
            probs = self.config.group_size_probs
        else:
            probs = EmitterConfig(group_size_probs=tuple(probs)).group_size_probs  # validated
        return group_sizes(n, probs, generator)

    def _sample_diffusion(
        self, layout: Layout, cur_uv: FloatArray, n: int, generator: torch.Generator | None,
        steps: int, eta: float,
    ) -> FloatArray:
        """(n, 7) raw vectors from the diffusion model (with M_A guidance over candidate sets)."""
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
            uv = sample_cells(appearance_weights(layout), k * n, generator).reshape(k, n, 2)
            anchor = torch.from_numpy(((uv - self._mean[3:5]) / self._std[3:5]).astype(np.float32)).to(self.device)
        z = self.pipeline(cond, gc, mask, num_inference_steps=steps, eta=eta, generator=generator,
                          num_samples=k, anchor=anchor)
        raw: FloatArray = z.cpu().numpy().astype(np.float64) * self._std + self._mean  # (k, n, 7)
        if k == 1:
            out: FloatArray = raw[0]
            return out
        return guided_pick(layout, raw, generator)
