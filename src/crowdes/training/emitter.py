"""Training of the crowd emitter (``crowdes train emitter``).

Two stages, both deterministic for a given ``seed`` (and thread count):

1. the layout network on the training recordings' maps and labels (BCE on
   M_A and M_P, cross-entropy of the per-frame count histogram under P), with
   the 8 flip/transpose augmentations and random 7-class relabelling of the
   binary maps;
2. the diffusion denoiser on windows of new agents (DDPM, MSE between
   predicted and true noise), conditioned on the layout net's own predictions
   for the training maps (what it will see at inference) and on M_D.

The stages live in private modules: ``_emit_settings`` (hyper-parameters),
``_emit_prepare`` (recordings -> maps, labels, windows), ``_emit_layout``
(stage 1), ``_emit_population`` (P's model), ``_emit_diffusion`` (stage 2);
this module assembles the checkpoint and registers ``crowdes train emitter``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crowdes.emitter import Emitter, EmitterConfig, fit_class_walk_ratio
from crowdes.errors import DatasetError, ValidationError
from crowdes.models.cvae import AgentCVAE
from crowdes.models.denoiser import AgentDenoiser, DenoiserConfig
from crowdes.models.layout import LayoutNet, LayoutNetConfig
from crowdes.models.scheduler import DDIMScheduler, SchedulerConfig
from crowdes.training._emit_data import fit_groups, fit_population_correlation
from crowdes.training._emit_diffusion import agent_stats, train_diffusion
from crowdes.training._emit_layout import train_layout
from crowdes.training._emit_population import fit_population_head
from crowdes.training._emit_prepare import prepare_recordings
from crowdes.training._emit_settings import MAX_POPULATION, TrainSettings
from crowdes.training._emit_vae import train_vae

__all__ = ["MAX_POPULATION", "TrainSettings", "register_train", "train_emitter"]


def train_emitter(
    recordings: Sequence[Any],
    *,
    seed: int = 0,
    device: str | torch.device = "cpu",
    max_population: int = 128,
    settings: TrainSettings | None = None,
    layout_config: LayoutNetConfig | None = None,
    denoiser_config: DenoiserConfig | None = None,
    scheduler_config: SchedulerConfig | None = None,
    emitter_config: EmitterConfig | None = None,
    progress: bool = True,
    layout_net: LayoutNet | None = None,
) -> tuple[Emitter, dict[str, Any]]:
    """Train an emitter on recordings (``crowdes.datasets.Recording``-like objects).

    Args:
        recordings: Objects with ``name``, ``scene`` and ``tracks`` (world metres,
            any fps: resampled to ``emitter_config.fps``).
        seed: Seed of initialisation, sampling and noise.
        device: Torch device.
        max_population: K.
        settings: Hyper-parameters.
        layout_config / denoiser_config / scheduler_config / emitter_config: Architectures.
            Without an ``emitter_config``, its ``population_correlation`` is
            fitted on the recordings (:func:`fit_population_correlation`:
            the persistence of their population from one window to the next),
            and so are its group fields (:func:`fit_groups`: who walks with whom) and
            ``class_walk_ratio`` (:func:`~crowdes.emitter.fit_class_walk_ratio`: which
            semantic classes people walk on, from the recordings with known semantics).
        progress: Show tqdm progress bars.
        layout_net: A trained layout net (with its population model) to reuse
            (stage 1 skipped, ``layout_config`` ignored; the VAE baseline and
            the ablations share the full model's).

    Returns:
        (emitter, info) with the loss curves and timings in ``info``.

    Raises:
        DatasetError: Without recordings, or without a window with new agents.
    """
    st = settings or TrainSettings()
    ecfg = emitter_config or EmitterConfig(**({} if st.layout_condition else {"guidance_candidates": 1}))  # no M_A
    lcfg = layout_config or LayoutNetConfig(max_population=max_population)
    if layout_net is not None:
        lcfg = layout_net.config.model_copy(update={"population_sampling": True})
    scfg = scheduler_config or SchedulerConfig()
    dcfg = denoiser_config or DenoiserConfig(
        num_train_timesteps=scfg.num_train_timesteps, start_anchor=st.start_anchor and st.layout_condition,
        layout_condition=st.layout_condition, collective=st.collectivity)
    dev = torch.device(device)
    if not recordings:
        raise DatasetError("train_emitter: no training recordings")
    t0 = time.perf_counter()
    prep = prepare_recordings(recordings, st, ecfg, lcfg, seed=seed)
    t_prep = time.perf_counter() - t0
    fitted, (rho, rho_pairs), groups = _fitted_emitter_config(recordings, prep, ecfg)
    if emitter_config is None:  # an explicit config is kept as given
        ecfg = fitted
    full = prep.full()
    l_losses: list[float] = []
    pop_info: dict[str, Any] = {"layout_reused": layout_net is not None}
    if layout_net is None:
        layout_net, l_losses = train_layout(prep.data, lcfg, st, seed=seed, device=dev, progress=progress)
        pop_info.update(fit_population_head(full, layout_net, seed=seed, device=dev))
    else:
        layout_net.to(dev).eval().config = lcfg  # its fitted config, population sampling on
    t_layout = time.perf_counter() - t0 - t_prep
    stats = agent_stats(prep.data)
    stats = stats.model_copy(update={"density_per_m2": agent_stats(full).density_per_m2})
    scheduler = DDIMScheduler(scfg)
    denoiser, d_losses = _train_agent_model(prep, layout_net, stats, dcfg, scheduler, st, seed=seed, device=dev,
                                            progress=progress, max_agents=max(ecfg.max_agents, 1))
    if not st.population_sampling:  # the regression ablation: N_P = P's rounded mean, every window
        layout_net.config = layout_net.config.model_copy(update={"population_sampling": False})
    t_total = time.perf_counter() - t0
    info = {
        "seed": seed,
        "backbone": st.backbone,
        "recordings": [d.name for d in full],
        "n_crops": sum(prep.is_crop),
        "n_windows": sum(len(d.windows) for d in prep.data),
        "settings": st.to_dict(),
        "seconds": {"prepare": round(t_prep, 2), "layout": round(t_layout, 2), "total": round(t_total, 2)},
        **_fit_summary(l_losses, d_losses, (rho, rho_pairs), groups),
        **pop_info,
    }
    em = Emitter(layout_net.cpu(), denoiser.cpu(), scheduler, stats, ecfg, training_info=info)
    return em.to(dev), {**info, "layout_losses": l_losses, "diffusion_losses": d_losses}


def _train_agent_model(
    prep: Any, layout_net: LayoutNet, stats: Any, dcfg: DenoiserConfig, scheduler: DDIMScheduler,
    st: TrainSettings, *, seed: int, device: torch.device, progress: bool, max_agents: int,
) -> tuple[AgentDenoiser | AgentCVAE, list[float]]:
    """Stage 2: the denoiser (``st.backbone == "diffusion"``) or the VAE baseline's CVAE."""
    if st.backbone == "vae":
        return train_vae(prep.data, prep.is_crop, layout_net, stats, dcfg, st, seed=seed, device=device,
                         progress=progress, max_agents=max_agents)
    return train_diffusion(prep.data, prep.is_crop, layout_net, stats, dcfg, scheduler, st, seed=seed,
                           device=device, progress=progress, max_agents=max_agents)


def _fit_summary(
    l_losses: Sequence[float], d_losses: Sequence[float], rho_fit: tuple[float, int],
    group_fit: tuple[tuple[float, ...], float, float],
) -> dict[str, Any]:
    """The loss, thread, population-correlation and group entries of ``training_info`` (in that order)."""
    rho, rho_pairs = rho_fit
    group_probs, group_spacing, group_time = group_fit
    return {
        "layout_loss_first_last": ([float(np.mean(l_losses[:20])), float(np.mean(l_losses[-20:]))]
                                   if l_losses else None),
        "diffusion_loss_first_last": [float(np.mean(d_losses[:50])), float(np.mean(d_losses[-50:]))],
        "torch_threads": torch.get_num_threads(),
        "population_correlation_fit": {"rho": round(rho, 4), "window_pairs": rho_pairs},
        "group_fit": {"size_probs": [round(p, 4) for p in group_probs], "spacing_m": round(group_spacing, 3),
                      "time_s": round(group_time, 3)},
    }


# ------------------------------------------------------------------------ CLI


def register_train(sub: Any) -> None:
    """Add ``crowdes train emitter``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "emitter", help="train the crowd emitter (layout net + diffusion model) on a benchmark split",
    )
    p.add_argument("--split", required=True, help="benchmark split: eth, hotel, univ, zara1, zara2, sdd, gcs, edin")
    p.add_argument("--data-dir", default=None, help="datasets folder (default $CROWDES_DATA)")
    p.add_argument("--out", required=True, help="checkpoint directory to write")
    p.add_argument("--device", default="cpu", help="torch device (cpu, cuda, cuda:1...)")
    p.add_argument("--seed", type=int, default=0, help="seed (same seed + threads -> same checkpoint)")
    p.add_argument("--layout-steps", type=int, default=None, help="layout-net optimiser steps")
    p.add_argument("--diffusion-steps", type=int, default=None, help="denoiser optimiser steps")
    p.add_argument("--batch-size", type=int, default=None, help="denoiser windows per batch")
    p.add_argument("--crops", type=int, default=None, help="random crops per training recording (default 0)")
    p.add_argument("--backbone", choices=("diffusion", "vae"), default="diffusion",
                   help="generative model of the agents: diffusion (CrowdES, default) or vae (the paper's "
                        "VAE baseline: a conditional VAE, same layout net, population sampling and simulator)")
    p.add_argument("--layout-from", default=None,
                   help="reuse the layout net (and population model) of this emitter checkpoint: train only "
                        "the agent model (what the VAE baseline and the emitter ablations do)")
    p.add_argument("--no-layout-condition", action="store_true",
                   help="ablation: the agent model without the spatial layout condition (M_A, M_P)")
    p.add_argument("--no-collectivity", action="store_true",
                   help="ablation: agents generated independently (no attention between the agents)")
    p.add_argument("--no-population-sampling", action="store_true",
                   help="ablation: a deterministic population count (P's rounded mean) instead of sampling P")
    p.add_argument("--threads", type=int, default=0, help="torch CPU threads (0 = torch's default)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from crowdes.training.all import train_emitter_checkpoint

    kw: dict[str, Any] = {}
    if args.layout_steps is not None:
        kw["layout_steps"] = args.layout_steps
    if args.diffusion_steps is not None:
        kw["diffusion_steps"] = args.diffusion_steps
    if args.batch_size is not None:
        kw["diffusion_batch"] = args.batch_size
    if args.crops is not None:
        kw["n_crops"] = args.crops
    if args.threads < 0:
        raise ValidationError(f"--threads must be >= 0, got {args.threads}")
    if args.threads:
        torch.set_num_threads(args.threads)
    kw.update(backbone=args.backbone, layout_condition=not args.no_layout_condition,
              collectivity=not args.no_collectivity, population_sampling=not args.no_population_sampling)
    info = train_emitter_checkpoint(args.split, args.out, data_dir=args.data_dir, seed=args.seed,
                                    device=args.device, settings=TrainSettings(**kw), progress=not args.quiet,
                                    layout_from=args.layout_from)
    out = Path(args.out)
    size = sum(f.stat().st_size for f in out.iterdir() if f.is_file())
    print(
        f"emitter for split {args.split!r} written to {out} ({size / 1e6:.2f} MB) in "
        f"{info['seconds']['total']:.0f} s; {args.backbone} loss {info['diffusion_loss_first_last'][0]:.3f} -> "
        f"{info['diffusion_loss_first_last'][1]:.3f}"
    )
    return 0


def _fitted_emitter_config(recordings: Sequence[Any], prep: Any,
                           ecfg: EmitterConfig) -> tuple[EmitterConfig, tuple[float, int], tuple[Any, float, float]]:
    """``ecfg`` with the fields fitted on the recordings: the population's persistence, the group
    fields and the semantic class preference; also (the correlation, its window pairs) and the raw
    group fit (size probabilities, spacing m, time s) for the training summary."""
    rho, rho_pairs = fit_population_correlation(prep.counts, ecfg.window_frames)
    group_probs, group_spacing, group_time = fit_groups(prep.full_tracks)
    class_ratio = fit_class_walk_ratio(recordings)  # None without a recording of known semantics
    fitted = ecfg.model_copy(update={"population_correlation": rho, "group_size_probs": group_probs,
                                     "group_spacing_m": min(group_spacing, 5.0),
                                     "group_time_s": min(group_time, 10.0), "class_walk_ratio": class_ratio})
    return fitted, (rho, rho_pairs), (group_probs, group_spacing, group_time)
