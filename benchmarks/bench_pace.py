"""Pace diagnosis: how much of a split's Kinem. gap is the crowd's pace *level* alone?

For each test recording of a split, the full pipeline of the split's checkpoints is scored as the
benchmark scores its annotation-kind row (the kind's output smoothing and annotation process, then
``crowdes.metrics.evaluate``), twice in the same run and on the same seeds:

1. as it is (the paces the emitter draws);
2. with every pace multiplied by ``s = (the test recording's median agent speed) / (the generated
   median pace)`` (``Controls(pace_scale=s)``).

Then, from the training recordings only (no network): each of the split's training cameras (recordings
grouped by ``crowdes.emitter.same_scene``) is held out in turn, and the pace scale that best maps the
pooled agent speeds of the other cameras onto its own (normalised 1-D EMD, as Kinem.'s speed part) is
found on a grid; their mean loss gives the cross-validated scale a pace rule for unseen cameras could
use, and the table says what that scale would do to the test recording's speed part.

Row 2 is an **oracle**: ``s`` reads the TEST recording, so it is a diagnosis of where the gap is,
never a result (no checkpoint, fit or default uses it). A split whose oracle row is far below its own
row and below the paper's has its Kinem. gap in the pace level; the training recordings then say
whether any pace level could have been chosen without the test (docs/benchmarks.md, "What blocks
Kinem. on ETH and UNIV").

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_pace.py --checkpoints CKPT --data-dir ../shared/data \\
        [--splits eth univ] [--seeds 20]
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crowdes import Controls
from crowdes.benchmark import load_split_model
from crowdes.datasets import benchmark_split
from crowdes.emitter import same_scene
from crowdes.metrics import agent_kinematics, emd_1d, evaluate
from crowdes.simulator import annotation_kind

PARTS = ("kinematics", "travel_velocity", "travel_acceleration", "travel_distance", "travel_time")




def speeds(tracks: Any) -> Any:
    """(N,) each agent's mean speed (m/s), as Kinem.'s speed part measures it."""
    starts, ends = tracks.agent_bounds
    return agent_kinematics(tracks.x, tracks.y, tracks.frame, starts, ends, tracks.fps).velocity


def median_speed(tracks: Any) -> float:
    """Median over agents of their mean speed (m/s)."""
    return float(np.median(speeds(tracks)))


def cv_scale(model: Any, split: Any) -> str:
    """Leave one training camera out: each held-out camera's best scale, the CV scale, and the test's speed
    EMD of the pooled training speeds at x1 and at the CV scale (one table row)."""
    em = model.emitter
    prints = [em.layout(em.walking_scene(r.scene)).fingerprint for r in split.train]
    cams: list[list[int]] = []
    for i, f in enumerate(prints):
        for c in cams:
            if same_scene(prints[c[0]], f):
                c.append(i)
                break
        else:
            cams.append([i])
    v = [np.concatenate([speeds(split.train[i].tracks) for i in c]) for c in cams]
    test = np.concatenate([speeds(r.tracks) for r in split.test])
    grid = np.exp(np.linspace(np.log(0.4), np.log(2.5), 61))

    def emd(g: Any, r: Any) -> float:
        return emd_1d(g / r.mean(), r / r.mean())

    if len(v) < 2:
        return "| (one training camera: nothing to hold out) | | | |"
    losses = np.array([[emd(s * np.concatenate(v[:k] + v[k + 1:]), v[k]) for s in grid] for k in range(len(v))])
    best = [f"{split.train[c[0]].name}: {grid[int(np.argmin(row))]:.2f}" for c, row in zip(cams, losses, strict=True)]
    s_cv = float(grid[int(np.argmin(losses.mean(axis=0)))])
    pool = np.concatenate(v)
    return f"| {', '.join(best)} | {s_cv:.2f} | {emd(pool, test):.3f} | {emd(s_cv * pool, test):.3f} |"


def rows(model: Any, rec: Any, seeds: int) -> tuple[list[dict[str, float]], list[dict[str, float]], float, float]:
    """(as-is reports, oracle reports, generated median pace, scale) of one test recording."""
    kind = annotation_kind(rec)
    sig, emu = model.simulator.smoothing_for(kind), model.simulator.annotation_for(kind)
    ref, scene = rec.tracks, rec.scene
    duration = ref.n_frames / ref.fps

    def run(seed: int, controls: Controls | None) -> Any:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = model.rollout(scene, duration, controls, seed=seed, fps=ref.fps, progress=False)
            return r.to_scenario(smoothing_s=sig, annotation=emu, annotation_seed=seed)

    base, paces = [], []
    for s in range(seeds):
        gen = run(s, None)
        paces += [p.pace for p in gen.params.values()]
        base.append(evaluate(gen, ref, scene=scene).to_dict())
    pace = float(np.median(paces))
    scale = median_speed(ref) / pace
    oracle = [evaluate(run(s, Controls(pace_scale=scale)), ref, scene=scene).to_dict() for s in range(seeds)]
    return base, oracle, pace, scale


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoints", type=Path, required=True)
    ap.add_argument("--data-dir", type=Path, default=Path("../shared/data"))
    ap.add_argument("--splits", nargs="+", default=["eth", "univ"])
    ap.add_argument("--seeds", type=int, default=20)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print("| split | recording | real median speed (m/s) | generated median pace (m/s) | scale |")
    print("|---|---|---|---|---|")
    table = []
    for split in args.splits:
        t0 = time.perf_counter()
        sp = benchmark_split(split, args.data_dir)
        model = load_split_model(split, args.checkpoints, data_dir=args.data_dir, train_missing=False)
        base: list[dict[str, float]] = []
        oracle: list[dict[str, float]] = []
        for rec in sp.test:
            b, o, pace, scale = rows(model, rec, args.seeds)
            base += b
            oracle += o
            print(f"| {split} | {rec.name} | {median_speed(rec.tracks):.2f} | {pace:.2f} | {scale:.2f} |", flush=True)
        mb = {k: float(np.mean([r[k] for r in base])) for k in PARTS}
        mo = {k: float(np.mean([r[k] for r in oracle])) for k in PARTS}
        table.append((split, mb, mo, time.perf_counter() - t0, cv_scale(model, sp)))
    print()
    print("| split | row | Kinem. | speed | acceleration | path length | travel time | oracle / as is |")
    print("|---|---|---|---|---|---|---|---|")
    for split, mb, mo, dt, _ in table:
        for name, m in (("as is", mb), ("paces x scale (oracle)", mo)):
            ratio = m["kinematics"] / mb["kinematics"]
            print(f"| {split} | {name} | " + " | ".join(f"{m[k]:.3f}" for k in PARTS) + f" | {ratio:.2f} |")
        print(f"<!-- {split}: {dt:.0f} s -->")
    print()
    print("| split | held-out training camera: its best scale | CV scale | test speed EMD of the pooled "
          "training speeds, x1 | x CV scale |")
    print("|---|---|---|---|---|")
    for split, *_, cv in table:
        print(f"| {split} " + cv)


if __name__ == "__main__":
    main()
