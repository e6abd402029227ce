"""Openings benchmark: do generated agents appear and vanish where the map can be entered and left?

Two parts (``crowdes.scenario.opening_shares``: the share of the agents that appear / vanish inside
the run within 2 m of an opening, :meth:`crowdes.Scene.openings`):

1. the synthetic maps of ``crowdes.scenes.synthetic_map`` (corridor, L- and T-junction, cross,
   plaza; B/W masks, the default model), ``--duration`` seconds, ``--seeds`` seeds;
2. the ETH/UCY test recordings: the real recording against the full pipeline of the split's
   checkpoints (the recording's length, ``--seeds`` seeds).

Each generated row is measured twice in the same run: ``EmitterConfig.opening_snap = 0`` with
``RolloutRules.exit_through_openings = False`` (the session-6 path) and the defaults.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_openings.py --checkpoints CKPT --data-dir ../shared/data \\
        [--splits eth hotel univ zara1 zara2] [--seeds 2] [--duration 300] [--skip-synthetic]
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np
import torch

from crowdes import CrowdES, Scene
from crowdes.benchmark import load_split_model
from crowdes.datasets import benchmark_split
from crowdes.scenario import opening_shares
from crowdes.scenes import SYNTHETIC_MAPS, synthetic_map


def configure(model: CrowdES, *, openings: bool) -> None:
    """Switch the openings rules of ``model`` on (the defaults) or off (the session-6 path)."""
    em = model.emitter
    em.config = em.config.model_copy(update={"opening_snap": 1.0 if openings else 0.0})
    sim = model.simulator
    sim.rules = sim.rules.model_copy(update={"exit_through_openings": openings})


def shares(model: CrowdES, scene: Scene, duration: float, seeds: int, fps: float = 5.0) -> tuple[float, ...]:
    """Mean start share, end share and the far-start / far-end counts over ``seeds`` runs."""
    out = []
    for seed in range(seeds):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            gen = model.generate(scene, duration, seed=seed, fps=fps, progress=False)
        s = opening_shares(gen, scene)
        out.append((s.start, s.end, s.far_start, s.far_end, s.n_start))
    a = np.asarray(out, np.float64)
    return tuple(float(v) for v in (a[:, 0].mean(), a[:, 1].mean(), a[:, 2].sum(), a[:, 3].sum(), a[:, 4].sum()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoints", type=Path, default=None)
    ap.add_argument("--data-dir", type=Path, default=Path("../shared/data"))
    ap.add_argument("--splits", nargs="+", default=["eth", "hotel", "univ", "zara1", "zara2"])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--skip-synthetic", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    if not args.skip_synthetic:
        model = CrowdES.from_pretrained("default")
        print("| map | openings | start / end within 2 m, off | on | far starts / ends (agents), off | on |")
        print("|---|---|---|---|---|---|")
        for kind in SYNTHETIC_MAPS:
            sc = synthetic_map(kind)
            row = []
            for on in (False, True):
                configure(model, openings=on)
                row.append(shares(model, sc, args.duration, args.seeds))
            off, new = row
            print(f"| {kind} | {len(sc.openings())} | {off[0]:.2f} / {off[1]:.2f} | {new[0]:.2f} / {new[1]:.2f} | "
                  f"{off[2]:.0f} / {off[3]:.0f} of {off[4]:.0f} | {new[2]:.0f} / {new[3]:.0f} of {new[4]:.0f} |",
                  flush=True)
    if args.checkpoints is None:
        return
    print()
    print("| split | test | real start / end | off | on | on - real (points) |")
    print("|---|---|---|---|---|---|")
    for split in args.splits:
        t0 = time.perf_counter()
        sp = benchmark_split(split, data_dir=args.data_dir)
        model = load_split_model(split, args.checkpoints, data_dir=args.data_dir, device="cpu",
                                 train_missing=False)
        for rec in sp.test:
            real = opening_shares(rec.tracks, rec.scene)
            dur = rec.tracks.n_frames / rec.native_fps
            row = []
            for on in (False, True):
                configure(model, openings=on)
                row.append(shares(model, rec.scene, dur, args.seeds))
            off, new = row
            print(f"| {split} | {rec.name} | {real.start:.2f} / {real.end:.2f} | {off[0]:.2f} / {off[1]:.2f} | "
                  f"{new[0]:.2f} / {new[1]:.2f} | {100 * (new[0] - real.start):+.0f} / {100 * (new[1] - real.end):+.0f} |"
                  f"  <!-- {time.perf_counter() - t0:.0f} s -->", flush=True)


if __name__ == "__main__":
    main()
