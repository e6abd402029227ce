"""``crowdes benchmark``: the paper's benchmark on a held-out split (:mod:`crowdes.benchmark`).

Registration and argument handling only; :mod:`crowdes.benchmark` imports no torch
until a benchmark runs.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from crowdes import benchmark
from crowdes.benchmark import (
    ANNOTATION_MODES,
    BASELINES,
    EMITTERS,
    METHODS,
    format_table,
    ground_truth_benchmark,
)
from crowdes.errors import ValidationError

# EMITTERS, ground_truth_benchmark and format_table: their old import path (crowdes.benchmark has them)
__all__ = ["EMITTERS", "format_table", "ground_truth_benchmark", "register"]


def register(sub: Any) -> None:
    """Add ``crowdes benchmark``."""
    p: argparse.ArgumentParser = sub.add_parser("benchmark", help="run the paper's benchmark on a split")
    p.add_argument("--split", required=True, help="eth, hotel, univ, zara1, zara2, sdd, gcs, edin")
    p.add_argument("--emitter", choices=EMITTERS, default="learned",
                   help="who decides when/where agents enter: learned (the full CrowdES pipeline, the "
                        "paper's protocol; default) or ground-truth (the real test agents)")
    p.add_argument("--fps", type=float, default=None,
                   help="comparison frame rate for --emitter learned (default: native for ETH/UCY, 5 for "
                        "SDD/GCS/EDIN)")
    p.add_argument("--trials", type=int, default=20, help="seeded trials per test recording")
    p.add_argument("--seed", type=int, default=0, help="first trial seed")
    p.add_argument("--data-dir", default=None, help="dataset root (default $CROWDES_DATA)")
    p.add_argument("--checkpoints", default="checkpoints",
                   help="checkpoint root; the simulator is read from ROOT/SPLIT/simulator")
    p.add_argument("--simulator", default=None, help="simulator checkpoint directory (overrides --checkpoints)")
    p.add_argument("--methods", default=None,
                   help="comma list of crowdes, se_orca, vae: exactly these run, plus the --baselines not listed "
                        "(default: crowdes and the --baselines)")
    p.add_argument("--baselines", default="se_orca",
                   help="comma list of the baselines run next to CrowdES: se_orca (default), vae (the paper's "
                        "VAE baseline; its emitter is trained into ROOT/SPLIT/emitter_vae when missing)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--threads", type=int, default=0,
                   help="torch CPU threads (default 0 = torch's default, what the documented tables used; "
                   "give 1 when several jobs share the cores)")
    p.add_argument("--json", default=None, help="write {method: {metric: value}} here")
    p.add_argument("--temperature", type=float, default=None, help="override the state-sampling temperature")
    p.add_argument("--smoothing", type=float, default=None, help="override the output smoothing (s)")
    p.add_argument("--goal-radius", type=float, default=None, help="override the arrival radius (m)")
    p.add_argument("--annotation", choices=ANNOTATION_MODES, default="none",
                   help="CrowdES output smoothing: none = the rollout default (user setting); auto = the sigma "
                        "the simulator fitted on its training recordings for the test recording's annotation "
                        "kind (obsmat / spline, from the recording's metadata; imitates annotation noise); "
                        "both = report both rows (crowdes, crowdes_annotation)")
    p.set_defaults(func=_run)


def _methods(text: str | None, baselines: str = "se_orca") -> tuple[str, ...]:
    """The methods to run: every one ``--methods`` lists, then the chosen baselines it does not list;
    without ``--methods``, CrowdES and the chosen baselines. Nothing listed is dropped."""
    if text is None:
        text = "crowdes"
        implicit = True
    else:
        implicit = False
    methods = tuple(m.strip() for m in text.split(",") if m.strip())
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise ValidationError(f"--methods must be a comma list of {', '.join(METHODS)}; got {text!r}")
    chosen = tuple(b.strip() for b in baselines.split(",") if b.strip())
    bad = [b for b in chosen if b not in BASELINES]
    if bad or len(set(chosen)) != len(chosen):
        raise ValidationError(f"--baselines must be a comma list of distinct {', '.join(BASELINES)}; got "
                              f"{baselines!r} (unknown: {', '.join(bad) or 'none'})")
    if implicit or "se_orca" in methods:
        return methods + tuple(b for b in chosen if b not in methods)
    # an explicit list without se_orca: the default --baselines does not add it back
    return methods + tuple(b for b in chosen if b not in methods and b != "se_orca")


def _run(args: argparse.Namespace) -> int:
    from crowdes._cli_io import check_output_paths

    check_output_paths(json=args.json)
    if args.threads < 0:
        raise ValidationError(f"--threads must be >= 0, got {args.threads}")
    if args.threads > 0:
        import torch

        torch.set_num_threads(int(args.threads))
    methods = _methods(args.methods, args.baselines)
    if args.trials < 1:
        raise ValidationError(f"--trials must be >= 1, got {args.trials}")
    if args.emitter != "learned" and "vae" in methods:
        raise ValidationError("--baselines vae needs --emitter learned (the VAE replaces the learned emitter's "
                              "diffusion model; --emitter ground-truth has no emitter)")
    t0 = time.perf_counter()
    if args.emitter == "learned":
        res: dict[str, Any] = benchmark.learned_benchmark(
            args.split, data_dir=args.data_dir, checkpoints=args.checkpoints, trials=args.trials,
            seed=args.seed, device=args.device, fps=args.fps, methods=methods, annotation=args.annotation,
        )
    else:
        sim_dir = args.simulator or str(Path(args.checkpoints) / args.split / "simulator")
        res = ground_truth_benchmark(
            args.split, data_dir=args.data_dir, simulator_dir=sim_dir if "crowdes" in methods else None,
            trials=args.trials, seed=args.seed, device=args.device, methods=methods, annotation=args.annotation,
            rules={k: v for k, v in (("temperature", args.temperature), ("smoothing_s", args.smoothing),
                                     ("goal_radius", args.goal_radius)) if v is not None},
        )
    print(format_table(args.split, benchmark.method_results(res)))
    print(f"({args.trials} trials, emitter {args.emitter}, {time.perf_counter() - t0:.0f} s)")
    if args.json:
        benchmark.write_json(args.json, res)
    return 0
