"""Emitter benchmark: diffusion emitter vs the ``--no-diffusion`` ablation, layout net vs prior.

For each ETH/UCY split, on the held-out recording(s):

* layout: held-out BCE of M_A / M_P and EMD of the population-count
  distribution P, learned vs a non-learned prior (appearance along the
  walkable image border, population map = walkable area, P ~ Poisson with
  mean proportional to the walkable area);
* emission: over ``--seeds`` seeds, exact EMDs (POT) between generated and
  real agents -- joint (start, end) in metres (4-D), start points, paces
  (m/s), inter-arrival times (s) and per-second population counts -- for the
  diffusion emitter and for the ablation (starts/ends from M_A, types/paces
  from training statistics, uniform appearance times);
* quality vs sampler steps (DDIM: 50, 20, 10, 5; DPM-Solver++: 20, 10, 5, 4, 3): joint EMD and
  milliseconds per window.

Generation is emitter-only: agents walk their navmesh shortest path at their
pace (an ideal walker instead of the simulator), so this measures what the
emitter decides. Checkpoints come from
``crowdes train emitter --split S --data-dir D --out CKPT/S/emitter``.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_emitter.py --checkpoints CKPT --data-dir ../shared/data \
        [--splits eth hotel univ zara1 zara2] [--seeds 20] [--steps-seeds 3] [--json out.json] \
        [--oracle-population] [--paper-rule] [--population-correlation RHO] [--guidance K] [--ddim-steps S]
        [--sampler ddim|dpmpp_2m]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch

from crowdes.datasets import benchmark_split
from crowdes.emitter import Emitter
from crowdes.training._emit_data import layout_labels
from crowdes.training._emit_eval import (
    agent_set_from_tracks,
    emitter_emds,
    evaluate_layout,
    rollout,
)

KEYS = ("joint", "start", "pace", "interarrival", "population")


def _real(rec, fps):  # type: ignore[no-untyped-def]
    tr = rec.tracks.resample(fps) if rec.tracks.fps != fps else rec.tracks
    n_frames = tr.n_frames
    if rec.scene.length is not None:
        n_frames = max(math.floor((rec.scene.length - 1) * fps / rec.tracks.fps + 1e-9) + 1, n_frames)
    return agent_set_from_tracks(tr, n_frames=n_frames), n_frames


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoints", required=True, help="folder with <split>/emitter checkpoints")
    ap.add_argument("--data-dir", required=True)
    ap.add_argument("--splits", nargs="+", default=["eth", "hotel", "univ", "zara1", "zara2"])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--steps-seeds", type=int, default=3, help="seeds per DDIM step count (0 = skip)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", default=None, help="write all numbers here")
    ap.add_argument("--oracle-population", action="store_true",
                    help="diagnostic: replace P by the held-out recording's true count histogram")
    ap.add_argument("--paper-rule", action="store_true",
                    help="population rule counts all current agents (default: those still present at the window end)")
    ap.add_argument("--population-correlation", type=float, default=None,
                    help="override EmitterConfig.population_correlation (0 = redraw N_P every window, the paper)")
    ap.add_argument("--guidance", type=int, default=None,
                    help="override EmitterConfig.guidance_candidates (appearance-map guidance; 1 = off)")
    ap.add_argument("--ddim-steps", type=int, default=None, help="sampler steps of the main comparison")
    ap.add_argument("--sampler", choices=["ddim", "dpmpp_2m"], default=None, help="override EmitterConfig.sampler")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    results: dict[str, dict[str, object]] = {}
    wins = {"joint": 0, "population": 0}
    for split in args.splits:
        t0 = time.perf_counter()
        ck = Path(args.checkpoints) / split / "emitter"
        em = Emitter.from_pretrained(ck)
        if args.population_correlation is not None:
            em.config = em.config.model_copy(update={"population_correlation": args.population_correlation})
        if args.guidance is not None:
            em.config = em.config.model_copy(update={"guidance_candidates": args.guidance})
        if args.sampler is not None:
            em.config = em.config.model_copy(update={"sampler": args.sampler})
        if args.ddim_steps is not None:
            em.config = em.config.model_copy(update={"num_inference_steps": args.ddim_steps})
        fps = em.config.fps
        sp = benchmark_split(split, data_dir=args.data_dir)
        lay_rows = [evaluate_layout(em, rec) for rec in sp.test]
        lay = {k: float(np.mean([r[k] for r in lay_rows])) for k in lay_rows[0]}
        per: dict[str, list[dict[str, float]]] = {"diffusion": [], "no_diffusion": []}
        ms: dict[str, list[float]] = {"diffusion": [], "no_diffusion": []}
        for rec in sp.test:
            real, n_frames = _real(rec, fps)
            if args.oracle_population:
                _, _, hist = layout_labels(rec.tracks.resample(fps), rec.scene, resolution=em.layout_net.config.resolution,
                                           max_population=em.layout_net.config.max_population)
                em._layouts[rec.scene] = em.layout(rec.scene).with_probs(hist)
            for seed in range(args.seeds):
                for mode, flag in (("diffusion", True), ("no_diffusion", False)):
                    gen, timing = rollout(em, rec.scene, n_frames=n_frames, seed=seed, diffusion=flag,
                                          paper_rule=args.paper_rule)
                    per[mode].append(emitter_emds(gen, real))
                    ms[mode].append(timing["emit_ms_per_window"])
        summ = {m: {k: float(np.nanmean([r[k] for r in rows])) for k in rows[0]} for m, rows in per.items()}
        steps_rows = {}
        if args.steps_seeds > 0:
            rec = sp.test[0]
            real, n_frames = _real(rec, fps)
            # the DPM solver starts at t = 44 of M = 50: at most 45 steps
            for steps in (50, 20, 10, 5) if em.config.sampler == "ddim" else (20, 10, 5, 4, 3):
                vals, tms = [], []
                for seed in range(args.steps_seeds):
                    gen, timing = rollout(em, rec.scene, n_frames=n_frames, seed=100 + seed,
                                          num_inference_steps=steps, paper_rule=args.paper_rule)
                    vals.append(emitter_emds(gen, real))
                    tms.append(timing["emit_ms_per_window"])
                steps_rows[steps] = {
                    "joint": float(np.nanmean([v["joint"] for v in vals])),
                    "population": float(np.nanmean([v["population"] for v in vals])),
                    "ms_per_window": float(np.mean(tms)),
                }
        for k in wins:
            wins[k] += int(summ["diffusion"][k] < summ["no_diffusion"][k])
        results[split] = {"layout": lay, "emds": summ, "ms_per_window": {m: float(np.mean(v)) for m, v in ms.items()},
                          "ddim_steps": steps_rows, "seconds": time.perf_counter() - t0,
                          "training": em.training_info.get("seconds")}
        print(f"\n== {split} (held-out {', '.join(r.name for r in sp.test)}; {args.seeds} seeds; "
              f"{time.perf_counter() - t0:.0f} s)")
        print(f"layout  BCE M_A {lay['bce_a']:.4f} (prior {lay['prior_bce_a']:.4f}, 7-class input "
              f"{lay['bce_a_7class']:.4f})  BCE M_P {lay['bce_p']:.4f} (prior {lay['prior_bce_p']:.4f}, "
              f"7-class {lay['bce_p_7class']:.4f})")
        print(f"        population EMD {lay['pop_emd']:.2f} agents (prior {lay['prior_pop_emd']:.2f}); "
              f"mean pred {lay['pop_mean_pred']:.1f} / prior {lay['prior_pop_mean']:.1f} / true "
              f"{lay['pop_mean_true']:.1f}")
        print(f"{'EMD':14s}" + "".join(f"{k:>14s}" for k in KEYS) + f"{'ms/window':>12s}")
        for m in ("diffusion", "no_diffusion"):
            print(f"{m:14s}" + "".join(f"{summ[m][k]:14.3f}" for k in KEYS) + f"{np.mean(ms[m]):12.1f}")
        ratio = {k: summ["no_diffusion"][k] / summ["diffusion"][k] if summ["diffusion"][k] > 0 else float("nan")
                 for k in KEYS}
        print(f"{'ratio abl/diff':14s}" + "".join(f"{ratio[k]:14.2f}" for k in KEYS))
        print("mean population per second: real {:.2f}, diffusion {:.2f}, no-diffusion {:.2f}; "
              "fully observed agents: real {:.0f}, diffusion {:.0f}, no-diffusion {:.0f}".format(
                  summ["diffusion"]["pop_mean_real"], summ["diffusion"]["pop_mean_gen"],
                  summ["no_diffusion"]["pop_mean_gen"], summ["diffusion"]["n_real"], summ["diffusion"]["n_gen"],
                  summ["no_diffusion"]["n_gen"]))
        if steps_rows:
            print(f"{em.config.sampler} steps: " + "  ".join(
                f"{s}: joint {r['joint']:.3f} pop {r['population']:.2f} ({r['ms_per_window']:.1f} ms/win)"
                for s, r in steps_rows.items()))
    print("\n| split | joint diff / abl | start | pace | inter-arrival | population | P mean pred / true | "
          "realised pop diff / abl | ms/window diff / abl |")
    print("|---|---|---|---|---|---|---|---|---|")
    for split, r in results.items():
        e, lay, ms_ = r["emds"], r["layout"], r["ms_per_window"]  # type: ignore[index]
        cells = []
        for k in KEYS:
            a, b = e["diffusion"][k], e["no_diffusion"][k]  # type: ignore[index]
            fa, fb = (f"{a:.2f}", f"{b:.2f}")
            cells.append(f"**{fa}** / {fb}" if a < b else f"{fa} / **{fb}**")
        print(f"| {split} | " + " | ".join(cells) + f" | {lay['pop_mean_pred']:.1f} / {lay['pop_mean_true']:.1f} | "  # type: ignore[index]
              f"{e['diffusion']['pop_mean_gen']:.1f} / {e['no_diffusion']['pop_mean_gen']:.1f} | "  # type: ignore[index]
              f"{ms_['diffusion']:.1f} / {ms_['no_diffusion']:.1f} |")  # type: ignore[index]
    n = len(args.splits)
    print(f"\ndiffusion better than no-diffusion: joint (start, end) EMD on {wins['joint']}/{n} splits, "
          f"population EMD on {wins['population']}/{n} splits (target >= 4/5)")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
