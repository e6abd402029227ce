"""Population rule benchmark: realised mean crowd / P's mean, per rule, on the test scenes.

For each ETH/UCY/SDD/EDIN split (the split's held-out recordings, full
pipeline with its checkpoints, the recording's duration), for the built-in
campus scene (the default model, ``--duration``) and for
``Controls(population=N)`` on campus, ``--seeds`` seeds, once per
``EmitterConfig.population_rule`` in ``--rules`` (all in the same run, so
the ratios compare like with like):

* ``ratio``: the realised mean per-second agent count (output frames at
  whole seconds, every agent walking) over P's mean (for a fixed population:
  N); for a split with several test recordings, agent-seconds over target
  agent-seconds (so a 19-s SDD video weighs 19 s); the mean over the seeds
  +- the seed-to-seed spread.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_population_rule.py --checkpoints CKPT --data-dir ../shared/data \\
        [--splits eth hotel univ zara1 zara2 sdd] [--seeds 4] [--rules feedback chain] [--fixed 5 20 60]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crowdes import Controls, CrowdES, scenes


def realised_ratio(model: CrowdES, scene: Any, duration: float, *, seed: int, rule: str,
                   controls: Controls | None = None) -> tuple[float, float]:
    """(realised mean per-second count, P's mean (N for a fixed population)) of one run."""
    em = model.emitter
    cfg = em.config
    em.config = cfg.model_copy(update={"population_rule": rule})
    try:
        ro = model.rollout(scene, duration, controls, seed=seed, fps=5)
        sc = ro.to_scenario(smoothing_s=0.0, min_distance=0.0)
    finally:
        em.config = cfg
    counts = np.bincount(sc.frame, minlength=ro.n_frames)[: ro.n_frames][::5]
    if controls is not None and controls.population is not None:
        target = float(controls.population)  # type: ignore[arg-type]
    else:
        sc_obj = scenes.load(scene) if isinstance(scene, str) else scene
        p = em.layout(sc_obj, navmesh=model.navmesh(sc_obj)).population_probs
        target = float(np.sum(np.arange(p.size) * p) / p.sum())
    return float(counts.mean()), target


def _row(name: str, model: CrowdES, cases: list[tuple[Any, float]], rules: list[str], seeds: int,
         controls: Controls | None = None) -> None:
    t0 = time.perf_counter()
    cells = []
    for rule in rules:
        r = []
        for s in range(seeds):
            got = [realised_ratio(model, sc, dur, seed=s, rule=rule, controls=controls) for sc, dur in cases]
            r.append(sum(m * d for (m, _), (_, d) in zip(got, cases, strict=True))
                     / sum(t * d for (_, t), (_, d) in zip(got, cases, strict=True)))
        cells.append(f"{np.mean(r):.3f} +- {np.std(r):.3f}")
    print(f"| {name} | " + " | ".join(cells) + f" |  <!-- {time.perf_counter() - t0:.0f} s -->", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoints", type=Path, default=None)
    ap.add_argument("--data-dir", type=Path, default=Path("../shared/data"))
    ap.add_argument("--splits", nargs="*", default=["eth", "hotel", "univ", "zara1", "zara2", "sdd"])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--rules", nargs="+", default=["feedback", "chain"])
    ap.add_argument("--duration", type=float, default=900.0, help="campus run length (s)")
    ap.add_argument("--fixed", type=int, nargs="*", default=[5, 20, 60], help="Controls(population=N) on campus")
    ap.add_argument("--max-test", type=int, default=20, help="test recordings per split at most")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"realised mean / P's mean, {args.seeds} seeds per scene")
    print("| scene | " + " | ".join(args.rules) + " |")
    print("|---" * (len(args.rules) + 1) + "|")
    if args.splits and args.checkpoints is not None:
        from crowdes.benchmark import load_split_model
        from crowdes.datasets import benchmark_split

        for split in args.splits:
            sp = benchmark_split(split, data_dir=args.data_dir)
            model = load_split_model(split, args.checkpoints, data_dir=args.data_dir, device="cpu",
                                     train_missing=False)
            cases = [(rec.scene, rec.tracks.n_frames / rec.native_fps) for rec in sp.test[: args.max_test]]
            _row(split, model, cases, args.rules, args.seeds)
    model = CrowdES.from_pretrained("default")
    _row("campus (default model)", model, [("campus", args.duration)], args.rules, args.seeds)
    for n in args.fixed:
        _row(f"campus, Controls(population={n})", model, [("campus", args.duration)], args.rules, args.seeds,
             controls=Controls(population=n))


if __name__ == "__main__":
    main()
