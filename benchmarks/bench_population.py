"""Population benchmark: does a finite run's crowd size follow P? Stratified blocks vs the plain chain.

For each ETH/UCY split, on its held-out recording(s), full pipeline (``crowdes
benchmark``'s rollout with the split's checkpoints), ``--seeds`` seeds, once
with the checkpoint's ``EmitterConfig.population_block`` (the reference in
the same run: ``--reference-block``, default 1 = the plain AR(1) quantile
chain of 0.4.0) and once with ``--block`` (default: the config's default, 20):

* ``W1(run, P)``: exact EMD between a run's per-second agent counts (the
  benchmark's 1-per-second sampling) and the population law P the emitter
  predicts for the scene, in agents -- no ground truth involved, this is what
  the population rule promises;
* ``sd(mean)``: seed-to-seed standard deviation of a run's mean crowd;
* ``lag1``: lag-1 correlation of the window targets' quantiles (the
  persistence; the fitted ``population_correlation`` is printed beside it);
* and, for reference, the scene-level metrics against the ground truth
  (Dens., Freq., Pop.; Cov. equals Freq. on these pedestrian-only scenes).

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_population.py --checkpoints CKPT --data-dir ../shared/data \
        [--splits eth hotel univ zara1 zara2] [--seeds 20] [--block 20] [--reference-block 1]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crowdes.benchmark import load_split_model
from crowdes.datasets import benchmark_split
from crowdes.emitter import Emitter, EmitterConfig
from crowdes.metrics import density, emd_1d, frequency, population
from crowdes.metrics._scene_level import quadrat_series


def _runs(model: Any, recs: Any, block: int, seeds: int) -> dict[str, float]:
    em = model.emitter
    em.config = em.config.model_copy(update={"population_block": block})
    quantiles: list[list[float]] = []
    orig = Emitter._next_quantile

    def spy(self: Emitter, state: Any, generator: Any, *, new_stream: bool) -> float:
        u = orig(self, state, generator, new_stream=new_stream)
        if new_stream:
            quantiles.append([])
        quantiles[-1].append(u)
        return u

    Emitter._next_quantile = spy  # type: ignore[method-assign]
    rows = []
    try:
        for rec in recs:
            ref, fps, sc = rec.tracks, rec.native_fps, rec.scene
            probs = em.layout(sc, navmesh=model.navmesh(sc)).population_probs
            cdf = np.cumsum(probs)
            p_sample = np.searchsorted(cdf, (np.arange(4000) + 0.5) / 4000 * cdf[-1]).astype(np.float64)
            for seed in range(seeds):
                gen = model.rollout(sc, ref.n_frames / fps, None, seed=seed, fps=fps).to_scenario()
                px = sc.world_to_pixels(np.column_stack([gen.x, gen.y]))
                c = quadrat_series(gen.frame, px[:, 0], px[:, 1], gen.agent_type, length=ref.n_frames,
                                   step=round(fps), bounds=(0.0, float(sc.width), 0.0, float(sc.height))).counts
                rows.append({"w1p": emd_1d(c.astype(np.float64), p_sample), "mean": float(c.mean()),
                             "dens": density(gen, ref, scene=sc), "freq": frequency(gen, ref, scene=sc),
                             "pop": population(gen, ref, scene=sc)})
    finally:
        Emitter._next_quantile = orig  # type: ignore[method-assign]
    lag = [np.corrcoef(q[:-1], q[1:])[0, 1] for q in quantiles if len(q) > 3]
    res = {k: float(np.mean([r[k] for r in rows])) for k in ("w1p", "dens", "freq", "pop", "mean")}
    res["sd_mean"] = float(np.std([r["mean"] for r in rows]))
    res["lag1"] = float(np.mean(lag))
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoints", type=Path, required=True)
    ap.add_argument("--data-dir", type=Path, default=Path("../shared/data"))
    ap.add_argument("--splits", nargs="+", default=["eth", "hotel", "univ", "zara1", "zara2"])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--block", type=int, default=EmitterConfig().population_block)
    ap.add_argument("--reference-block", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"B = {args.block} vs reference B = {args.reference_block}; {args.seeds} seeds per test recording")
    print("| split | rho | W1(run, P) ref / new (ratio) | sd(mean) ref / new | lag1 ref / new | "
          "mean crowd ref / new | Dens. ref / new | Freq. ref / new | Pop. ref / new |")
    print("|---|---|---|---|---|---|---|---|---|")
    for split in args.splits:
        t0 = time.perf_counter()
        sp = benchmark_split(split, data_dir=args.data_dir)
        model = load_split_model(split, args.checkpoints, data_dir=args.data_dir, device="cpu",
                                 train_missing=False)
        a = _runs(model, sp.test, args.reference_block, args.seeds)
        b = _runs(model, sp.test, args.block, args.seeds)
        rho = model.emitter.config.population_correlation
        print(f"| {split} | {rho:.2f} | {a['w1p']:.2f} / {b['w1p']:.2f} ({b['w1p'] / a['w1p']:.2f}) | "
              f"{a['sd_mean']:.2f} / {b['sd_mean']:.2f} | {a['lag1']:.2f} / {b['lag1']:.2f} | "
              f"{a['mean']:.2f} / {b['mean']:.2f} | {a['dens']:.4f} / {b['dens']:.4f} | "
              f"{a['freq']:.4f} / {b['freq']:.4f} | {a['pop']:.3f} / {b['pop']:.3f} |"
              f"  <!-- {time.perf_counter() - t0:.0f} s -->", flush=True)


if __name__ == "__main__":
    main()
