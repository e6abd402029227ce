"""The power of M_A on the training cameras, fitted on generated crowds of the training recordings.

The denoiser is trained with start proposals at the *true* starts (jittered by a cell); at
inference they are drawn from the layout's M_A, the paper's binary "someone appears or leaves
here" map, which as a density spreads a cell with one start as much as a cell with fifty. On the
zara2 split's own training maps crowds_zara01/03, 96 % of the real starts lie within 1 m of the
image border and 35 % of M_A's mass does; a quarter of the generated trips were under 7 m (real:
15 m). ``appearance ** power`` turns the learned map into the frequency of starts where the
layout net has seen the camera; on an unseen map its peaks are guesses (ETH and HOTEL, whose
people come out of doors, get worse with any power above 1), so the fitted power applies only
to scenes of a camera with two or more training recordings (``EmitterConfig.seen_scenes``).

The fit (:func:`fit_appearance_power`) scores each candidate power on the training recordings
whose camera has another training recording (the condition of a test recording on a trained
camera: the layout net's maps depend on the scene only, so the recording's own tracks are the
only thing the net saw beyond its siblings'), with the full pipeline, against the recording's
own tracks: Kinem. and DTW, each relative to the first candidate's, summed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from crowdes.errors import ValidationError

if TYPE_CHECKING:
    from crowdes.pipeline import CrowdES

__all__ = ["APPEARANCE_POWER_GRID", "fit_appearance_power"]

APPEARANCE_POWER_GRID: tuple[float, ...] = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0)
"""Candidate powers of :func:`fit_appearance_power` (the first is the reference of the scores)."""


def fit_appearance_power(
    model: CrowdES,
    recordings: Sequence[Any],
    *,
    grid: Sequence[float] = APPEARANCE_POWER_GRID,
    seeds: Sequence[int] = (0, 1),
    eval_fps: float | None = None,
    max_duration_s: float = 300.0,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Fit ``EmitterConfig.appearance_power_seen`` on TRAINING recordings and set it on ``model``.

    Every recording's scene is signed (:func:`crowdes.emitter.scene_fingerprint`); the cameras
    with two or more recordings (:func:`crowdes.emitter.same_scene`) go into ``seen_scenes``
    (a camera seen once keeps ``appearance_power``). Those recordings are rolled out
    (their first ``max_duration_s`` seconds, each seed, the model's own population and output
    smoothing) with every power of ``grid`` on the seen scenes; the power with the lowest mean of
    ``Kinem. / Kinem.(grid[0]) + DTW / DTW(grid[0])`` is kept. Without such recordings the
    power is ``grid[0]`` and ``seen_scenes`` is empty. ``appearance_power`` (other scenes) is not changed.

    Args:
        model: The trained pipeline; its emitter's config is replaced by the fitted one.
        recordings: :class:`crowdes.datasets.Recording` objects (the emitter's training data).
        grid: Candidate powers (0.25-16).
        seeds: Rollout seeds per recording.
        eval_fps: Rate of the comparison (None: each recording's native rate).
        max_duration_s: Seconds of each recording used (> 0).
        log: Receives one line per recording and seed.

    Returns:
        ``{"power_seen", "seen_scenes", "fit": {"grid", "scores", "per_recording", "recordings",
        "seeds", "eval_fps", "max_duration_s"}}``.

    Raises:
        ValidationError: no recordings, an empty or out-of-range grid, no seeds, or a
            non-positive ``max_duration_s`` / ``eval_fps``.
    """
    from crowdes.emitter import same_scene
    from crowdes.metrics import dtw_distance, kinematics
    from crowdes.training._crowd_smoothing import _Fitted

    powers = _checked(recordings, grid, seeds, max_duration_s, eval_fps)
    say = log or (lambda _s: None)
    em = model.emitter
    tests = [_Fitted.of(rec, eval_fps, max_duration_s) for rec in recordings]
    prints = [em.layout(em.walking_scene(t.scene)).fingerprint for t in tests]
    twice = [any(same_scene(prints[i], f) for j, f in enumerate(prints) if j != i) for i in range(len(tests))]
    shared = [t for t, tw in zip(tests, twice, strict=True) if tw]
    # only cameras with two or more training recordings: there the fit measures the power, and the layout
    # net learned where people come and go from more than one crowd
    seen = tuple(sorted({f for f, tw in zip(prints, twice, strict=True) if tw}))
    base = em.config.model_copy(update={"seen_scenes": seen})
    rows: dict[str, list[list[float]]] = {}
    try:
        for t in shared:
            for s in seeds:
                kin, dt = [], []
                for p in powers:
                    em.config = base.model_copy(update={"appearance_power_seen": p})
                    sc = model.rollout(t.scene, t.duration, None, seed=int(s), fps=t.fps, progress=False).to_scenario()
                    kin.append(float(kinematics(sc, t.ref, scene=t.scene)))
                    dt.append(float(dtw_distance(sc, t.ref, scene=t.scene)))
                rows.setdefault(t.name, []).append(_relative(kin, dt))
                say(f"{t.name} (seed {s}): " + ", ".join(
                    f"power {p:g}: Kinem. {k:.3f} DTW {d:.3f}" for p, k, d in zip(powers, kin, dt, strict=True)))
    finally:
        em.config = base
    every = [r for rs in rows.values() for r in rs]
    mean = np.mean(every, axis=0) if every else np.zeros(len(powers))
    best = float(powers[int(np.argmin(mean))])
    em.config = base.model_copy(update={"appearance_power_seen": best})
    return {
        "power_seen": best, "seen_scenes": list(seen),
        "fit": {"grid": powers, "scores": [round(float(v), 4) for v in mean],
                "per_recording": {k: [round(float(v), 4) for v in np.mean(r, axis=0)] for k, r in rows.items()},
                "recordings": [t.name for t in shared], "seeds": [int(s) for s in seeds],
                "eval_fps": "native" if eval_fps is None else float(eval_fps), "max_duration_s": float(max_duration_s)},
    }


def _relative(kin: list[float], dt: list[float]) -> list[float]:
    """Kinem. and DTW of each candidate relative to the first candidate's, summed (2 = as good as it).

    >>> _relative([0.4, 0.2], [2.0, 1.0])
    [2.0, 1.0]
    """
    k0, d0 = max(kin[0], 1e-9), max(dt[0], 1e-9)
    return [k / k0 + d / d0 for k, d in zip(kin, dt, strict=True)]


def _checked(recordings: Sequence[Any], grid: Sequence[float], seeds: Sequence[int], max_duration_s: float,
             eval_fps: float | None) -> list[float]:
    if not recordings:
        raise ValidationError("fit_appearance_power: no recordings")
    try:
        powers = [float(g) for g in grid]
    except (TypeError, ValueError):
        raise ValidationError(f"fit_appearance_power: grid must be numbers, got {list(grid)!r}") from None
    if not powers or not all(0.25 <= p <= 16.0 for p in powers):
        raise ValidationError(f"fit_appearance_power: grid must hold powers in [0.25, 16], got {powers}")
    if not list(seeds):
        raise ValidationError("fit_appearance_power: no seeds")
    for name, v in (("max_duration_s", max_duration_s), ("eval_fps", eval_fps)):
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValidationError(f"fit_appearance_power: {name} must be a positive number of "
                                  f"{'seconds' if name == 'max_duration_s' else 'frames per second'}, got {v!r}")
    return powers
