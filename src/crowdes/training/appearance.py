"""``crowdes train appearance``: fit the power of M_A on the training cameras of a trained pipeline.

The fit (:func:`crowdes.training.fit_appearance_power`) rolls the model out on its training
recordings and stores ``appearance_power_seen``, ``seen_scenes``, ``seen_openings`` and ``seen_starts``
in the emitter checkpoint's config; no weights are touched. Run it before ``crowdes train smoothing`` (the smoothing is fitted
on the crowds the emitter makes).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from crowdes.training._appearance import APPEARANCE_POWER_GRID, fit_appearance_power
from crowdes.training._runtime import fit_cli_kwargs, fit_inputs, fit_parser

__all__ = ["APPEARANCE_POWER_GRID", "fit_appearance_power", "fit_model_appearance", "register_train"]


def fit_model_appearance(
    model_dir: str | Path,
    *,
    split: str | None = None,
    recordings: list[str] | None = None,
    data_dir: str | Path | None = None,
    seeds: tuple[int, ...] = (0, 1),
    eval_fps: float | None = None,
    max_duration_s: float = 300.0,
    device: str = "cpu",
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Fit and store the M_A power of the model in ``model_dir`` (``emitter/config.json`` gets it).

    Arguments as :func:`crowdes.training.fit_model_smoothing`; ``max_duration_s``: seconds of
    each recording used.

    Returns:
        The fit's record (see :func:`fit_appearance_power`), also stored in the emitter's
        ``training`` info under ``"appearance_fit"``.
    """
    d = Path(model_dir)
    model, recs, fps = fit_inputs(d, split=split, recordings=recordings, data_dir=data_dir, eval_fps=eval_fps,
                                  device=device)
    out = fit_appearance_power(model, recs, seeds=seeds, eval_fps=fps, max_duration_s=max_duration_s, log=log)
    if split is not None:
        out["fit"]["split"] = split
    em = model.emitter
    em.training_info["appearance_fit"] = out["fit"]
    em.to("cpu").save_pretrained(d / "emitter")
    return out


def register_train(sub: Any) -> None:
    """Add ``crowdes train appearance``."""
    p = fit_parser(sub, "appearance", "fit the power of the appearance map M_A on a trained model's training cameras")
    p.add_argument("--max-duration", type=float, default=300.0, help="seconds of each recording used (default 300)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    out = fit_model_appearance(args.model, max_duration_s=args.max_duration, **fit_cli_kwargs(args, "appearance"))
    sts = "; ".join(f"{k}'s camera {a:.3f} -> {b:.3f}" for k, (a, b) in out["fit"]["starts_scores"].items())
    pops = "; ".join(f"{k} {r['fraction'] or 'none'}" for k, r in out["fit"]["population_scores"].items())
    dens = (f"the cameras' own start densities ({sts or 'none scored'}): kept on {len(out['seen_starts'])} "
            f"signatures; their recent crowd level ({pops or 'none scored'}): kept on "
            f"{len(out['seen_population'])} ({time.perf_counter() - t0:.0f} s)")
    if not out["fit"]["recordings"]:
        print(f"M_A power of {args.model}: no camera with two or more training recordings, every scene keeps "
              f"M_A's power {out['power_seen']:g}; {dens}", file=sys.stdout)
        return 0
    scores = ", ".join(f"{g:g}: {v:.3f}" for g, v in zip(out["fit"]["grid"], out["fit"]["scores"], strict=True))
    ops = "; ".join(f"{k}'s camera {a:.3f} -> {b:.3f}" for k, (a, b) in out["fit"]["openings_scores"].items())
    print(f"M_A power of {args.model} on its cameras with 2+ training recordings ({len(out['seen_scenes'])} "
          f"scene signatures): {out['power_seen']:g} (scores {scores}); their own opening shares "
          f"({ops or 'none'}): kept on {len(out['seen_openings'])} signatures; {dens}", file=sys.stdout)
    return 0
