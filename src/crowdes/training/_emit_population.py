"""P's model after stage 1: a population head relative to the training median count, or a template.

The layout U-Net is frozen (the maps, hence the diffusion model's conditions,
are those of stage 1); only the population-size distribution P changes. The
candidate is chosen by leave-one-map-out cross-validation of the count EMD
(see :func:`fit_population_head`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from crowdes.models.layout import LayoutNet, population_logits
from crowdes.training._emit_data import (
    RecordingData,
    dihedral_maps,
    population_template,
    relabel_semantics,
)
from crowdes.training._emit_settings import seeded

__all__ = ["SHRINK_CANDIDATES", "fit_head", "fit_population_head", "population_bank", "relative_w1"]

SHRINK_CANDIDATES = (0.0, 1.0, 10.0, math.inf)
"""Penalties (per squared log-unit) pulling the population head's correction to
the training median count; ``inf`` = the median itself (only the dispersion
is learned). Chosen per split by leave-one-map-out cross-validation."""


def population_bank(
    data: Sequence[RecordingData], net: LayoutNet, rng: np.random.Generator, device: torch.device,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, np.ndarray[Any, Any]]:
    """Frozen pooled features of every recording x 8 flips x (binary, relabelled).

    Args:
        data: Full training recordings (no crops), N of them.
        net: The trained layout net (its encoder is used, not changed).
        rng: Generator of the relabellings.
        device: Torch device of ``net``.

    Returns:
        (features (16N, F), scene scalars (16N, S), count histograms (16N, K),
        recording index (16N,) int).
    """
    feats, scal, hist, rec = [], [], [], []
    for i, d in enumerate(data):
        s = LayoutNet.scene_scalars(d.walkable_m2, d.image_m2)
        for k in range(8):
            for relabel in (False, True):
                x = dihedral_maps(relabel_semantics(d.scene_maps, rng) if relabel else d.scene_maps, k)
                with torch.no_grad():
                    _, pooled = net.encode(torch.from_numpy(x.astype(np.float32))[None].to(device))
                feats.append(pooled[0].cpu())
                scal.append(s)
                hist.append(torch.from_numpy(d.population_hist.astype(np.float32)))
                rec.append(i)
    return torch.stack(feats), torch.stack(scal), torch.stack(hist), np.asarray(rec)


def fit_head(
    net: LayoutNet, feats: torch.Tensor, scal: torch.Tensor, hist: torch.Tensor, shrink: float, *,
    seed: int, steps: int, offset: float | None = None,
) -> torch.nn.Sequential:
    """A fresh population head fitted on frozen features (CE + shrink x correction^2).

    Args:
        net: The layout net whose ``pop_head`` architecture is copied.
        feats: Pooled features (M, F).
        scal: Scene scalars (M, S).
        hist: Count histograms (M, K).
        shrink: Penalty on the squared log-mean correction; ``inf`` fixes it at 0.
        seed: Seed of the head's initialisation.
        steps: Adam steps.
        offset: Log-mean the correction is relative to (default: the net's ``pop_offset``).

    Returns:
        The head in eval mode (on the CPU).
    """
    with seeded(seed):
        layers: list[torch.nn.Module] = [
            torch.nn.Linear(m.in_features, m.out_features) if isinstance(m, torch.nn.Linear) else type(m)()
            for m in net.pop_head
        ]
        head = torch.nn.Sequential(*layers)
        last = layers[-1]
        assert isinstance(last, torch.nn.Linear)
        with torch.no_grad():
            last.weight.mul_(0.1)
            last.bias.zero_()
    opt = torch.optim.Adam(head.parameters(), lr=3e-3)
    x = torch.cat([feats, scal], dim=1)
    off = net.pop_offset.cpu() if offset is None else torch.tensor(offset)
    k = net.config.max_population
    for _ in range(steps):
        out = head(x)
        corr = out[:, 0] * (0.0 if math.isinf(shrink) else 1.0)
        logp = population_logits(off + corr, out[:, 1], k)
        loss = -(hist * logp).sum(dim=1).mean()
        if not math.isinf(shrink) and shrink > 0:
            loss = loss + shrink * (corr**2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        opt.step()
    if math.isinf(shrink):
        with torch.no_grad():  # the correction is fixed at 0: the median itself
            last.weight[0].zero_()
            last.bias[0] = 0.0
    return head.eval()


def relative_w1(probs: torch.Tensor, hist: torch.Tensor) -> torch.Tensor:
    """Count EMD between rows of P and of the true histograms, over the true mean count.

    The benchmark's Pop. metric in units of that mean.

    Args:
        probs: Predicted count distributions (B, K).
        hist: True count histograms (B, K).

    Returns:
        (B,) relative W1 distances.

    Example:
        >>> float(relative_w1(torch.tensor([[0.0, 1.0]]), torch.tensor([[0.0, 1.0]]))[0])
        0.0
    """
    k = torch.arange(hist.shape[1], dtype=hist.dtype)
    w1 = (probs.cumsum(dim=1) - hist.cumsum(dim=1)).abs().sum(dim=1)
    return w1 / (hist * k).sum(dim=1).clamp_min(0.1)


def _cross_validate(
    net: LayoutNet, bank: tuple[torch.Tensor, torch.Tensor, torch.Tensor], group: np.ndarray[Any, Any],
    counts: np.ndarray[Any, Any], map_of: np.ndarray[Any, Any], rec_hist: np.ndarray[Any, Any], *,
    seed: int, steps: int,
) -> tuple[dict[str, float], dict[str, float]]:
    """Leave-one-map-out scores of every candidate: (mean CE per shrink, mean relative W1 per candidate)."""
    feats, scal, hist = bank
    folds = np.unique(group)
    cv: dict[str, float] = {}
    cv_w1: dict[str, float] = {}
    for shrink in SHRINK_CANDIDATES:
        scores, w1s = [], []
        for g in folds.tolist():
            tr, te = group != g, group == g
            # the fold's own median: the held-out map's counts must not set the offset
            off = math.log(max(float(np.median(counts[map_of != g])), 0.1))
            head = fit_head(net, feats[tr], scal[tr], hist[tr], shrink, seed=seed, steps=steps, offset=off)
            with torch.no_grad():
                out = head(torch.cat([feats[te], scal[te]], dim=1))
                corr = out[:, 0] * (0.0 if math.isinf(shrink) else 1.0)
                logp = population_logits(torch.tensor(off) + corr, out[:, 1], net.config.max_population)
            scores.append(float(-(hist[te] * logp).sum(dim=1).mean()))
            w1s.append(float(relative_w1(logp.exp().double(), hist[te].double()).mean()))
        cv[str(shrink)] = float(np.mean(scores))
        cv_w1[str(shrink)] = float(np.mean(w1s))
    w1s = []
    for g in folds.tolist():
        keep = map_of != g
        tmpl = torch.from_numpy(population_template(rec_hist[keep], map_of[keep]))
        w1s.append(float(relative_w1(tmpl[None], torch.from_numpy(rec_hist[map_of == g])).mean()))
    cv_w1["template"] = float(np.mean(w1s))
    return cv, cv_w1


def fit_population_head(
    data: Sequence[RecordingData], net: LayoutNet, *, seed: int, device: torch.device, steps: int = 300,
) -> dict[str, Any]:
    """Choose and fit P's model: a head relative to the training median count, or a template.

    Candidates: the population head with its log-mean ``log(median training
    count) + correction`` and a penalty ``shrink x correction^2`` for each
    shrink in :data:`SHRINK_CANDIDATES` (fitted by cross-entropy), and the
    map-independent template
    (:func:`~crowdes.training._emit_data.population_template`, the weighted W1
    median of the training histograms). The candidate is chosen by
    leave-one-map-out cross-validation on the training recordings (recordings
    of the same map form one fold, as the held-out scene of a benchmark split
    is a map the model has not seen), scored by the count EMD divided by the
    held-out mean count (the Pop. metric; cross-entropy is reported too). With
    fewer than 3 maps no check is possible and the template (the training
    recordings' own count distribution) is used. ``net`` is changed in place
    (its population offset and head or template).

    Args:
        data: Full training recordings (no crops).
        net: The trained layout net.
        seed: Seed of the relabellings and head initialisations.
        device: Torch device of ``net``.
        steps: Adam steps per head fit.

    Returns:
        Information for ``training_info`` (offset, CV scores, chosen model).
    """
    counts = np.array([d.mean_count for d in data])
    net.set_population_scale(math.log(max(float(np.median(counts)), 0.1)))
    rng = np.random.default_rng(seed + 3)
    feats, scal, hist, rec = population_bank(data, net, rng, device)
    maps = [np.round(d.scene_maps[0], 3).tobytes() for d in data]
    map_of = np.array([maps.index(m) for m in maps])
    rec_hist = np.stack([d.population_hist for d in data])
    group = map_of[rec]
    cv: dict[str, float] = {}
    cv_w1: dict[str, float] = {}
    if np.unique(group).size >= 3:
        cv, cv_w1 = _cross_validate(net, (feats, scal, hist), group, counts, map_of, rec_hist,
                                    seed=seed, steps=steps)
        best = min(cv_w1, key=lambda v: cv_w1[v])
    else:
        best = "template"
    info: dict[str, Any] = {"population_offset_count": float(math.exp(float(net.pop_offset))),
                            "population_cv": cv, "population_cv_relative_w1": cv_w1, "population_model": best}
    if best == "template":
        tmpl_all = population_template(rec_hist, map_of)
        net.set_population_template(tmpl_all)
        info["population_template_mean"] = float(tmpl_all @ np.arange(tmpl_all.size))
    else:
        shrink = math.inf if best == "inf" else float(best)
        net.pop_head = fit_head(net, feats, scal, hist, shrink, seed=seed, steps=steps).to(device)
        info["population_shrink"] = best
    return info
