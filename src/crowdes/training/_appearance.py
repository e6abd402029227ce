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
    Then, at that power, each of those recordings is generated once more aiming at its camera's share
    of starts and ends near an opening as measured on its *sibling* recordings
    (:func:`~crowdes.emitter.fit_opening_fraction`, leave one out); each camera whose recordings score
    lower that way keeps its shares over all its recordings in ``seen_openings``.

    Args:
        model: The trained pipeline; its emitter's config is replaced by the fitted one.
        recordings: :class:`crowdes.datasets.Recording` objects (the emitter's training data).
        grid: Candidate powers (0.25-16).
        seeds: Rollout seeds per recording.
        eval_fps: Rate of the comparison (None: each recording's native rate).
        max_duration_s: Seconds of each recording used (> 0).
        log: Receives one line per recording and seed.

    Returns:
        ``{"power_seen", "seen_scenes", "seen_openings", "fit": {"grid", "scores", "per_recording",
        "openings_scores" ({camera's first recording: [without, with]}), "recordings", "seeds", "eval_fps", "max_duration_s"}}``.

    Raises:
        ValidationError: no recordings, an empty or out-of-range grid, no seeds, or a
            non-positive ``max_duration_s`` / ``eval_fps``.
    """
    from crowdes.emitter import same_scene
    from crowdes.training._crowd_smoothing import _Fitted

    powers = _checked(recordings, grid, seeds, max_duration_s, eval_fps)
    say = log or (lambda _s: None)
    em = model.emitter
    tests = [_Fitted.of(rec, eval_fps, max_duration_s) for rec in recordings]
    prints = [em.layout(em.walking_scene(t.scene)).fingerprint for t in tests]
    camera = [[j for j, f in enumerate(prints) if same_scene(p, f)] for p in prints]  # each recording's camera
    # only cameras with two or more training recordings: there the fit measures the power, and the layout
    # net learned where people come and go from more than one crowd
    shared = [i for i in range(len(tests)) if len(camera[i]) > 1]
    seen = tuple(sorted({prints[i] for i in shared}))
    base = em.config.model_copy(update={"seen_scenes": seen, "seen_openings": ()})
    rows: dict[str, list[list[float]]] = {}
    first: dict[tuple[int, int], tuple[float, float]] = {}  # (recording, seed) -> Kinem., DTW at grid[0]
    try:
        for i in shared:
            for s in seeds:
                scores = [_score(model, tests[i], int(s), base.model_copy(update={"appearance_power_seen": p}))
                          for p in powers]
                first[(i, int(s))] = scores[0]
                rows.setdefault(tests[i].name, []).append(_relative([k for k, _ in scores], [d for _, d in scores]))
                say(f"{tests[i].name} (seed {s}): " + ", ".join(
                    f"power {p:g}: Kinem. {k:.3f} DTW {d:.3f}" for p, (k, d) in zip(powers, scores, strict=True)))
        every = [r for rs in rows.values() for r in rs]
        mean = np.mean(every, axis=0) if every else np.zeros(0)  # nothing to score: the first power
        best = float(powers[int(np.argmin(mean))]) if every else float(powers[0])
        with_op, without = _opening_rows(model, recordings, tests, prints, camera, shared,
                                         base.model_copy(update={"appearance_power_seen": best}),
                                         first, [r[powers.index(best)] for i in shared for r in rows[tests[i].name]],
                                         seeds, say)
    finally:
        em.config = base
    # per camera: its shares are kept where they scored lower on its own recordings
    kept = [c for c in with_op if float(np.mean(with_op[c])) < float(np.mean(without[c]))]
    shares = {f: _camera_shares(recordings, prints, f, float(base.opening_radius_m)) for f in seen
              if any(same_scene(f, prints[c]) for c in kept)}
    openings = tuple((f, *v) for f, v in shares.items() if v is not None)
    em.config = base.model_copy(update={"appearance_power_seen": best, "seen_openings": openings})
    return {
        "power_seen": best, "seen_scenes": list(seen), "seen_openings": [list(o) for o in openings],
        "fit": {"grid": powers, "scores": [round(float(v), 4) for v in mean],
                "per_recording": {k: [round(float(v), 4) for v in np.mean(r, axis=0)] for k, r in rows.items()},
                "openings_scores": {tests[c].name: [round(float(np.mean(without[c])), 4),
                                                    round(float(np.mean(with_op[c])), 4)] for c in with_op},
                "recordings": [tests[i].name for i in shared], "seeds": [int(s) for s in seeds],
                "eval_fps": "native" if eval_fps is None else float(eval_fps), "max_duration_s": float(max_duration_s)},
    }


def _opening_rows(model: CrowdES, recordings: Sequence[Any], tests: list[Any], prints: list[str],
                  camera: list[list[int]], shared: list[int], cfg: Any, first: dict[tuple[int, int], tuple[float, float]],
                  best_rows: list[float], seeds: Sequence[int],
                  say: Callable[[str], None]) -> tuple[dict[int, list[float]], dict[int, list[float]]]:
    """Scores of each shared recording aiming at its camera's opening shares measured on its siblings
    (leave one out), and the same rows at the best power alone, keyed by the camera's first recording.

    ``best_rows`` holds the relative score at the best power for ``shared`` x ``seeds`` in that order.
    """
    from crowdes.emitter import fit_opening_fraction

    radius = float(cfg.opening_radius_m)
    with_op: dict[int, list[float]] = {}
    without: dict[int, list[float]] = {}
    for n, i in enumerate(shared):
        target = fit_opening_fraction([recordings[j] for j in camera[i] if j != i], radius_m=radius)
        if target is None:
            continue
        for m, s in enumerate(seeds):
            k, d = _score(model, tests[i], int(s), cfg.model_copy(update={"seen_openings": ((prints[i], *target),)}))
            k0, d0 = first[(i, int(s))]
            with_op.setdefault(camera[i][0], []).append(_relative([k0, k], [d0, d])[1])
            without.setdefault(camera[i][0], []).append(best_rows[n * len(seeds) + m])
            say(f"{tests[i].name} (seed {s}): power {cfg.appearance_power_seen:g} + its camera's opening shares "
                f"{target[0]:.2f} / {target[1]:.2f}: Kinem. {k:.3f} DTW {d:.3f}")
    return with_op, without


def _score(model: CrowdES, t: Any, seed: int, config: Any) -> tuple[float, float]:
    """Kinem. and DTW of the model's crowd on a training recording under an emitter config."""
    from crowdes.metrics import dtw_distance, kinematics

    model.emitter.config = config
    sc = model.rollout(t.scene, t.duration, None, seed=seed, fps=t.fps, progress=False).to_scenario()
    return float(kinematics(sc, t.ref, scene=t.scene)), float(dtw_distance(sc, t.ref, scene=t.scene))


def _camera_shares(recordings: Sequence[Any], prints: list[str], sig: str,
                   radius: float) -> tuple[float, float] | None:
    """The opening shares of all the training recordings of one camera (None: its scene has no opening)."""
    from crowdes.emitter import fit_opening_fraction, same_scene

    return fit_opening_fraction([r for r, f in zip(recordings, prints, strict=True) if same_scene(sig, f)],
                                radius_m=radius)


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
