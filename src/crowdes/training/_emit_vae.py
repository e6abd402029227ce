"""Stage 2 of the emitter training for the VAE backbone (the paper's VAE baseline).

Same windows, condition bank, batches, optimiser and schedule as the diffusion
stage (:mod:`crowdes.training._emit_diffusion`); the loss is the negative ELBO
of :class:`~crowdes.models.cvae.AgentCVAE`: squared reconstruction error of the
z-scored agent vectors plus ``beta`` x KL(q(z | x, C_e) || N(0, I)), per real
agent.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch

from crowdes.emitter import EmitterStats
from crowdes.models.cvae import AgentCVAE
from crowdes.models.denoiser import DenoiserConfig
from crowdes.models.layout import LayoutNet
from crowdes.training._emit_data import RecordingData
from crowdes.training._emit_diffusion import AgentBatch, train_agent_model
from crowdes.training._emit_settings import TrainSettings, seeded

__all__ = ["train_vae"]


def train_vae(
    data: Sequence[RecordingData], is_crop: Sequence[bool], layout_net: LayoutNet, stats: EmitterStats,
    cfg: DenoiserConfig, st: TrainSettings, *, seed: int, device: torch.device, progress: bool, max_agents: int,
) -> tuple[AgentCVAE, list[float]]:
    """Train a fresh CVAE (negative ELBO, AdamW, warm-up + cosine LR, grad clip 1).

    Args:
        data: Prepared training recordings (crops included).
        is_crop: Whether each recording is a random crop.
        layout_net: The trained layout net (condition maps).
        stats: Normalisation of the agent vectors.
        cfg: Architecture of both halves.
        st: Hyper-parameters (``diffusion_steps`` / ``_batch`` / ``_lr``: the same
            budget as the diffusion model; ``vae_beta``, ``relabel_prob``,
            ``anchor_sigma_cells``).
        seed: Base seed (``seed + 1`` seeds the init, the batches and the noise).
        device: Torch device.
        progress: Show a tqdm progress bar.
        max_agents: Most new agents per window.

    Returns:
        (network in eval mode, loss per step).

    Raises:
        DatasetError: When no recording has a window with new agents.
    """
    with seeded(seed + 1):
        net = AgentCVAE(cfg)

    def negative_elbo(net: Any, batch: AgentBatch, gen: torch.Generator) -> torch.Tensor:
        cond, x0, mask, glob, anc = batch
        recon, mu, logvar = net(x0, mask, cond, glob, anc, generator=gen)
        fm = mask.unsqueeze(-1).to(recon.dtype)
        n_real = fm.sum().clamp_min(1.0)
        rec = (((recon - x0) ** 2) * fm).sum() / n_real
        kl = (0.5 * (mu**2 + logvar.exp() - 1.0 - logvar) * fm).sum() / n_real
        out: torch.Tensor = rec + st.vae_beta * kl
        return out

    return train_agent_model(net, data, is_crop, layout_net, stats, st, loss_fn=negative_elbo, seed=seed,
                             device=device, progress=progress, max_agents=max_agents, desc="vae", metric="elbo")
