"""Spatial layout network: scene maps -> appearance map, population map, population distribution.

Input (B, C_in, R, R) at the working resolution R (64 by default):
channel 0 the walkable fraction of each cell, channels 1..7 the fractions of
the 7 :class:`~crowdes.scene.SemanticClass` classes (all zero when the scene's
semantics are unknown), channel 8 the known-semantics flag, and optionally 3
RGB channels. Plus (B, 2) scene scalars: log walkable area and log image area
in square metres, which the population head needs because the maps alone do
not say how big the scene is.

Outputs: logits of the appearance map M_A and the population density map M_P
(B, 2, R, R), and the population distribution P over 0..K-1 agents as (B, K)
logits. P is parameterised as a discretised negative binomial whose mean is
``walkable area x predicted density`` and whose dispersion is predicted too
(:func:`population_logits`): with a handful of training scenes a free K-way
softmax only memorises them. Its mean is relative to the walkable area, to
the training recordings' median count, or P is a fixed training template
(``LayoutNetConfig.population_scale``; the trainer picks by leave-one-map-out
cross-validation).
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
import torch
import torch.nn.functional as F
from pydantic import ConfigDict, Field
from torch import nn

from crowdes._model import Record

__all__ = ["N_SCENE_SCALARS", "LayoutNet", "LayoutNetConfig", "population_logits"]

N_SCENE_SCALARS = 2
"""Scene scalars fed to the population head: log walkable m^2, log image m^2."""


class LayoutNetConfig(Record):
    """Architecture of :class:`LayoutNet` (stored in ``config.json``).

    Attributes:
        in_channels: 9 (walkable + 7 semantic + known flag), 12 with RGB.
        resolution: R, the working resolution (square).
        base_channels: Width of the first encoder level (doubles per level).
        n_levels: Encoder levels (each halves the resolution).
        max_population: K, the population distribution covers 0..K-1 agents.
        population_scale: What the population head's log-mean is relative to:
            ``"walkable_area"`` (density per walkable m^2 x the scene's walkable
            area; version-1 checkpoints) or ``"training_median"`` (a correction
            to the training recordings' median count, stored in the buffer
            ``pop_offset``). On ETH/UCY a per-m^2 density does not transfer
            (leave-one-out: the training median count alone is closer on the
            held-out scenes than density x area, border length x crossing time
            or M_A mass), so the trainer fits the latter; or
            ``"training_template"``: P is a fixed distribution stored in the
            buffer ``pop_template``, the training recordings' count histograms'
            weighted W1 median (``training.population_template``), used where
            the trainer's leave-one-map-out check finds it closer to held-out
            maps than any head correction (ETH/UCY: the crowd size is not a
            function of the map).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    in_channels: int = Field(default=9, ge=1)
    resolution: int = Field(default=64, ge=16)
    base_channels: int = Field(default=12, ge=4)
    n_levels: int = Field(default=3, ge=1, le=6)
    max_population: int = Field(default=128, ge=2)
    population_scale: Literal["walkable_area", "training_median", "training_template"] = "walkable_area"
    population_sampling: bool = True


def population_logits(log_mean: torch.Tensor, log_disp: torch.Tensor, k: int) -> torch.Tensor:
    """Log-probabilities of a negative binomial on 0..k-1 (renormalised).

    Args:
        log_mean: (B,) log of the mean count.
        log_disp: (B,) log of the dispersion r (variance = mu + mu^2 / r).
        k: Number of classes K.

    Returns:
        (B, K) log-probabilities (log-softmax over the K classes).

    >>> lp = population_logits(torch.tensor([math.log(5.0)]), torch.tensor([5.0]), 64)
    >>> round(float((lp.exp() * torch.arange(64)).sum()), 2)
    5.0
    """
    mu = log_mean.exp().clamp(1e-3, 1e4)[:, None]
    r = log_disp.exp().clamp(1e-2, 1e4)[:, None]
    n = torch.arange(k, dtype=mu.dtype, device=mu.device)[None]
    lp = (
        torch.lgamma(n + r) - torch.lgamma(r) - torch.lgamma(n + 1.0)
        + r * torch.log(r / (r + mu)) + n * torch.log(mu / (r + mu))
    )
    return torch.log_softmax(lp, dim=-1)


def _conv(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, padding=1), nn.GroupNorm(4, cout), nn.GELU(),
        nn.Conv2d(cout, cout, 3, padding=1), nn.GroupNorm(4, cout), nn.GELU(),
    )


class LayoutNet(nn.Module):
    """A small U-Net with a map head (M_A, M_P) and a population head (P).

    Example:
        >>> net = LayoutNet(LayoutNetConfig(resolution=32, base_channels=8, max_population=16))
        >>> maps, p = net(torch.zeros(1, 9, 32, 32), torch.zeros(1, 2))
        >>> tuple(maps.shape), tuple(p.shape)
        ((1, 2, 32, 32), (1, 16))
    """

    pop_offset: torch.Tensor
    pop_template: torch.Tensor

    def __init__(self, config: LayoutNetConfig | None = None) -> None:
        super().__init__()
        cfg = config or LayoutNetConfig()
        self.config = cfg
        chans = [cfg.base_channels * 2**i for i in range(cfg.n_levels + 1)]
        self.stem = _conv(cfg.in_channels, chans[0])
        self.down = nn.ModuleList(_conv(chans[i], chans[i + 1]) for i in range(cfg.n_levels))
        self.up = nn.ModuleList(_conv(chans[i + 1] + chans[i], chans[i]) for i in range(cfg.n_levels))
        self.map_head = nn.Conv2d(chans[0], 2, 1)
        cb = chans[-1]
        # population head: pooled bottleneck features + scene scalars -> (log density, log dispersion)
        self.pop_head = nn.Sequential(nn.Linear(2 * cb + N_SCENE_SCALARS, 64), nn.GELU(), nn.Linear(64, 2))
        last = self.pop_head[-1]
        assert isinstance(last, nn.Linear)
        with torch.no_grad():
            last.weight.mul_(0.1)
            last.bias.copy_(torch.tensor([-2.0, 1.0]))
        if cfg.population_scale in ("training_median", "training_template"):
            self.register_buffer("pop_offset", torch.zeros(()))
        if cfg.population_scale == "training_template":
            self.register_buffer("pop_template", torch.full((cfg.max_population,), 1.0 / cfg.max_population))

    def set_population_scale(self, log_count: float) -> None:
        """Switch the population head to ``"training_median"`` with offset ``log_count``
        (the log of the training recordings' median mean count); the head
        itself is then refitted by the trainer."""
        self.config = self.config.model_copy(update={"population_scale": "training_median"})
        if "pop_offset" not in self._buffers:
            self.register_buffer("pop_offset", torch.zeros((), device=next(self.parameters()).device))
        with torch.no_grad():
            self.pop_offset.fill_(float(log_count))

    def set_population_template(self, probs: Any) -> None:
        """Switch P to ``"training_template"``: the fixed distribution ``probs``
        (K,) over 0..K-1 agents, whatever the map (the head is then unused)."""
        p = torch.as_tensor(np.asarray(probs, dtype=np.float64), dtype=torch.float32).flatten()
        k = self.config.max_population
        if p.numel() != k or not bool(torch.isfinite(p).all()) or bool((p < 0).any()) or float(p.sum()) <= 0:
            raise ValueError(f"population template must be {k} finite non-negative numbers with a positive sum")
        dev = next(self.parameters()).device
        if "pop_offset" not in self._buffers:
            self.register_buffer("pop_offset", torch.zeros((), device=dev))
        if "pop_template" not in self._buffers:
            self.register_buffer("pop_template", torch.zeros(k, device=dev))
        self.config = self.config.model_copy(update={"population_scale": "training_template"})
        with torch.no_grad():
            self.pop_template.copy_((p / p.sum()).to(dev))

    def encode(self, x: torch.Tensor) -> tuple[list[torch.Tensor], torch.Tensor]:
        """U-Net encoder: per-level features and the pooled (B, 2 x C_bottleneck) summary."""
        feats = [self.stem(x)]
        for blk in self.down:
            feats.append(blk(F.avg_pool2d(feats[-1], 2)))
        h = feats[-1]
        return feats, torch.cat([h.mean(dim=(2, 3)), h.amax(dim=(2, 3))], dim=1)

    def population(self, pooled: torch.Tensor, scene_scalars: torch.Tensor) -> torch.Tensor:
        """(B, K) log-probabilities of P from pooled features and scene scalars (a point mass at
        the rounded mean count when ``config.population_sampling`` is False)."""
        lp = self._population(pooled, scene_scalars)
        if self.config.population_sampling:
            return lp
        k = lp.shape[-1]
        mean = (lp.exp() * torch.arange(k, dtype=lp.dtype, device=lp.device)).sum(dim=-1)
        idx = mean.round().clamp(0, k - 1).long()
        point = torch.full_like(lp, -1e4).scatter(-1, idx[:, None], 0.0)
        return torch.log_softmax(point, dim=-1)

    def _population(self, pooled: torch.Tensor, scene_scalars: torch.Tensor) -> torch.Tensor:
        """P's log-probabilities as fitted (the sampled law)."""
        if self.config.population_scale == "training_template":
            lp = torch.log(self.pop_template.to(pooled.dtype).clamp_min(1e-12))
            return torch.log_softmax(lp, dim=-1)[None].expand(pooled.shape[0], -1)
        out = self.pop_head(torch.cat([pooled, scene_scalars.to(pooled.dtype)], dim=1))
        if self.config.population_scale == "training_median":
            log_mean = out[:, 0] + self.pop_offset.to(out.dtype)
        else:
            log_mean = out[:, 0] + scene_scalars[:, 0].to(out.dtype)  # density per m^2 x walkable area
        return population_logits(log_mean, out[:, 1], self.config.max_population)

    def forward(self, x: torch.Tensor, scene_scalars: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Predict the layout.

        Args:
            x: (B, C_in, R, R) input maps.
            scene_scalars: (B, 2) log walkable area and log image area (m^2).

        Returns:
            (maps, pop): (B, 2, R, R) logits of M_A (channel 0) and M_P
            (channel 1); (B, K) log-probabilities of P.
        """
        feats, pooled = self.encode(x)
        h = feats[-1]
        for i in range(len(self.up) - 1, -1, -1):
            h = F.interpolate(h, size=feats[i].shape[-2:], mode="bilinear", align_corners=False)
            h = self.up[i](torch.cat([h, feats[i]], dim=1))
        return self.map_head(h), self.population(pooled, scene_scalars)

    @staticmethod
    def scene_scalars(walkable_m2: float, image_m2: float) -> torch.Tensor:
        """(2,) scalars for one scene from its walkable and image areas (m^2)."""
        return torch.tensor([math.log(max(walkable_m2, 1.0)), math.log(max(image_m2, 1.0))], dtype=torch.float32)
