"""Settings of the emitter training: hyper-parameters, K per dataset family, seeding and the LR schedule."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from typing import Any

import torch

from crowdes.errors import ValidationError

__all__ = ["MAX_POPULATION", "TrainSettings", "cosine_lr", "seeded"]

MAX_POPULATION = {"eth_ucy": 128, "sdd": 128, "gcs": 384, "edinburgh": 64}
"""K per dataset family (REFERENCE_NOTES)."""


class TrainSettings:
    """Hyper-parameters of :func:`~crowdes.training.emitter.train_emitter`.

    The defaults train in a few minutes on 2 CPU cores. Every attribute can be
    overridden by keyword; a value is converted to the default's type.

    Attributes:
        layout_steps: Optimiser steps of the layout net.
        layout_batch: Batch size of the layout net.
        layout_lr: AdamW learning rate of the layout net.
        diffusion_steps: Optimiser steps of the denoiser.
        diffusion_batch: Windows per batch.
        diffusion_lr: AdamW peak learning rate of the denoiser (cosine decay).
        window_stride: Frames between the starts of consecutive training windows.
        relabel_prob: Probability of a random 7-class relabelling of a binary map.
        n_crops: Random crops added per training recording (new layouts, new
            scales); 0 by default (see docs/emitter.md).
        crop_min_fraction: Smallest crop side, as a fraction of the image side.
        start_anchor: Train the denoiser with per-agent start proposals (the
            true start jittered by ``anchor_sigma_cells`` layout cells; at
            inference points drawn from M_A); ignored when a
            ``denoiser_config`` is given.
        anchor_sigma_cells: That jitter's standard deviation, in layout cells.
        backbone: The generative model of the agents: ``"diffusion"`` (CrowdES)
            or ``"vae"`` (the paper's VAE baseline, :class:`~crowdes.models.cvae.AgentCVAE`,
            trained with the same steps, batch and learning rate).
        vae_beta: Weight of the KL term of the VAE's loss.
        layout_condition: False = the ablation without the spatial layout
            condition (M_A and M_P zeroed in the condition, no start
            proposals, no M_A guidance).
        collectivity: False = the ablation without the collectivity
            transformer (each agent's self-attention sees only itself).
        population_sampling: False = the ablation without population sampling
            (P replaced by a point mass at the fitted model's rounded mean count).

    Raises:
        ValidationError: For an unknown setting name.

    Example:
        >>> TrainSettings(layout_steps=20).layout_steps
        20
    """

    def __init__(self, **kw: Any) -> None:
        self.layout_steps = 200
        self.layout_batch = 8
        self.layout_lr = 2e-3
        self.diffusion_steps = 1000
        self.diffusion_batch = 32
        self.diffusion_lr = 1e-3
        self.window_stride = 5
        self.relabel_prob = 0.3
        self.n_crops = 0
        self.crop_min_fraction = 0.5
        self.start_anchor = True
        self.anchor_sigma_cells = 1.0
        self.backbone = "diffusion"
        self.vae_beta = 1.0
        self.layout_condition = True
        self.collectivity = True
        self.population_sampling = True
        for k, v in kw.items():
            if not hasattr(self, k):
                raise ValidationError(f"unknown training setting {k!r}")
            setattr(self, k, type(getattr(self, k))(v))
        if self.backbone not in ("diffusion", "vae"):
            raise ValidationError(f"backbone must be 'diffusion' or 'vae', got {self.backbone!r}")

    def to_dict(self) -> dict[str, Any]:
        """The settings as a plain dict (attribute name -> value)."""
        return dict(vars(self))


@contextlib.contextmanager
def seeded(seed: int) -> Iterator[None]:
    """Deterministic parameter init without leaving the global torch RNG changed.

    Args:
        seed: Seed of the global torch CPU generator inside the block.
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        yield


def cosine_lr(opt: torch.optim.Optimizer, peak: float, step: int, total: int, warmup: int = 50) -> None:
    """Set every param group's LR: linear warm-up, cosine decay, floored at 2% of ``peak``.

    Args:
        opt: The optimiser whose groups are updated in place.
        peak: Peak learning rate.
        step: Current optimiser step (0-based).
        total: Total number of steps.
        warmup: Steps of the linear warm-up.
    """
    lr = peak * min(1.0, (step + 1) / warmup) * 0.5 * (1.0 + math.cos(math.pi * min(step / total, 1.0)))
    for g in opt.param_groups:
        g["lr"] = max(lr, peak * 0.02)
