"""Stage 2 of the emitter training for the VAE backbone (the paper's VAE baseline).

Same windows, condition bank, batches, optimiser and schedule as the diffusion
stage (:mod:`crowdes.training._emit_diffusion`); the loss is the negative ELBO
of :class:`~crowdes.models.cvae.AgentCVAE`: squared reconstruction error of the
z-scored agent vectors plus ``beta`` x KL(q(z | x, C_e) || N(0, I)), per real
agent.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from tqdm import tqdm

from crowdes.emitter import EmitterStats
from crowdes.errors import DatasetError
from crowdes.models.cvae import AgentCVAE
from crowdes.models.denoiser import DenoiserConfig
from crowdes.models.layout import LayoutNet
from crowdes.training._emit_data import RecordingData
from crowdes.training._emit_diffusion import CondBank, diffusion_batch
from crowdes.training._emit_settings import TrainSettings, cosine_lr, seeded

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
    idx = [i for pair in cfg.position_pairs for i in pair]
    net.set_position_stats(torch.tensor([stats.mean[i] for i in idx]), torch.tensor([stats.std[i] for i in idx]))
    net.to(device).train()
    rng = np.random.default_rng(seed + 1)
    gen = torch.Generator().manual_seed(seed + 1)
    bank = CondBank(data, is_crop, layout_net, rng, device, st.relabel_prob)
    anchor_sigma = st.anchor_sigma_cells / layout_net.config.resolution if cfg.start_anchor else 0.0
    index = np.array([(i, j) for i, d in enumerate(data) for j in range(len(d.windows))], dtype=np.int64)
    if index.size == 0:
        raise DatasetError("no training window with new agents in the training recordings")
    opt = torch.optim.AdamW(net.parameters(), lr=st.diffusion_lr, weight_decay=1e-4)
    losses: list[float] = []
    bar = tqdm(range(st.diffusion_steps), desc="vae", disable=not progress, mininterval=1.0)
    for step in bar:
        cosine_lr(opt, st.diffusion_lr, step, st.diffusion_steps)
        cond, x0, mask, glob, anc = diffusion_batch(data, index, bank, stats, rng, st.diffusion_batch,
                                                    st.relabel_prob, max_agents, anchor_sigma)
        cond, x0, mask, glob = cond.to(device), x0.to(device), mask.to(device), glob.to(device)
        recon, mu, logvar = net(x0, mask, cond, glob, anc.to(device) if cfg.start_anchor else None,
                                generator=gen)
        fm = mask.unsqueeze(-1).to(recon.dtype)
        n_real = fm.sum().clamp_min(1.0)
        rec = (((recon - x0) ** 2) * fm).sum() / n_real
        kl = (0.5 * (mu**2 + logvar.exp() - 1.0 - logvar) * fm).sum() / n_real
        loss = rec + st.vae_beta * kl
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        losses.append(float(loss.detach()))
        if step % 10 == 0:
            bar.set_postfix(elbo=f"{np.mean(losses[-50:]):.4f}")
    return net.eval(), losses
