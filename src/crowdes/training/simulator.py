"""Training the learned crowd simulator (``crowdes train simulator``).

Pipeline: recordings at 5 fps -> samples (:mod:`crowdes.training._sim_data`)
-> K-means behaviour states -> teacher-forced training of
:class:`~crowdes.models.simulator_net.SimulatorNet` with
``L1(future) + ce_weight * CE(state)`` -> a :class:`~crowdes.simulator.Simulator`
checkpoint. Deterministic for a given ``seed`` (same machine, versions and
thread count): every random choice draws from generators seeded from it.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from pydantic import ConfigDict, Field

from crowdes._model import Record
from crowdes.errors import ValidationError
from crowdes.models.simulator_net import SimBatch, SimulatorNet, SimulatorNetConfig
from crowdes.scenario import CrowdScenario
from crowdes.simulator import (
    AgentFrames,
    SceneMaps,
    Simulator,
    population_map,
    scene_maps,
)
from crowdes.training._output_smoothing import (
    SMOOTHING_GRID,
    choose_sigmas,
    fit_output_smoothing,
    mean_scores,
)
from crowdes.training._runtime import set_runtime
from crowdes.training._sim_data import Navigator, SampleSet, build_samples, fit_state_model

__all__ = [
    "SMOOTHING_GRID",
    "SimulatorTrainConfig",
    "TrainResult",
    "choose_sigmas",
    "fit_output_smoothing",
    "mean_scores",
    "register_train",
    "split_recordings",
    "train_simulator",
    "training_recordings",
]



class SimulatorTrainConfig(Record):
    """Optimisation settings of :func:`train_simulator`."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    epochs: float = Field(default=6.0, gt=0, description="Passes over the training samples.")
    max_steps: int | None = Field(
        default=1500, ge=1, description="Cap on optimiser steps (keeps a run within minutes on 2 CPU cores)."
    )
    batch_size: int = Field(default=512, ge=2)
    lr: float = Field(default=2e-3, gt=0, description="AdamW peak learning rate (cosine decay).")
    weight_decay: float = Field(default=1e-4, ge=0)
    ce_weight: float = Field(default=0.5, ge=0, description="Weight of the state cross-entropy.")
    val_fraction: float = Field(default=0.1, ge=0, lt=1, description="Agents held out for validation.")
    time_reversal: bool = Field(default=True, description="Add time-reversed recordings.")
    flip: bool = Field(default=True, description="Mirror the agent frame at random.")
    semantic_dropout: float = Field(default=0.5, ge=0, le=1, description="P(drop semantic channels).")
    population_dropout: float = Field(default=0.5, ge=0, le=1, description="P(drop population map).")
    stride: int = Field(default=1, ge=1, description="Sample every stride-th frame.")
    seed: int = 0


@dataclass
class TrainResult:
    """What :func:`train_simulator` returns."""

    simulator: Simulator
    history: list[dict[str, float]]
    n_train: int
    n_val: int
    seconds: float


def _batch(
    ss: SampleSet,
    idx: np.ndarray[Any, Any],
    cfg: SimulatorNetConfig,
    *,
    flip: np.ndarray[Any, Any],
    use_sem: np.ndarray[Any, Any],
    use_pop: np.ndarray[Any, Any],
    device: torch.device,
) -> tuple[SimBatch, torch.Tensor, torch.Tensor]:
    """Batch of samples ``idx`` with per-sample flip / dropout; returns (batch, future, state)."""
    assert ss.state is not None and ss.state_flip is not None and ss.prev is not None and ss.prev_flip is not None
    sign = np.where(flip, -1.0, 1.0).astype(np.float32)
    hist = ss.hist[idx].copy()
    hist[..., 1] *= sign[:, None]
    nbr = ss.nbr[idx].copy()
    nbr[..., 1] *= sign[:, None, None]
    agent = ss.agent[idx].copy()
    agent[:, 6] *= sign  # goal direction y
    fut = ss.future[idx].copy()
    fut[..., 1] *= sign[:, None]
    maps = np.zeros((idx.size, 11, cfg.map_grid, cfg.map_grid), np.float32)
    scn = ss.scene[idx]
    for s in np.unique(scn):
        m = scn == s
        fr = AgentFrames(ss.origin[idx[m]], ss.rot[idx[m]], ss.scale[idx[m]].astype(np.float64))
        maps[m] = ss.maps[int(s)].crops(
            fr, grid=cfg.map_grid, extent=cfg.map_extent, flip=flip[m], use_semantics=use_sem[m],
            use_population=use_pop[m],
        )
    state = np.where(flip, ss.state_flip[idx], ss.state[idx])
    prev = np.where(flip, ss.prev_flip[idx], ss.prev[idx])
    arrays = {
        "hist": hist, "hist_mask": ss.hist_mask[idx], "nbr": nbr, "nbr_mask": ss.nbr_mask[idx],
        "agent": agent, "maps": maps, "scale": ss.scale[idx], "prev_state": prev,
    }
    b = SimBatch.from_numpy(arrays, device)
    return b, torch.as_tensor(fut, device=device), torch.as_tensor(state, device=device)


@torch.no_grad()
def evaluate_samples(
    net: SimulatorNet, ss: SampleSet, *, device: torch.device, batch_size: int = 2048
) -> dict[str, float]:
    """Validation metrics with the ground-truth state (teacher forcing).

    Returns ``l1`` (mean |error| per coordinate, metres), ``ade`` (mean
    Euclidean error per point, metres), ``fde`` (at T_f), ``state_acc``
    (argmax of the transition head == ground-truth state) and ``ce``.
    """
    net.eval()
    n = len(ss)
    tot = {"l1": 0.0, "ade": 0.0, "fde": 0.0, "state_acc": 0.0, "ce": 0.0}
    for s in range(0, n, batch_size):
        idx = np.arange(s, min(n, s + batch_size))
        f = np.zeros(idx.size, bool)
        t = np.ones(idx.size, bool)
        b, fut, st = _batch(ss, idx, net.config, flip=f, use_sem=t, use_pop=t, device=device)
        logits, pred = net(b, st)
        err = (pred - fut).abs()
        d = torch.linalg.norm(pred - fut, dim=-1)
        tot["l1"] += float(err.mean(dim=(1, 2)).sum())
        tot["ade"] += float(d.mean(dim=1).sum())
        tot["fde"] += float(d[:, -1].sum())
        tot["state_acc"] += float((logits.argmax(-1) == st).float().sum())
        tot["ce"] += float(torch.nn.functional.cross_entropy(logits, st, reduction="sum"))
    net.train()
    return {k: v / max(n, 1) for k, v in tot.items()}


def train_simulator(
    recordings: Sequence[tuple[CrowdScenario, SceneMaps, Navigator]],
    *,
    net_config: SimulatorNetConfig | None = None,
    train_config: SimulatorTrainConfig | None = None,
    device: str | torch.device = "cpu",
    progress: bool = True,
    log: Callable[[str], None] | None = None,
) -> TrainResult:
    """Fit behaviour states and train the simulator network.

    Args:
        recordings: (tracks at ``net_config.fps`` in world metres, scene maps,
            navmesh) for every training recording.
        net_config: Architecture and geometry (T_h, T_f, B, horizon...).
        train_config: Optimisation settings (epochs, batch, lr, seed...).
        device: ``"cpu"`` / ``"cuda"``.
        progress: Show a tqdm progress bar with the running loss.
        log: Called with one line per validation (default: stderr).

    Returns:
        A :class:`TrainResult` with the trained :class:`Simulator`.
    """
    cfg = net_config or SimulatorNetConfig()
    tc = train_config or SimulatorTrainConfig()
    say = log or (lambda s: print(s, file=sys.stderr, flush=True))
    dev = torch.device(device)
    t0 = time.perf_counter()
    train, val, centres, anchors = _prepare_samples(recordings, cfg, tc, say=say, t0=t0)
    gen = torch.Generator().manual_seed(tc.seed)
    with torch.random.fork_rng(devices=[]):  # parameter init from the seed, global RNG restored
        torch.manual_seed(tc.seed)
        net = SimulatorNet(cfg, anchors=anchors, state_centres=centres).to(dev)
    history = _optimise(net, train, val, tc, gen=gen, device=dev, progress=progress, say=say)
    net.eval()
    sim = Simulator(net)
    return TrainResult(simulator=sim, history=history, n_train=len(train), n_val=len(val), seconds=time.perf_counter() - t0)


def _prepare_samples(
    recordings: Sequence[tuple[CrowdScenario, SceneMaps, Navigator]],
    cfg: SimulatorNetConfig,
    tc: SimulatorTrainConfig,
    *,
    say: Callable[[str], None],
    t0: float,
) -> tuple[SampleSet, SampleSet, np.ndarray[Any, Any], np.ndarray[Any, Any]]:
    """Samples of ``recordings`` split by agent group; returns (train, val, state centres, anchors).

    The validation groups and the state model's seed are drawn from
    ``numpy.random.default_rng(tc.seed)``, in that order.

    Raises:
        ValidationError: Fewer training samples than behaviour states.
    """
    ss = build_samples(list(recordings), cfg, time_reversal=tc.time_reversal, stride=tc.stride)
    rng = np.random.default_rng(tc.seed)
    groups = np.unique(ss.group)
    n_val_groups = round(tc.val_fraction * groups.size)
    val_groups = rng.choice(groups, size=n_val_groups, replace=False) if n_val_groups else groups[:0]
    is_val = np.isin(ss.group, val_groups)
    if (~is_val).sum() < cfg.n_states:
        raise ValidationError(f"only {(~is_val).sum()} training samples; need at least {cfg.n_states}")
    centres, anchors = fit_state_model(ss, cfg, seed=int(rng.integers(2**31)))
    train, val = ss.subset(np.flatnonzero(~is_val)), ss.subset(np.flatnonzero(is_val))
    assert train.state is not None
    say(f"simulator: {len(train)} training / {len(val)} validation samples from {len(recordings)} recordings "
        f"({time.perf_counter() - t0:.1f} s to build); state sizes {np.bincount(train.state, minlength=cfg.n_states).tolist()}")
    return train, val, centres, anchors


def _optimise(
    net: SimulatorNet,
    train: SampleSet,
    val: SampleSet,
    tc: SimulatorTrainConfig,
    *,
    gen: torch.Generator,
    device: torch.device,
    progress: bool,
    say: Callable[[str], None],
) -> list[dict[str, float]]:
    """Train ``net`` in place (AdamW, warm-up + cosine decay); returns one record per step.

    Each record holds ``step``, ``loss``, ``l1``, ``ce`` and, at the 4
    validation points, ``val_*`` (:func:`evaluate_samples`). The batch order and
    the per-sample flip / dropout draws come from ``gen``.
    """
    opt = torch.optim.AdamW(net.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    steps_per_epoch = max(1, math.ceil(len(train) / tc.batch_size))
    total = max(1, round(tc.epochs * steps_per_epoch))
    if tc.max_steps is not None:
        total = min(total, tc.max_steps)
    warm = max(1, min(200, total // 20))
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: min(1.0, (s + 1) / warm) * 0.5 * (1 + math.cos(math.pi * min(s, total) / total))
    )
    history: list[dict[str, float]] = []
    bar: Any = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc="train simulator", unit="step", file=sys.stderr, dynamic_ncols=True)
    step = 0
    running = None
    eval_every = max(1, total // 4)
    net.train()
    while step < total:
        perm = torch.randperm(len(train), generator=gen).numpy()
        for s in range(0, perm.size - tc.batch_size + 1 if perm.size >= tc.batch_size else 1, tc.batch_size):
            if step >= total:
                break
            idx = perm[s : s + tc.batch_size]
            rec = _train_step(net, opt, train, idx, tc, gen=gen, device=device)
            sched.step()
            step += 1
            rec = {"step": float(step), **rec}
            running = rec["loss"] if running is None else 0.95 * running + 0.05 * rec["loss"]
            if bar is not None:
                bar.update(1)
                bar.set_postfix(loss=f"{running:.4f}", l1=f"{rec['l1']:.3f}", ce=f"{rec['ce']:.3f}")
            if (step % eval_every == 0 or step == total) and len(val):
                v = evaluate_samples(net, val, device=device)
                rec.update({f"val_{k}": x for k, x in v.items()})
                say(f"step {step}/{total}: loss {running:.4f} | val L1 {v['l1']:.3f} m, ADE {v['ade']:.3f} m, "
                    f"FDE {v['fde']:.3f} m, state acc {100 * v['state_acc']:.1f} %")
            history.append(rec)
    if bar is not None:
        bar.close()
    return history


def _train_step(
    net: SimulatorNet,
    opt: torch.optim.Optimizer,
    train: SampleSet,
    idx: np.ndarray[Any, Any],
    tc: SimulatorTrainConfig,
    *,
    gen: torch.Generator,
    device: torch.device,
) -> dict[str, float]:
    """One optimiser step on the samples ``idx`` (flip / dropout drawn from ``gen``).

    Returns:
        ``loss`` (L1 + ``tc.ce_weight`` x CE), ``l1`` (metres) and ``ce`` of the batch.
    """
    r = torch.rand(3, idx.size, generator=gen).numpy()
    flip = (r[0] < 0.5) if tc.flip else np.zeros(idx.size, bool)
    b, fut, st = _batch(
        train, idx, net.config, flip=flip, use_sem=r[1] >= tc.semantic_dropout,
        use_pop=r[2] >= tc.population_dropout, device=device,
    )
    logits, pred = net(b, st)
    l1 = (pred - fut).abs().mean()
    ce = torch.nn.functional.cross_entropy(logits, st)
    loss = l1 + tc.ce_weight * ce
    opt.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
    opt.step()
    return {"loss": float(loss.detach()), "l1": float(l1.detach()), "ce": float(ce.detach())}


def training_recordings(
    recordings: Sequence[Any], *, fps: float = 5.0
) -> list[tuple[CrowdScenario, SceneMaps, Navigator]]:
    """(tracks, maps, navmesh) of :class:`crowdes.datasets.Recording` objects at ``fps``."""
    from crowdes.navmesh import NavMesh

    out: list[tuple[CrowdScenario, SceneMaps, Navigator]] = []
    for rec in recordings:
        r = rec.at_fps(fps)
        scene = r.scene
        nav = NavMesh.from_scene(scene, what=f"recording {r.name!r}")
        px = scene.world_to_pixels(r.tracks.xy)
        pop = population_map(px, scene.height, scene.width)
        out.append((r.tracks, scene_maps(scene, population=pop), nav))
    return out


def split_recordings(
    split: str, data_dir: str | Path | None, *, fps: float = 5.0
) -> list[tuple[CrowdScenario, SceneMaps, Navigator]]:
    """(tracks, maps, navmesh) of a benchmark split's training recordings at ``fps``."""
    from crowdes.datasets import benchmark_split

    return training_recordings(benchmark_split(split, data_dir=data_dir).train, fps=fps)


def _fit_and_store(sim: Simulator, split: str, data_dir: str | Path | None) -> dict[str, Any]:
    from crowdes.datasets import benchmark_split

    sp = benchmark_split(split, data_dir=data_dir)
    table = fit_output_smoothing(sim, sp.train, log=lambda s: print(f"  smoothing fit: {s}", file=sys.stderr))
    sim.meta["output_smoothing"] = table
    return table


# ------------------------------------------------------------------ CLI
def register_train(sub: Any) -> None:
    """Add ``crowdes train simulator`` to the ``crowdes train`` sub-parsers."""
    p: argparse.ArgumentParser = sub.add_parser(
        "simulator", help="train the learned crowd simulator on a benchmark split"
    )
    p.add_argument("--split", required=True, help="benchmark split (eth, hotel, univ, zara1, zara2, ...)")
    p.add_argument("--data-dir", default=None, help="dataset root (default $CROWDES_DATA)")
    p.add_argument("--out", required=True, help="output checkpoint directory")
    p.add_argument("--epochs", type=float, default=SimulatorTrainConfig().epochs)
    p.add_argument("--max-steps", type=int, default=SimulatorTrainConfig().max_steps, help="cap on optimiser steps")
    p.add_argument("--batch-size", type=int, default=512)
    p.add_argument("--lr", type=float, default=SimulatorTrainConfig().lr)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    p.add_argument("--future", type=int, default=20, help="T_f frames per behaviour segment")
    p.add_argument("--history", type=int, default=10, help="T_h history frames")
    p.add_argument("--states", type=int, default=8, help="B behaviour states")
    p.add_argument("--state-mode", choices=("segment", "endpoint"), default="segment")
    p.add_argument("--nav-horizon", type=float, default=2.0, help="control point = pace x this (s)")
    p.add_argument("--hidden", type=int, default=128)
    p.add_argument("--stride", type=int, default=1, help="use every n-th frame as a sample")
    p.add_argument("--no-time-reversal", action="store_true")
    p.add_argument("--no-layout-condition", action="store_true",
                   help="ablation: the network without the local map crop (spatial layout condition)")
    p.add_argument("--no-navmesh", action="store_true",
                   help="ablation: agent frames towards the goal in a straight line, not the navmesh path")
    p.add_argument("--no-social", action="store_true", help="ablation: the network without the neighbours' tracks")
    p.add_argument("--no-state-switching", action="store_true",
                   help="ablation: each agent keeps the behaviour state of its first segment in the rollout")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--no-fit-smoothing", action="store_true",
                   help="skip fitting the output smoothing per annotation kind on the training recordings")
    p.add_argument("--fit-smoothing-only", action="store_true",
                   help="do not train: refit the output smoothing of the checkpoint in --out and rewrite it")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    set_runtime(args.threads, args.device)  # threads default 1: deterministic and fast on a shared CPU
    # a bad flag value raises FieldValidationError (a ValidationError naming the field)
    net_cfg = SimulatorNetConfig(
        future=args.future, history=args.history, n_states=args.states, state_mode=args.state_mode,
        nav_horizon_s=args.nav_horizon, hidden=args.hidden, layout_condition=not args.no_layout_condition,
        navmesh_guidance=not args.no_navmesh, social=not args.no_social,
        state_switching=not args.no_state_switching,
    )
    tc = SimulatorTrainConfig(
        epochs=args.epochs, max_steps=args.max_steps, batch_size=args.batch_size, lr=args.lr,
        seed=args.seed, stride=args.stride, time_reversal=not args.no_time_reversal,
    )
    if args.fit_smoothing_only:
        sim = Simulator.from_pretrained(args.out, device=args.device)
        table = _fit_and_store(sim, args.split, args.data_dir)
        meta = {k: v for k, v in sim.meta.items() if k != "config"}
        sim.save_pretrained(args.out, extra=meta)
        print(f"refitted output smoothing of {args.out}: "
              + ", ".join(f"{k} {v:g} s" for k, v in table.items() if isinstance(v, float)))
        return 0
    from crowdes.training.all import train_simulator_checkpoint  # one code path with the benchmark

    extra = train_simulator_checkpoint(
        args.split, args.out, data_dir=args.data_dir, device=args.device, train_config=tc, net_config=net_cfg,
        threads=args.threads, fit_smoothing=not args.no_fit_smoothing, progress=not args.no_progress,
        log=lambda s: print(f"  smoothing fit: {s}", file=sys.stderr),
    )
    size = sum(f.stat().st_size for f in Path(args.out).iterdir())
    print(f"saved simulator checkpoint to {args.out} ({size / 1e6:.2f} MB, {extra['train_seconds']} s)")
    return 0
