"""The output smoothing of a whole pipeline, fitted on generated crowds of the training maps.

:func:`crowdes.training.simulator.fit_output_smoothing` fits the smoothing of the simulator
walking the *real* agents (ground-truth emission). A generated crowd is rougher than that
(segment joins, separation pushes, paces the simulator rarely saw): on the ZARA1 split's
training maps its acceleration EMD is 1.44 unsmoothed against 0.41 at 0.2-0.3 s. This fit
rolls the full pipeline (emitter + simulator) out on each training map and picks, per
annotation kind and over all recordings, the sigma with the lowest mean Kinem. against
the recording's own tracks. The table goes into the simulator checkpoint
(``crowd_smoothing``); :meth:`crowdes.simulator.Simulator.from_pretrained` takes its
``default`` as the rollout rules' ``smoothing_s``.

For an annotation kind whose training recordings share one key spacing (``obsmat``: a click
every 0.4 s), the fit also tries the crowd passed through that annotation
(``Rollout.to_scenario(annotation=...)``, :func:`crowdes.scenario.emulate_annotation`: keys
at that spacing, click noise from ``noise_grid``, straight lines between, then the separation); where that scores lower than every sigma, the table
keeps it under ``annotation`` (and the kind's sigma is 0: the emulation's lines are its only
smoothing).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from crowdes.errors import ValidationError
from crowdes.scenario import AnnotationEmulation, annotation_interval

if TYPE_CHECKING:
    from crowdes.pipeline import CrowdES

__all__ = ["ANNOTATION_NOISE_GRID", "CROWD_SMOOTHING_GRID", "fit_crowd_smoothing"]

CROWD_SMOOTHING_GRID: tuple[float, ...] = (0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6)
"""Candidate sigmas (s) of :func:`fit_crowd_smoothing`."""

ANNOTATION_NOISE_GRID: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0)
"""Candidate click noises (image pixels) of the annotation emulation in :func:`fit_crowd_smoothing`:
annotators click pixels, so one noise carries over between cameras of different scales."""

_INTERVAL_SPREAD = 1.35
"""A kind's recordings share a key spacing when the largest is at most this times the smallest."""


def fit_crowd_smoothing(
    model: CrowdES,
    recordings: Sequence[Any],
    *,
    seeds: Sequence[int] = (0, 1),
    grid: Sequence[float] = CROWD_SMOOTHING_GRID,
    noise_grid: Sequence[float] = ANNOTATION_NOISE_GRID,
    eval_fps: float | None = None,
    max_duration_s: float = 600.0,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Fit the pipeline's output smoothing per annotation kind on TRAINING recordings.

    For each recording (its first ``max_duration_s`` seconds) and seed, the model
    generates a crowd on the recording's scene for that long (its own population
    model, no ground truth), smooths it with every sigma of ``grid`` and scores it
    against the recording's tracks with :func:`crowdes.metrics.kinematics`. For a
    named annotation kind whose recordings share one key spacing
    (:func:`crowdes.scenario.annotation_interval` within a factor 1.35, at least two
    frames), the unsmoothed crowd is also passed through that annotation with every
    click noise of ``noise_grid`` and scored the same way.

    Args:
        model: The trained pipeline (its emitter and simulator; the simulator's rules).
        recordings: :class:`crowdes.datasets.Recording` objects (training data only).
        seeds: Rollout seeds per recording.
        grid: Candidate sigmas in seconds (non-negative).
        noise_grid: Candidate click noises in image pixels (non-negative; empty: no emulation).
        eval_fps: Rate of the comparison (None: each recording's native rate).
        max_duration_s: Seconds of each recording used (> 0).
        log: Receives one line per recording.

    Returns:
        ``{"default": s, "obsmat": s, "spline": s, "fit": {"scores": {kind: [mean Kinem.
        per sigma]}, "per_recording": {name: [...]}, "grid", "seeds", "recordings", "eval_fps",
        "max_duration_s", "annotation_fit"}}`` (kinds without recordings are left out;
        ``default`` is the best over all recordings), plus ``"annotation": {kind:
        {"interval_s", "noise_px"}}`` for the kinds where the emulation scored best.

    Raises:
        ValidationError: no recordings, an empty or negative grid, no seeds, or a
            non-positive ``max_duration_s`` / ``eval_fps``.
    """
    from crowdes.metrics import kinematics
    from crowdes.training._output_smoothing import choose_sigmas, mean_scores

    sigmas, noises = _checked(recordings, grid, noise_grid, seeds, max_duration_s, eval_fps)
    say = log or (lambda _s: None)
    tests = [_Fitted.of(rec, eval_fps, max_duration_s) for rec in recordings]
    intervals = _shared_intervals(tests, noises, say)
    scores: dict[str, list[list[float]]] = {}
    emulated: dict[str, list[list[float]]] = {}
    per_recording: dict[str, list[list[float]]] = {}
    for t in tests:
        for s in seeds:
            run = model.rollout(t.scene, t.duration, None, seed=int(s), fps=t.fps, progress=False)
            row = [float(kinematics(run.to_scenario(smoothing_s=g), t.ref, scene=t.scene)) for g in sigmas]
            scores.setdefault(t.kind, []).append(row)
            per_recording.setdefault(t.name, []).append(row)
            line = ", ".join(f"{g:g}: {v:.3f}" for g, v in zip(sigmas, row, strict=True))
            if t.kind in intervals:
                erow = [float(kinematics(run.to_scenario(smoothing_s=0.0, annotation=AnnotationEmulation(
                    intervals[t.kind], noise_px=n), annotation_seed=int(s)), t.ref, scene=t.scene)) for n in noises]
                emulated.setdefault(t.kind, []).append(erow)
                line += "; annotated, noise " + ", ".join(f"{n:g} px: {v:.3f}" for n, v in zip(noises, erow,
                                                                                               strict=True))
            say(f"{t.name} ({t.kind}, seed {s}): {line}")
    out: dict[str, Any] = choose_sigmas(scores, sigmas)
    chosen = _better_emulations(emulated, scores, intervals, noises)
    for kind in chosen:
        out[kind] = 0.0  # the emulation's straight lines are the kind's only smoothing
    if chosen:
        out["annotation"] = chosen
    out["fit"] = {
        "scores": mean_scores(scores), "per_recording": mean_scores(per_recording),
        "grid": sigmas, "seeds": [int(s) for s in seeds], "recordings": [str(r.name) for r in recordings],
        "eval_fps": "native" if eval_fps is None else float(eval_fps), "max_duration_s": float(max_duration_s),
        "annotation_fit": {"intervals_s": {t.name: t.interval for t in tests}, "shared_s": intervals,
                           "noise_grid": noises, "scores": mean_scores(emulated)},
    }
    return out


def _checked(recordings: Sequence[Any], grid: Sequence[float], noise_grid: Sequence[float], seeds: Sequence[int],
             max_duration_s: float, eval_fps: float | None) -> tuple[list[float], list[float]]:
    """The fit's arguments checked: (sigmas, noises)."""
    try:
        sigmas = [float(g) for g in grid]
        noises = [float(n) for n in noise_grid]
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"fit_crowd_smoothing: grid and noise_grid must be numbers ({exc})") from None
    if not recordings:
        raise ValidationError("fit_crowd_smoothing needs at least one training recording")
    if not sigmas or any(not 0 <= g < np.inf for g in sigmas):
        raise ValidationError(f"fit_crowd_smoothing: grid must be non-empty sigmas >= 0 s, got {list(grid)}")
    if any(not 0 <= n < np.inf for n in noises):
        raise ValidationError(f"fit_crowd_smoothing: noise_grid must be noises >= 0 px, got {list(noise_grid)}")
    if not seeds:
        raise ValidationError("fit_crowd_smoothing needs at least one seed")
    if not max_duration_s > 0 or (eval_fps is not None and not eval_fps > 0):
        raise ValidationError(f"fit_crowd_smoothing: max_duration_s ({max_duration_s}) and eval_fps ({eval_fps}) "
                              "must be > 0")
    return sigmas, noises


def _better_emulations(emulated: dict[str, list[list[float]]], scores: dict[str, list[list[float]]],
                       intervals: dict[str, float], noises: Sequence[float]) -> dict[str, dict[str, float]]:
    """Per kind, the click noise with the lowest mean score, where it beats the kind's best sigma."""
    chosen: dict[str, dict[str, float]] = {}
    for kind, rows in emulated.items():
        mean_e = np.mean(rows, axis=0)
        best = int(np.argmin(mean_e))
        if mean_e[best] < float(np.min(np.mean(scores[kind], axis=0))):
            chosen[kind] = {"interval_s": intervals[kind], "noise_px": float(noises[best])}
    return chosen


@dataclass(frozen=True)
class _Fitted:
    """One training recording as the fit compares with it."""

    name: str
    kind: str  # annotation kind, "other" when unnamed
    fps: float  # comparison rate
    ref: Any  # CrowdScenario at fps
    duration: float  # s
    scene: Any
    interval: float | None  # s, the reference's annotation key spacing

    @classmethod
    def of(cls, rec: Any, eval_fps: float | None, max_duration_s: float) -> _Fitted:
        from crowdes.simulator import annotation_kind

        fps = float(eval_fps) if eval_fps is not None else float(rec.native_fps)
        part = rec if rec.tracks.n_frames / rec.tracks.fps <= max_duration_s else rec.slice_time(0.0, max_duration_s)
        ref = part.tracks if fps == part.tracks.fps else part.at_fps(fps).tracks
        return cls(str(rec.name), annotation_kind(rec) or "other", fps, ref, ref.n_frames / fps, part.scene,
                   annotation_interval(ref))


def _shared_intervals(tests: Sequence[_Fitted], noises: Sequence[float],
                      say: Callable[[str], None]) -> dict[str, float]:
    """Key spacing (s) per named annotation kind whose recordings agree on one (see fit_crowd_smoothing)."""
    out: dict[str, float] = {}
    if not noises:
        return out
    for kind in sorted({t.kind for t in tests} - {"other"}):
        mine = [t for t in tests if t.kind == kind]
        vals = [t.interval for t in mine]
        if any(v is None for v in vals):
            say(f"annotation {kind}: no key spacing on " + ", ".join(t.name for t in mine if t.interval is None))
            continue
        got = [float(v) for v in vals if v is not None]
        if max(got) > _INTERVAL_SPREAD * min(got) or any(v * t.fps < 2.0 for v, t in zip(got, mine, strict=True)):
            say(f"annotation {kind}: key spacings disagree or are under two frames ("
                + ", ".join(f"{t.name} {v:g} s" for t, v in zip(mine, got, strict=True)) + "): no emulation")
            continue
        out[kind] = round(float(np.median(got)), 6)
        say(f"annotation {kind}: keys every {out[kind]:g} s")
    return out
