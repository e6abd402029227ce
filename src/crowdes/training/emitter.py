"""Training of the crowd emitter (``crowdes train emitter``).

Two stages, both deterministic for a given ``seed`` (and thread count):

1. the layout network on the training recordings' maps and labels (BCE on
   M_A and M_P, cross-entropy of the per-frame count histogram under P), with
   the 8 flip/transpose augmentations and random 7-class relabelling of the
   binary maps;
2. the diffusion denoiser on windows of new agents (DDPM, MSE between
   predicted and true noise), conditioned on the layout net's own predictions
   for the training maps (what it will see at inference) and on M_D.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from crowdes.emitter import (
    Emitter,
    EmitterConfig,
    EmitterStats,
    global_condition,
    positions_map,
)
from crowdes.errors import DatasetError, ValidationError
from crowdes.models.denoiser import AgentDenoiser, DenoiserConfig
from crowdes.models.layout import LayoutNet, LayoutNetConfig, population_logits
from crowdes.models.scheduler import DDIMScheduler, SchedulerConfig
from crowdes.training._emit_data import (
    RecordingData,
    crop_recording,
    dihedral_maps,
    dihedral_points,
    fit_groups,
    fit_population_correlation,
    population_template,
    prepare_recording,
    relabel_semantics,
)

__all__ = ["MAX_POPULATION", "TrainSettings", "register_train", "train_emitter"]

MAX_POPULATION = {"eth_ucy": 128, "sdd": 128, "gcs": 384, "edinburgh": 64}
"""K per dataset family (REFERENCE_NOTES)."""


class TrainSettings:
    """Hyper-parameters of :func:`train_emitter` (defaults fit ~2-4 min on 2 CPU cores).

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
            scales); 0 by default: on ETH/UCY 8 crops made the held-out EMDs
            worse (see docs/emitter.md).
        crop_min_fraction: Smallest crop side, as a fraction of the image side.
        start_anchor: Train the denoiser with per-agent start proposals (the
            true start jittered by ``anchor_sigma_cells`` layout cells; at
            inference points drawn from M_A); ignored when a
            ``denoiser_config`` is given.
        anchor_sigma_cells: That jitter's standard deviation, in layout cells.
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
        for k, v in kw.items():
            if not hasattr(self, k):
                raise ValidationError(f"unknown training setting {k!r}")
            setattr(self, k, type(getattr(self, k))(v))

    def to_dict(self) -> dict[str, Any]:
        return dict(vars(self))


@contextlib.contextmanager
def _seeded(seed: int) -> Iterator[None]:
    """Deterministic parameter init without leaving the global torch RNG changed."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        yield


def _cosine_lr(opt: torch.optim.Optimizer, peak: float, step: int, total: int, warmup: int = 50) -> None:
    lr = peak * min(1.0, (step + 1) / warmup) * 0.5 * (1.0 + math.cos(math.pi * min(step / total, 1.0)))
    for g in opt.param_groups:
        g["lr"] = max(lr, peak * 0.02)


def _agent_stats(data: Sequence[RecordingData], k_types: int = 3) -> EmitterStats:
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


def _layout_batch(
    data: Sequence[RecordingData], rng: np.random.Generator, n: int, relabel_prob: float,
) -> tuple[torch.Tensor, ...]:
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


def _train_layout(
    data: Sequence[RecordingData], cfg: LayoutNetConfig, st: TrainSettings, *, seed: int,
    device: torch.device, progress: bool,
) -> tuple[LayoutNet, list[float]]:
    with _seeded(seed):
        net = LayoutNet(cfg)
    net.to(device).train()
    opt = torch.optim.AdamW(net.parameters(), lr=st.layout_lr, weight_decay=1e-3)
    rng = np.random.default_rng(seed)
    losses: list[float] = []
    bar = tqdm(range(st.layout_steps), desc="layout net", disable=not progress, mininterval=1.0)
    for step in bar:
        _cosine_lr(opt, st.layout_lr, step, st.layout_steps, warmup=20)
        x, y, h, s = (t.to(device) for t in _layout_batch(data, rng, st.layout_batch, st.relabel_prob))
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


_SHRINK_CANDIDATES = (0.0, 1.0, 10.0, math.inf)
"""Penalties (per squared log-unit) pulling the population head's correction to
the training median count; ``inf`` = the median itself (only the dispersion
is learned). Chosen per split by leave-one-map-out cross-validation."""


def _population_bank(
    data: Sequence[RecordingData], net: LayoutNet, rng: np.random.Generator, device: torch.device,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, np.ndarray[Any, Any]]:
    """Frozen pooled features of every recording x 8 flips x (binary, relabelled)."""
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


def _fit_head(
    net: LayoutNet, feats: torch.Tensor, scal: torch.Tensor, hist: torch.Tensor, shrink: float, *,
    seed: int, steps: int, offset: float | None = None,
) -> torch.nn.Sequential:
    """A fresh population head fitted on frozen features (CE + shrink x correction^2), its
    log-mean relative to ``offset`` (default: the net's ``pop_offset``)."""
    with _seeded(seed):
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


def _relative_w1(probs: torch.Tensor, hist: torch.Tensor) -> torch.Tensor:
    """(B,) count EMD between rows of P and of the true histograms, divided by the
    true mean count (the benchmark's Pop. metric in units of that mean)."""
    k = torch.arange(hist.shape[1], dtype=hist.dtype)
    w1 = (probs.cumsum(dim=1) - hist.cumsum(dim=1)).abs().sum(dim=1)
    return w1 / (hist * k).sum(dim=1).clamp_min(0.1)


def _fit_population_head(
    data: Sequence[RecordingData], net: LayoutNet, *, seed: int, device: torch.device, steps: int = 300,
) -> dict[str, Any]:
    """Choose and fit P's model: a head relative to the training median count, or a template.

    The U-Net is frozen (the maps, hence the diffusion model's conditions, are
    those of stage 1); only P changes. Candidates: the population head with its
    log-mean ``log(median training count) + correction`` and a penalty
    ``shrink x correction^2`` for each shrink in :data:`_SHRINK_CANDIDATES`
    (fitted by cross-entropy), and the map-independent template
    (:func:`~crowdes.training._emit_data.population_template`, the weighted W1
    median of the training histograms). The candidate is chosen by
    leave-one-map-out cross-validation on the training recordings (recordings
    of the same map form one fold, as the held-out scene of a benchmark split
    is a map the model has not seen), scored by the count EMD divided by the
    held-out mean count (the Pop. metric; cross-entropy is reported too). With
    fewer than 3 maps no check is possible and the template (the training
    recordings' own count distribution) is used.

    Returns:
        Information for ``training_info`` (offset, CV scores, chosen model).
    """
    counts = np.array([d.mean_count for d in data])
    net.set_population_scale(math.log(max(float(np.median(counts)), 0.1)))
    rng = np.random.default_rng(seed + 3)
    feats, scal, hist, rec = _population_bank(data, net, rng, device)
    maps = [np.round(d.scene_maps[0], 3).tobytes() for d in data]
    map_of = np.array([maps.index(m) for m in maps])
    rec_hist = np.stack([d.population_hist for d in data])
    group = map_of[rec]
    folds = np.unique(group)
    cv: dict[str, float] = {}
    cv_w1: dict[str, float] = {}
    if folds.size >= 3:
        for shrink in _SHRINK_CANDIDATES:
            scores, w1s = [], []
            for g in folds.tolist():
                tr, te = group != g, group == g
                # the fold's own median: the held-out map's counts must not set the offset
                off = math.log(max(float(np.median(counts[map_of != g])), 0.1))
                head = _fit_head(net, feats[tr], scal[tr], hist[tr], shrink, seed=seed, steps=steps, offset=off)
                with torch.no_grad():
                    out = head(torch.cat([feats[te], scal[te]], dim=1))
                    corr = out[:, 0] * (0.0 if math.isinf(shrink) else 1.0)
                    logp = population_logits(torch.tensor(off) + corr, out[:, 1], net.config.max_population)
                scores.append(float(-(hist[te] * logp).sum(dim=1).mean()))
                w1s.append(float(_relative_w1(logp.exp().double(), hist[te].double()).mean()))
            cv[str(shrink)] = float(np.mean(scores))
            cv_w1[str(shrink)] = float(np.mean(w1s))
        w1s = []
        for g in folds.tolist():
            keep = map_of != g
            tmpl = torch.from_numpy(population_template(rec_hist[keep], map_of[keep]))
            w1s.append(float(_relative_w1(tmpl[None], torch.from_numpy(rec_hist[map_of == g])).mean()))
        cv_w1["template"] = float(np.mean(w1s))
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
        net.pop_head = _fit_head(net, feats, scal, hist, shrink, seed=seed, steps=steps).to(device)
        info["population_shrink"] = best
    return info


class _CondBank:
    """Static condition maps (M_S, predicted M_A, M_P) per recording and augmentation variant.

    Full recordings get all 8 flips/transposes x (binary, relabelled); crops
    get ``n_crop_variants`` random ones (they are already many).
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
        v = self.variants[i]
        if len(v) == 16:  # full recording: (k, binary) at 2k, (k, relabelled) at 2k + 1
            return v[2 * int(rng.integers(8)) + int(rng.random() < relabel_prob)]
        return v[int(rng.integers(len(v)))]


def _diffusion_batch(
    data: Sequence[RecordingData], index: np.ndarray[Any, Any], bank: _CondBank, stats: EmitterStats,
    rng: np.random.Generator, n: int, relabel_prob: float, max_agents: int, anchor_sigma: float = 0.0,
) -> tuple[torch.Tensor, ...]:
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


def _train_diffusion(
    data: Sequence[RecordingData], is_crop: Sequence[bool], layout_net: LayoutNet, stats: EmitterStats, cfg: DenoiserConfig,
    scheduler: DDIMScheduler, st: TrainSettings, *, seed: int, device: torch.device, progress: bool,
    max_agents: int,
) -> tuple[AgentDenoiser, list[float]]:
    with _seeded(seed + 1):
        net = AgentDenoiser(cfg)
    idx = [i for pair in cfg.position_pairs for i in pair]
    net.set_position_stats(torch.tensor([stats.mean[i] for i in idx]), torch.tensor([stats.std[i] for i in idx]))
    net.to(device).train()
    rng = np.random.default_rng(seed + 1)
    gen = torch.Generator().manual_seed(seed + 1)
    bank = _CondBank(data, is_crop, layout_net, rng, device, st.relabel_prob)
    anchor_sigma = st.anchor_sigma_cells / layout_net.config.resolution if cfg.start_anchor else 0.0
    index = np.array([(i, j) for i, d in enumerate(data) for j in range(len(d.windows))], dtype=np.int64)
    if index.size == 0:
        raise DatasetError("no training window with new agents in the training recordings")
    opt = torch.optim.AdamW(net.parameters(), lr=st.diffusion_lr, weight_decay=1e-4)
    m = scheduler.num_train_timesteps
    losses: list[float] = []
    bar = tqdm(range(st.diffusion_steps), desc="diffusion", disable=not progress, mininterval=1.0)
    for step in bar:
        _cosine_lr(opt, st.diffusion_lr, step, st.diffusion_steps)
        cond, x0, mask, glob, anc = _diffusion_batch(data, index, bank, stats, rng, st.diffusion_batch,
                                                     st.relabel_prob, max_agents, anchor_sigma)
        cond, x0, mask, glob = cond.to(device), x0.to(device), mask.to(device), glob.to(device)
        t = torch.randint(0, m, (x0.shape[0],), generator=gen).to(device)
        noise = torch.randn(x0.shape, generator=gen).to(device) * mask.unsqueeze(-1)
        xt = scheduler.add_noise(x0, noise, t)
        eps = net(xt, t, mask, net.encode_condition(cond), glob,
                  anchor=anc.to(device) if cfg.start_anchor else None)
        fm = mask.unsqueeze(-1).to(eps.dtype)
        loss = (((eps - noise) ** 2) * fm).sum() / (fm.sum() * x0.shape[-1])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        losses.append(float(loss.detach()))
        if step % 10 == 0:
            bar.set_postfix(mse=f"{np.mean(losses[-50:]):.4f}")
    return net.eval(), losses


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
            and so are its group fields (:func:`fit_groups`: who walks with whom).
        progress: Show tqdm progress bars.

    Returns:
        (emitter, info) with the loss curves and timings in ``info``.
    """
    st = settings or TrainSettings()
    ecfg = emitter_config or EmitterConfig()
    lcfg = layout_config or LayoutNetConfig(max_population=max_population)
    scfg = scheduler_config or SchedulerConfig()
    dcfg = denoiser_config or DenoiserConfig(num_train_timesteps=scfg.num_train_timesteps,
                                             start_anchor=st.start_anchor)
    dev = torch.device(device)
    if not recordings:
        raise DatasetError("train_emitter: no training recordings")
    t0 = time.perf_counter()
    data = []
    is_crop: list[bool] = []
    counts: list[np.ndarray] = []
    full_tracks = []
    crop_rng = np.random.default_rng(seed + 2)
    for rec in recordings:
        tracks = rec.tracks if rec.tracks.fps == ecfg.fps else rec.tracks.resample(ecfg.fps)
        n_frames = None
        if rec.scene.length is not None:
            n_frames = math.floor((rec.scene.length - 1) * ecfg.fps / rec.tracks.fps + 1e-9) + 1
            n_frames = max(n_frames, tracks.n_frames)
        counts.append(np.bincount(tracks.frame, minlength=n_frames or 0))
        full_tracks.append(tracks)
        kw = dict(resolution=lcfg.resolution, max_population=lcfg.max_population,
                  window_frames=ecfg.window_frames, stride=st.window_stride, blur_cells=ecfg.map_blur_cells,
                  n_frames=n_frames)
        data.append(prepare_recording(rec.name, tracks, rec.scene, **kw))  # type: ignore[arg-type]
        is_crop.append(False)
        for _ in range(st.n_crops):
            sub, cut = crop_recording(rec.scene, tracks, crop_rng, min_fraction=st.crop_min_fraction)
            if cut.n_agents == 0 or not sub.walkable.any():  # type: ignore[union-attr]
                continue
            data.append(prepare_recording(f"{rec.name}/{sub.name}", cut, sub, **kw))  # type: ignore[arg-type]
            is_crop.append(True)
    t_prep = time.perf_counter() - t0
    rho, rho_pairs = fit_population_correlation(counts, ecfg.window_frames)
    group_probs, group_spacing, group_time = fit_groups(full_tracks)
    if emitter_config is None:  # an explicit config is kept as given
        ecfg = ecfg.model_copy(update={"population_correlation": rho, "group_size_probs": group_probs,
                                       "group_spacing_m": min(group_spacing, 5.0),
                                       "group_time_s": min(group_time, 10.0)})
    layout_net, l_losses = _train_layout(data, lcfg, st, seed=seed, device=dev, progress=progress)
    pop_info = _fit_population_head([d for d, c in zip(data, is_crop, strict=True) if not c], layout_net,
                                    seed=seed, device=dev)
    t_layout = time.perf_counter() - t0 - t_prep
    stats = _agent_stats(data)
    full = [d for d, c in zip(data, is_crop, strict=True) if not c]
    stats = stats.model_copy(update={"density_per_m2": _agent_stats(full).density_per_m2})
    max_agents = max(ecfg.max_agents, 1)
    scheduler = DDIMScheduler(scfg)
    denoiser, d_losses = _train_diffusion(
        data, is_crop, layout_net, stats, dcfg, scheduler, st, seed=seed, device=dev, progress=progress,
        max_agents=max_agents,
    )
    t_total = time.perf_counter() - t0
    info = {
        "seed": seed,
        "recordings": [d.name for d, c in zip(data, is_crop, strict=True) if not c],
        "n_crops": sum(is_crop),
        "n_windows": sum(len(d.windows) for d in data),
        "settings": st.to_dict(),
        "seconds": {"prepare": round(t_prep, 2), "layout": round(t_layout, 2), "total": round(t_total, 2)},
        "layout_loss_first_last": [float(np.mean(l_losses[:20])), float(np.mean(l_losses[-20:]))],
        "diffusion_loss_first_last": [float(np.mean(d_losses[:50])), float(np.mean(d_losses[-50:]))],
        "torch_threads": torch.get_num_threads(),
        "population_correlation_fit": {"rho": round(rho, 4), "window_pairs": rho_pairs},
        "group_fit": {"size_probs": [round(p, 4) for p in group_probs], "spacing_m": round(group_spacing, 3),
                      "time_s": round(group_time, 3)},
        **pop_info,
    }
    em = Emitter(layout_net.cpu(), denoiser.cpu(), scheduler, stats, ecfg, training_info=info)
    return em.to(dev), {**info, "layout_losses": l_losses, "diffusion_losses": d_losses}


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
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from crowdes.datasets import benchmark_split

    split = benchmark_split(args.split, data_dir=args.data_dir)
    if not split.train:
        raise DatasetError(f"split {args.split!r}: no training recordings found (missing: {split.missing})")
    family = split.train[0].dataset
    kw: dict[str, Any] = {}
    if args.layout_steps is not None:
        kw["layout_steps"] = args.layout_steps
    if args.diffusion_steps is not None:
        kw["diffusion_steps"] = args.diffusion_steps
    if args.batch_size is not None:
        kw["diffusion_batch"] = args.batch_size
    if args.crops is not None:
        kw["n_crops"] = args.crops
    em, info = train_emitter(
        split.train, seed=args.seed, device=args.device, max_population=MAX_POPULATION.get(family, 128),
        settings=TrainSettings(**kw), progress=not args.quiet,
    )
    em.training_info["split"] = args.split
    out = Path(args.out)
    em.save_pretrained(out)
    size = sum(f.stat().st_size for f in out.iterdir() if f.is_file())
    print(
        f"emitter for split {args.split!r} written to {out} ({size / 1e6:.2f} MB) in "
        f"{info['seconds']['total']:.0f} s; diffusion loss {info['diffusion_loss_first_last'][0]:.3f} -> "
        f"{info['diffusion_loss_first_last'][1]:.3f}"
    )
    return 0
