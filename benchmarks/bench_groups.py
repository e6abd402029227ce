"""Groups benchmark: do the generated crowds walk in groups as the real ones do?

For each ETH/UCY split, on its (first) held-out recording: the fraction of
agents that walk with someone (linked as in ``crowdes.training._emit_data.fit_groups``:
appear within 1.0 s of each other, start within 1.2 m and end within 2.5 m)
and the occupied quadrats per agent (10 x 10 quadrats over the image, seconds
with at least one agent; groups share quadrats), for the ground truth and for
the full pipeline (``crowdes benchmark``'s rollout, the split's checkpoints),
averaged over ``--seeds`` seeds. A ratio column compares ours with the truth.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_groups.py --checkpoints CKPT --data-dir ../shared/data \
        [--splits eth hotel univ zara1 zara2] [--seeds 3]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from crowdes import CrowdScenario, Scene
from crowdes.benchmark import load_split_model
from crowdes.datasets import benchmark_split
from crowdes.metrics import quadrat_series
from crowdes.training._emit_data import fit_groups


def grouped_fraction(tracks: CrowdScenario) -> float:
    """Fraction of agents in a group of two or more (tracks resampled to 5 fps)."""
    t = tracks.resample(5.0) if tracks.fps != 5.0 else tracks
    probs, _, _ = fit_groups([t], max_size=10_000)
    p = np.asarray(probs)
    mean_size = float(p @ np.arange(1, p.size + 1))
    return 1.0 - float(p[0]) / mean_size


def quadrats_per_agent(tracks: CrowdScenario, scene: Scene, length: int) -> float:
    """Mean over the sampled seconds with agents of (occupied quadrats / agents)."""
    px = scene.world_to_pixels(np.column_stack([tracks.x, tracks.y]))
    q = quadrat_series(tracks.frame, px[:, 0], px[:, 1], tracks.agent_type, length=length,
                       step=max(round(tracks.fps), 1), bounds=(0.0, float(scene.width), 0.0, float(scene.height)))
    nz = q.counts > 0
    return float((q.coverage[nz] * 100.0 / q.counts[nz]).mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoints", type=Path, required=True)
    ap.add_argument("--data-dir", type=Path, default=Path("../shared/data"))
    ap.add_argument("--splits", nargs="+", default=["eth", "hotel", "univ", "zara1", "zara2"])
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print("| split | test | agents in groups: real / ours (ratio) | quadrats per agent: real / ours (ratio) |")
    print("|---|---|---|---|")
    for split in args.splits:
        t0 = time.perf_counter()
        sp = benchmark_split(split, data_dir=args.data_dir)
        model = load_split_model(split, args.checkpoints, data_dir=args.data_dir, device="cpu", log=print,
                                 train_missing=False)
        rec = sp.test[0]
        fps = rec.native_fps
        n = rec.tracks.n_frames
        g_real, q_real = grouped_fraction(rec.tracks), quadrats_per_agent(rec.tracks, rec.scene, n)
        g, q = [], []
        for seed in range(args.seeds):
            gen = model.generate(rec.scene, n / fps, seed=seed, fps=fps, progress=False)
            g.append(grouped_fraction(gen))
            q.append(quadrats_per_agent(gen, rec.scene, n))
        g_ours, q_ours = float(np.mean(g)), float(np.mean(q))
        print(f"| {split} | {rec.name} | {g_real:.2f} / {g_ours:.2f} ({g_ours / max(g_real, 1e-9):.2f}) | "
              f"{q_real:.3f} / {q_ours:.3f} ({q_ours / q_real:.2f}) |  <!-- {time.perf_counter() - t0:.0f} s -->",
              flush=True)


if __name__ == "__main__":
    main()
