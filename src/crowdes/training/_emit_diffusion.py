"""Stage 2 of the emitter training: the denoiser's statistics, condition bank, batches and loop.

The diffusion denoiser is trained on windows of new agents (DDPM, MSE between
predicted and true noise), conditioned on the layout net's own predictions for
the training maps (what it will see at inference) and on the current-positions
map M_D.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from crowdes.emitter import EmitterStats, global_condition, positions_map
from crowdes.errors import DatasetError
from crowdes.models.denoiser import AgentDenoiser, DenoiserConfig
from crowdes.models.layout import LayoutNet
from crowdes.models.scheduler import DDIMScheduler
from crowdes.training._emit_data import (
    RecordingData,
    dihedral_maps,
    dihedral_points,
    relabel_semantics,
)
from crowdes.training._emit_settings import TrainSettings, cosine_lr, seeded

__all__ = ["AgentBatch", "CondBank", "agent_stats", "diffusion_batch", "train_agent_model", "train_diffusion"]


def agent_stats(data: Sequence[RecordingData], k_types: int = 3) -> EmitterStats:
    """Normalisation and marginal statistics of the agents' parameter vectors.

    Args:
        data: Prepared training recordings.
        k_types: Number of agent types.

    Returns:
        Per-field mean/std of the 7-vectors (over the 8 flips/transposes),
        type shares, pace quantiles and ranges per type, and the mean density
        (agents per walkable m^2).
    """
    vecs = np.concatenate([w.agents for d in data for w in d.windows], axis=0)
    aug = np.concatenate([
        np.concatenate([vecs[:, :3], dihedral_points(vecs[:, 3:5], k), dihedral_points(vecs[:, 5:7], k)], axis=1)
        for k in range(8)
    ])
    mean = aug.mean(axis=0)
    std = np.maximum(aug.std(axis=0), np.array([0.5, 0.05, 0.05, 0.02, 0.02, 0.02, 0.02]))
    allv = np.concatenate([d.agents for d in data], axis=0)
    types = allv[:, 0].astype(np.int64)
    counts = np.bincount(types, minlength=k_types).astype(np.float64)
    quant: dict[str, tuple[float, ...]] = {}
    rng: dict[str, tuple[float, float]] = {}
    for t in range(k_types):
        p = allv[types == t, 2]
        if p.size == 0:
            quant[str(t)] = ()
            continue
        quant[str(t)] = tuple(float(q) for q in np.quantile(p, np.linspace(0, 1, 101)))
        lo, hi = np.quantile(p, [0.005, 0.995])
        rng[str(t)] = (float(max(lo, 0.05)), float(max(hi, lo + 0.1, 0.1)))
    dens = sum(d.mean_count for d in data) / max(sum(d.walkable_m2 for d in data), 1e-9)
    return EmitterStats(
        mean=tuple(float(v) for v in mean), std=tuple(float(v) for v in std),
        type_probs=tuple(float(v) for v in counts / counts.sum()),
        pace_quantiles=quant, pace_range=rng, density_per_m2=float(max(dens, 1e-9)),
    )


class CondBank:
    """Static condition maps (M_S, predicted M_A, M_P) per recording and augmentation variant.

    Full recordings get all 8 flips/transposes x (binary, relabelled); crops
    get ``n_crop_variants`` random ones (they are already many).

    Args:
        data: Prepared training recordings.
        is_crop: Whether each recording is a random crop.
        net: The trained layout net (its predictions are the conditions).
        rng: Generator of the crops' variants and of the relabellings.
        device: Torch device of ``net``.
        relabel_prob: Probability of a relabelled variant for a crop.
        n_crop_variants: Variants per crop.
    """

    def __init__(self, data: Sequence[RecordingData], is_crop: Sequence[bool], net: LayoutNet,
                 rng: np.random.Generator, device: torch.device, relabel_prob: float,
                 n_crop_variants: int = 4) -> None:
        self.variants: list[list[tuple[int, np.ndarray[Any, Any]]]] = []
        for d, crop in zip(data, is_crop, strict=True):
            if crop:
                combos = [(int(rng.integers(8)), bool(rng.random() < relabel_prob)) for _ in range(n_crop_variants)]
            else:
                combos = [(k, r) for k in range(8) for r in (False, True)]
            s = LayoutNet.scene_scalars(d.walkable_m2, d.image_m2)[None].to(device)
            out = []
            for k, relabel in combos:
                x = dihedral_maps(relabel_semantics(d.scene_maps, rng) if relabel else d.scene_maps, k)
                with torch.no_grad():
                    m, _ = net(torch.from_numpy(x.astype(np.float32))[None].to(device), s)
                pred = torch.sigmoid(m[0]).cpu().numpy()
                out.append((k, np.concatenate([x, pred]).astype(np.float32)))
            self.variants.append(out)

    def pick(self, i: int, rng: np.random.Generator, relabel_prob: float) -> tuple[int, np.ndarray[Any, Any]]:
        """A random variant of recording ``i``: (flip index k, static maps (C, R, R) float32)."""
        v = self.variants[i]
        if len(v) == 16:  # full recording: (k, binary) at 2k, (k, relabelled) at 2k + 1
            return v[2 * int(rng.integers(8)) + int(rng.random() < relabel_prob)]
        return v[int(rng.integers(len(v)))]


def diffusion_batch(
    data: Sequence[RecordingData], index: np.ndarray[Any, Any], bank: CondBank, stats: EmitterStats,
    rng: np.random.Generator, n: int, relabel_prob: float, max_agents: int, anchor_sigma: float = 0.0,
) -> tuple[torch.Tensor, ...]:
    """One random batch of training windows, augmented and normalised.

    Args:
        data: Prepared training recordings.
        index: (W, 2) int (recording, window) pairs to draw from.
        bank: Static condition maps.
        stats: Normalisation of the agent vectors.
        rng: Generator of every pick.
        n: Batch size B.
        relabel_prob: Probability of a relabelled condition variant.
        max_agents: Most new agents per window (more are subsampled).
        anchor_sigma: Jitter of the start proposals, in normalised image units (0: none).

    Returns:
        (cond (B, C+1, R, R), x0 (B, N, 7), mask (B, N) bool, glob (B, G),
        anchors (B, N, 2)), N the batch's most new agents.
    """
    mean = np.asarray(stats.mean)
    std = np.asarray(stats.std)
    picks = index[rng.integers(index.shape[0], size=n)]
    conds, agents, globs, anchors = [], [], [], []
    for ri, wi in picks.tolist():
        d = data[ri]
        win = d.windows[wi]
        k, static = bank.pick(ri, rng, relabel_prob)
        a = win.agents
        if a.shape[0] > max_agents:
            a = a[rng.choice(a.shape[0], max_agents, replace=False)]
        a = np.concatenate([a[:, :3], dihedral_points(a[:, 3:5], k), dihedral_points(a[:, 5:7], k)], axis=1)
        a = a[rng.permutation(a.shape[0])]
        cur = dihedral_points(win.current_uv, k)
        r = static.shape[-1]
        if anchor_sigma > 0:
            # start proposals as at inference (a point of M_A = the label blurred by ~1 cell)
            anc = a[:, 3:5] + rng.normal(0.0, anchor_sigma, (a.shape[0], 2))
            anchors.append((anc - mean[3:5]) / std[3:5])
        conds.append(np.concatenate([static, positions_map(cur, r)[None].astype(np.float32)]))
        agents.append((a - mean) / std)
        wm, hm = d.extent_m if not k & 4 else d.extent_m[::-1]
        globs.append(global_condition(wm, hm, a.shape[0], cur.shape[0]))
    nmax = max(a.shape[0] for a in agents)
    x0 = np.zeros((n, nmax, 7), dtype=np.float32)
    anc0 = np.zeros((n, nmax, 2), dtype=np.float32)
    mask = np.zeros((n, nmax), dtype=bool)
    for i, a in enumerate(agents):
        x0[i, : a.shape[0]] = a
        mask[i, : a.shape[0]] = True
        if anchors:
            anc0[i, : a.shape[0]] = anchors[i]
    return (torch.from_numpy(np.stack(conds)), torch.from_numpy(x0), torch.from_numpy(mask),
            torch.from_numpy(np.stack(globs).astype(np.float32)), torch.from_numpy(anc0))


def train_diffusion(
    data: Sequence[RecordingData], is_crop: Sequence[bool], layout_net: LayoutNet, stats: EmitterStats,
    cfg: DenoiserConfig, scheduler: DDIMScheduler, st: TrainSettings, *, seed: int, device: torch.device,
    progress: bool, max_agents: int,
) -> tuple[AgentDenoiser, list[float]]:
    """Train a fresh denoiser (DDPM noise MSE, AdamW, warm-up + cosine LR, grad clip 1).

    Args:
        data: Prepared training recordings (crops included).
        is_crop: Whether each recording is a random crop.
        layout_net: The trained layout net (condition maps).
        stats: Normalisation of the agent vectors.
        cfg: Architecture of the denoiser.
        scheduler: Noise schedule of the forward process.
        st: Hyper-parameters (``diffusion_*``, ``relabel_prob``, ``anchor_sigma_cells``).
        seed: Base seed (``seed + 1`` seeds the init, the batches and the noise).
        device: Torch device.
        progress: Show a tqdm progress bar.
        max_agents: Most new agents per window.

    Returns:
        (denoiser in eval mode, loss per step).

    Raises:
        DatasetError: When no recording has a window with new agents.
    """
    with seeded(seed + 1):
        net = AgentDenoiser(cfg)
    m = scheduler.num_train_timesteps

    def noise_mse(net: Any, batch: AgentBatch, gen: torch.Generator) -> torch.Tensor:
        cond, x0, mask, glob, anc = batch
        t = torch.randint(0, m, (x0.shape[0],), generator=gen).to(x0.device)
        noise = torch.randn(x0.shape, generator=gen).to(x0.device) * mask.unsqueeze(-1)
        xt = scheduler.add_noise(x0, noise, t)
        eps = net(xt, t, mask, net.encode_condition(cond), glob, anchor=anc)
        fm = mask.unsqueeze(-1).to(eps.dtype)
        out: torch.Tensor = (((eps - noise) ** 2) * fm).sum() / (fm.sum() * x0.shape[-1])
        return out

    return train_agent_model(net, data, is_crop, layout_net, stats, st, loss_fn=noise_mse, seed=seed, device=device,
                             progress=progress, max_agents=max_agents, desc="diffusion", metric="mse")


AgentBatch = tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, "torch.Tensor | None"]
"""One training batch on the device: (cond, x0, mask, glob, anchors or None)."""


def train_agent_model(
    net: Any, data: Sequence[RecordingData], is_crop: Sequence[bool], layout_net: LayoutNet, stats: EmitterStats,
    st: TrainSettings, *, loss_fn: Callable[[Any, AgentBatch, torch.Generator], torch.Tensor], seed: int,
    device: torch.device, progress: bool, max_agents: int, desc: str, metric: str,
) -> tuple[Any, list[float]]:
    """The agent model's training loop, shared by the denoiser and the VAE baseline: AdamW,
    warm-up + cosine LR, grad clip 1, on :func:`diffusion_batch` batches; ``loss_fn(net, batch,
    generator)`` is the only difference.

    Args:
        net: A fresh network (``AgentDenoiser`` or ``AgentCVAE``) with ``config``.
        data: Prepared training recordings (crops included).
        is_crop: Whether each recording is a random crop.
        layout_net: The trained layout net (condition maps).
        stats: Normalisation of the agent vectors.
        st: Hyper-parameters (``diffusion_steps`` / ``_batch`` / ``_lr``, ``relabel_prob``,
            ``anchor_sigma_cells``).
        loss_fn: The batch loss (a scalar tensor); draws its randomness from the generator.
        seed: Base seed (``seed + 1`` seeds the batches and the generator).
        device: Torch device.
        progress: Show a tqdm progress bar (``desc``, the running mean as ``metric``).
        max_agents: Most new agents per window.

    Returns:
        (network in eval mode, loss per step).

    Raises:
        DatasetError: When no recording has a window with new agents.
    """
    cfg = net.config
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
    bar = tqdm(range(st.diffusion_steps), desc=desc, disable=not progress, mininterval=1.0)
    for step in bar:
        cosine_lr(opt, st.diffusion_lr, step, st.diffusion_steps)
        cond, x0, mask, glob, anc = diffusion_batch(data, index, bank, stats, rng, st.diffusion_batch,
                                                    st.relabel_prob, max_agents, anchor_sigma)
        batch: AgentBatch = (cond.to(device), x0.to(device), mask.to(device), glob.to(device),
                             anc.to(device) if cfg.start_anchor else None)
        loss = loss_fn(net, batch, gen)
        opt.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        losses.append(float(loss.detach()))
        if step % 10 == 0:
            bar.set_postfix({metric: f"{np.mean(losses[-50:]):.4f}"})
    return net.eval(), losses
