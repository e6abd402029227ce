"""``crowdes train smoothing``: fit a trained pipeline's output smoothing on generated crowds.

The fit (:func:`crowdes.training.fit_crowd_smoothing`) rolls the model out on its training
maps and stores the chosen sigmas in the simulator checkpoint as ``crowd_smoothing``; the
simulator's weights are not touched.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from crowdes.training._crowd_smoothing import CROWD_SMOOTHING_GRID, fit_crowd_smoothing
from crowdes.training._runtime import fit_cli_kwargs, fit_inputs, fit_parser

__all__ = ["CROWD_SMOOTHING_GRID", "fit_crowd_smoothing", "fit_model_smoothing", "register_train"]


def fit_model_smoothing(
    model_dir: str | Path,
    *,
    split: str | None = None,
    recordings: list[str] | None = None,
    data_dir: str | Path | None = None,
    seeds: tuple[int, ...] = (0, 1),
    eval_fps: float | None = None,
    device: str = "cpu",
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Fit and store the crowd smoothing of the model in ``model_dir`` (``emitter/`` + ``simulator/``).

    Args:
        model_dir: Pipeline checkpoint directory; ``simulator/config.json`` gets the table.
        split: Fit on this benchmark split's training recordings (compared at the
            benchmark's rate: native for ETH/UCY, 5 fps otherwise, unless ``eval_fps``).
        recordings: Else these recordings by name (default: every ETH/UCY recording, the
            default model's training data), at their native rate unless ``eval_fps``.
        data_dir: Dataset root (``$CROWDES_DATA`` when None).
        seeds: Rollout seeds per recording.
        eval_fps: Rate of the comparison.
        device: Torch device of the rollouts.
        log: Receives one line per recording and seed.

    Returns:
        The stored table (see :func:`fit_crowd_smoothing`).

    Raises:
        CheckpointError: ``model_dir`` is not a pipeline checkpoint.
        ValidationError: both ``split`` and ``recordings`` given.
    """
    d = Path(model_dir)
    model, recs, fps = fit_inputs(d, split=split, recordings=recordings, data_dir=data_dir, eval_fps=eval_fps,
                                  device=device)
    sim = model.simulator
    table = fit_crowd_smoothing(model, recs, seeds=seeds, eval_fps=fps, log=log)
    if split is not None:
        table["fit"]["split"] = split
    sim.meta["crowd_smoothing"] = table
    sim.to("cpu").save_pretrained(d / "simulator")
    return table


def register_train(sub: Any) -> None:
    """Add ``crowdes train smoothing``."""
    p = fit_parser(sub, "smoothing", "fit a trained model's output smoothing on crowds it generates on its training maps")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    table = fit_model_smoothing(args.model, **fit_cli_kwargs(args, "smoothing"))
    kinds = ", ".join(f"{k} {v:g} s" for k, v in table.items() if isinstance(v, float))
    for k, e in (table.get("annotation") or {}).items():
        kinds += f"; {k} annotated: keys every {e['interval_s']:g} s, click noise {e['noise_px']:g} px"
    print(f"crowd smoothing of {args.model}: {kinds} ({time.perf_counter() - t0:.0f} s)", file=sys.stdout)
    return 0
