"""Stage 1 of the emitter training: the layout net's batches and optimisation loop.

Loss: BCE on the appearance map M_A and the population map M_P plus 0.1 x the
cross-entropy of the per-frame count histogram under P, with the 8
flip/transpose augmentations and random 7-class relabelling of binary maps.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from crowdes.models.layout import LayoutNet, LayoutNetConfig
from crowdes.training._emit_data import RecordingData, dihedral_maps, relabel_semantics
from crowdes.training._emit_settings import TrainSettings, cosine_lr, seeded

__all__ = ["layout_batch", "train_layout"]


def layout_batch(
    data: Sequence[RecordingData], rng: np.random.Generator, n: int, relabel_prob: float,
) -> tuple[torch.Tensor, ...]:
    """One random batch of augmented layout-net inputs and labels.

    Args:
        data: Prepared training recordings.
        rng: Generator of the recording, flip and relabelling picks.
        n: Batch size B.
        relabel_prob: Probability of a random 7-class relabelling per sample.

    Returns:
        (x, y, h, s) float32: scene maps (B, C, R, R), labels M_A/M_P (B, 2, R, R),
        count histograms (B, K), scene scalars (B, S).
    """
    xs, ys, hs, ss = [], [], [], []
    for _ in range(n):
        d = data[int(rng.integers(len(data)))]
        k = int(rng.integers(8))
        x = relabel_semantics(d.scene_maps, rng) if rng.random() < relabel_prob else d.scene_maps
        xs.append(dihedral_maps(x, k))
        ys.append(dihedral_maps(np.stack([d.appearance, d.population_map]), k))
        hs.append(d.population_hist)
        ss.append(LayoutNet.scene_scalars(d.walkable_m2, d.image_m2).numpy())

    def f(a: list[Any]) -> torch.Tensor:
        return torch.from_numpy(np.stack(a).astype(np.float32))

    return f(xs), f(ys), f(hs), f(ss)


def train_layout(
    data: Sequence[RecordingData], cfg: LayoutNetConfig, st: TrainSettings, *, seed: int,
    device: torch.device, progress: bool,
) -> tuple[LayoutNet, list[float]]:
    """Train a fresh layout net (AdamW, warm-up + cosine LR) on the prepared recordings.

    Args:
        data: Prepared training recordings (crops included).
        cfg: Architecture of the net.
        st: Hyper-parameters (``layout_steps``, ``layout_batch``, ``layout_lr``, ``relabel_prob``).
        seed: Seed of the initialisation and of the batch sampling.
        device: Torch device.
        progress: Show a tqdm progress bar.

    Returns:
        (net in eval mode, loss per step).
    """
    with seeded(seed):
        net = LayoutNet(cfg)
    net.to(device).train()
    opt = torch.optim.AdamW(net.parameters(), lr=st.layout_lr, weight_decay=1e-3)
    rng = np.random.default_rng(seed)
    losses: list[float] = []
    bar = tqdm(range(st.layout_steps), desc="layout net", disable=not progress, mininterval=1.0)
    for step in bar:
        cosine_lr(opt, st.layout_lr, step, st.layout_steps, warmup=20)
        x, y, h, s = (t.to(device) for t in layout_batch(data, rng, st.layout_batch, st.relabel_prob))
        maps, logp = net(x, s)
        bce = F.binary_cross_entropy_with_logits(maps, y)
        ce = -(h * logp).sum(dim=1).mean()
        loss = bce + 0.1 * ce
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
        if step % 10 == 0:
            bar.set_postfix(bce=f"{float(bce.detach()):.4f}", ce=f"{float(ce.detach()):.3f}")
    return net.eval(), losses
