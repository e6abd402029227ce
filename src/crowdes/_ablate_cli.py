"""``crowdes ablate``: the paper's ablation tables (Tables 2-4) on a split (:mod:`crowdes.benchmark._ablate`).

Registration and argument handling only; torch is imported when a table runs.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from crowdes.errors import ValidationError

__all__ = ["register"]

_TABLES = ("emitter", "simulator", "states")


def register(sub: Any) -> None:
    """Add ``crowdes ablate``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "ablate", help="the paper's ablation tables: emitter, simulator or states (number of behaviour states)",
    )
    p.add_argument("table", choices=_TABLES,
                   help="emitter (Table 2), simulator (Table 3) or states (Table 4: B = 1 .. 32)")
    p.add_argument("--split", required=True, help="benchmark split (the paper: sdd)")
    p.add_argument("--trials", type=int, default=20, help="seeded trials per test recording")
    p.add_argument("--seed", type=int, default=0, help="first trial seed")
    p.add_argument("--data-dir", default=None, help="dataset root (default $CROWDES_DATA)")
    p.add_argument("--checkpoints", required=True,
                   help="checkpoint root: the full model in ROOT/SPLIT, the variants in ROOT/SPLIT/ablations "
                        "(trained there when missing; results cached there)")
    p.add_argument("--variants", default=None, help="comma list: run only these variants, in this order (default: all, in the paper's order)")
    p.add_argument("--fps", type=float, default=None, help="comparison frame rate (default: the benchmark's)")
    p.add_argument("--device", default="cpu", help="torch device (cpu, cuda)")
    p.add_argument("--threads", type=int, default=0, help="torch CPU threads (0 = torch's default)")
    p.add_argument("--json", default=None, help="write {variant: {metric: value}} here")
    p.add_argument("--simulator-steps", type=int, default=None,
                   help="smoke tests only: train the simulator variants with this many steps instead of the full "
                        "budget (such checkpoints are cached like full ones: use a fresh --checkpoints root)")
    p.add_argument("--diffusion-steps", type=int, default=None,
                   help="smoke tests only: the emitter variants' agent-model steps (same caveat)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from crowdes import benchmark
    from crowdes._cli_io import check_output_paths
    from crowdes.benchmark import ABLATION_TABLES, format_ablation, run_ablation

    check_output_paths(json=args.json)
    if args.threads < 0:
        raise ValidationError(f"--threads must be >= 0, got {args.threads}")
    if args.trials < 1:
        raise ValidationError(f"--trials must be >= 1, got {args.trials}")
    only = None
    if args.variants is not None:
        only = tuple(v.strip() for v in args.variants.split(",") if v.strip())
        bad = [v for v in only if v not in ABLATION_TABLES[args.table]]
        if bad or not only:
            named = ", ".join(bad) if bad else repr(args.variants)
            raise ValidationError(f"--variants: unknown {args.table} variant(s) {named}; "
                                  f"expected a comma list of {', '.join(ABLATION_TABLES[args.table])}")
    if str(args.device).startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise ValidationError("--device cuda requested but CUDA is not available")
    if args.threads > 0:
        import torch

        torch.set_num_threads(int(args.threads))
    steps = {k: v for k, v in (("max_steps", args.simulator_steps), ("diffusion_steps", args.diffusion_steps))
             if v is not None}
    t0 = time.perf_counter()
    res = run_ablation(args.table, args.split, data_dir=args.data_dir, checkpoints=args.checkpoints,
                       trials=args.trials, seed=args.seed, device=args.device, fps=args.fps, steps=steps or None,
                       only=only)
    print(format_ablation(args.table, args.split, res))
    print(f"(ours, {args.trials} trials; in brackets the paper's SDD numbers; {time.perf_counter() - t0:.0f} s; "
          f"trained now: {', '.join(res['protocol']['trained']) or 'nothing'})")
    if args.json:
        benchmark.write_json(args.json, res)
    return 0
