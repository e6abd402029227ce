"""The simulator's output smoothing fitted on its training recordings (the real agents walked by the
simulator: :func:`fit_output_smoothing`), and the sigma chooser and score table shared with the
pipeline's crowd fit (:mod:`crowdes.training._crowd_smoothing`). Re-exported by
:mod:`crowdes.training.simulator`."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from crowdes.errors import ValidationError
from crowdes.simulator import ANNOTATION_KINDS, Simulator, agent_params_from_tracks, annotation_kind

__all__ = ["SMOOTHING_GRID", "choose_sigmas", "fit_output_smoothing", "mean_scores"]

SMOOTHING_GRID = (0.0, 0.06, 0.08, 0.1, 0.12, 0.15, 0.2, 0.25, 0.3)
"""Candidate output smoothing sigmas (s) for :func:`fit_output_smoothing`."""


def fit_output_smoothing(
    sim: Simulator,
    recordings: Sequence[Any],
    *,
    grid: Sequence[float] = SMOOTHING_GRID,
    seed: int = 0,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Fit the output smoothing per annotation kind on TRAINING recordings.

    Each recording is rolled out once with the ground-truth emitter protocol
    (every real agent enters at its time, start, pace and goal; generator seed
    ``seed``); its rows are then smoothed with every sigma of ``grid`` and
    compared with the recording's own tracks at their native rate with
    :func:`crowdes.metrics.kinematics`. For each annotation kind
    (:func:`~crowdes.simulator.annotation_kind`) the sigma with the lowest mean
    Kinem. over that kind's recordings is chosen; ``"default"`` is the best over
    all recordings. The network's L1-trained segments are smooth, while hand
    annotations carry point-to-point noise (ETH obsmat much more than UCY
    splines), and the benchmark scores against the raw annotations.

    Args:
        sim: The trained simulator (its current rules are used).
        recordings: :class:`crowdes.datasets.Recording` objects (training data only).
        grid: Candidate sigmas in seconds.

    Returns:
        ``{"obsmat": s, "spline": s, "default": s, "scores": {...}}`` (kinds
        without recordings are left out).
    """
    from crowdes.metrics import kinematics
    from crowdes.navmesh import NavMesh

    say = log or (lambda _s: None)
    fps = sim.config.fps
    scores: dict[str, list[list[float]]] = {}
    for rec in recordings:
        r5 = rec.at_fps(fps)
        scene = rec.scene
        nav = NavMesh.from_scene(scene, what=f"recording {rec.name!r}")
        agents = list(agent_params_from_tracks(r5.tracks).values())
        n = math.ceil(rec.tracks.n_frames / rec.native_fps * fps) + 1
        st = sim.init_state(scene)
        sim.add_agents(st, agents, nav)
        sim.step(st, nav, generator=torch.Generator().manual_seed(seed), n_frames=n)
        row = []
        for sigma in grid:
            gen = st.to_scenario(rate=fps, smoothing_s=float(sigma), navmesh=nav).resample(rec.native_fps)
            row.append(float(kinematics(gen, rec.tracks, scene=scene)))
        kind = annotation_kind(rec) or "other"
        scores.setdefault(kind, []).append(row)
        say(f"{rec.name} ({kind}): " + ", ".join(f"{g:g}: {v:.3f}" for g, v in zip(grid, row, strict=True)))
    if not scores:
        raise ValidationError("fit_output_smoothing needs at least one recording")
    out: dict[str, Any] = choose_sigmas(scores, grid)
    out["scores"] = mean_scores(scores)
    out["grid"] = [float(g) for g in grid]
    return out


def choose_sigmas(scores: dict[str, list[list[float]]], grid: Sequence[float]) -> dict[str, float]:
    """Per annotation kind (and ``"default"``: over every row), the sigma of ``grid`` whose mean score is lowest.

    Args:
        scores: kind -> rows of scores, one per sigma of ``grid`` (lower is better); kinds that are not
            annotation kinds count for the default only.
        grid: The sigmas (s).

    >>> choose_sigmas({"spline": [[0.5, 0.2, 0.3]], "obsmat": [[0.1, 0.2, 0.3]]}, [0.0, 0.1, 0.2])
    {'spline': 0.1, 'obsmat': 0.0, 'default': 0.1}
    """
    out = {kind: float(grid[int(np.argmin(np.mean(rows, axis=0)))])
           for kind, rows in scores.items() if kind in ANNOTATION_KINDS}
    every = [r for rows in scores.values() for r in rows]
    out["default"] = float(grid[int(np.argmin(np.mean(every, axis=0)))])
    return out


def mean_scores(scores: dict[str, list[list[float]]]) -> dict[str, list[float]]:
    """key -> the mean row of its score rows, rounded to 4 decimals (the tables stored in checkpoints)."""
    return {k: [round(float(v), 4) for v in np.mean(rows, axis=0)] for k, rows in scores.items()}
