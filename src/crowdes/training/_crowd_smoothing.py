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
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from crowdes.errors import ValidationError

if TYPE_CHECKING:
    from crowdes.pipeline import CrowdES

__all__ = ["CROWD_SMOOTHING_GRID", "fit_crowd_smoothing"]

CROWD_SMOOTHING_GRID: tuple[float, ...] = (0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6)
"""Candidate sigmas (s) of :func:`fit_crowd_smoothing`."""


def fit_crowd_smoothing(
    model: CrowdES,
    recordings: Sequence[Any],
    *,
    seeds: Sequence[int] = (0, 1),
    grid: Sequence[float] = CROWD_SMOOTHING_GRID,
    eval_fps: float | None = None,
    max_duration_s: float = 600.0,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Fit the pipeline's output smoothing per annotation kind on TRAINING recordings.

    For each recording (its first ``max_duration_s`` seconds) and seed, the model
    generates a crowd on the recording's scene for that long (its own population
    model, no ground truth), smooths it with every sigma of ``grid`` and scores it
    against the recording's tracks with :func:`crowdes.metrics.kinematics`.

    Args:
        model: The trained pipeline (its emitter and simulator; the simulator's rules).
        recordings: :class:`crowdes.datasets.Recording` objects (training data only).
        seeds: Rollout seeds per recording.
        grid: Candidate sigmas in seconds (non-negative).
        eval_fps: Rate of the comparison (None: each recording's native rate).
        max_duration_s: Seconds of each recording used (> 0).
        log: Receives one line per recording.

    Returns:
        ``{"default": s, "obsmat": s, "spline": s, "fit": {"scores": {kind: [mean Kinem.
        per sigma]}, "per_recording": {name: [...]}, "grid", "seeds", "recordings", "eval_fps",
        "max_duration_s"}}`` (kinds
        without recordings are left out; ``default`` is the best over all recordings).

    Raises:
        ValidationError: no recordings, an empty or negative grid, no seeds, or a
            non-positive ``max_duration_s`` / ``eval_fps``.
    """
    from crowdes.metrics import kinematics
    from crowdes.simulator import annotation_kind
    from crowdes.training.simulator import choose_sigmas, mean_scores

    sigmas = [float(g) for g in grid]
    if not recordings:
        raise ValidationError("fit_crowd_smoothing needs at least one training recording")
    if not sigmas or min(sigmas) < 0:
        raise ValidationError(f"fit_crowd_smoothing: grid must be non-empty sigmas >= 0 s, got {list(grid)}")
    if not seeds:
        raise ValidationError("fit_crowd_smoothing needs at least one seed")
    if not max_duration_s > 0 or (eval_fps is not None and not eval_fps > 0):
        raise ValidationError(f"fit_crowd_smoothing: max_duration_s ({max_duration_s}) and eval_fps ({eval_fps}) "
                              "must be > 0")
    say = log or (lambda _s: None)
    scores: dict[str, list[list[float]]] = {}
    per_recording: dict[str, list[list[float]]] = {}
    for rec in recordings:
        fps = float(eval_fps) if eval_fps is not None else float(rec.native_fps)
        part = rec if rec.tracks.n_frames / rec.tracks.fps <= max_duration_s else rec.slice_time(0.0, max_duration_s)
        ref = part.tracks if fps == part.tracks.fps else part.at_fps(fps).tracks
        duration = ref.n_frames / fps
        for s in seeds:
            run = model.rollout(part.scene, duration, None, seed=int(s), fps=fps, progress=False)
            row = [float(kinematics(run.to_scenario(smoothing_s=g), ref, scene=part.scene)) for g in sigmas]
            kind = annotation_kind(rec) or "other"
            scores.setdefault(kind, []).append(row)
            per_recording.setdefault(str(rec.name), []).append(row)
            say(f"{rec.name} ({kind}, seed {s}): " + ", ".join(f"{g:g}: {v:.3f}" for g, v in zip(sigmas, row,
                                                                                               strict=True)))
    out: dict[str, Any] = choose_sigmas(scores, sigmas)
    out["fit"] = {
        "scores": mean_scores(scores), "per_recording": mean_scores(per_recording),
        "grid": sigmas, "seeds": [int(s) for s in seeds], "recordings": [str(r.name) for r in recordings],
        "eval_fps": "native" if eval_fps is None else float(eval_fps), "max_duration_s": float(max_duration_s),
    }
    return out
