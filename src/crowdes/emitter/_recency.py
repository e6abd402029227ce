"""A trained camera's recent crowd level, where its one long training recording says it forecasts better.

The layout net's P is the histogram of agents per frame over the whole of the training recordings
of a scene. On a camera whose training is one long recording cut in time (GCS, Edinburgh: the
test part is the next stretch of the same recording or day), the level drifts through the
recording (the Edinburgh day peaks at lunch and empties towards the evening), and the near future
looks more like the recent past than like the day's mean. Whether it does, and over which stretch,
is measured on the training recording itself (:func:`fit_recent_population`): its last stretch is
held out, and the stretch before it is compared with everything before it as a forecast.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from crowdes._types import FloatArray, IntArray
from crowdes.errors import ValidationError
from crowdes.metrics import emd_1d, quadrat_series

__all__ = ["RECENCY_FRACTIONS", "RECENCY_MARGIN", "RECENCY_MIN_GAIN", "RECENCY_MIN_WINDOW_S", "count_series", "fit_recent_population"]

RECENCY_FRACTIONS: tuple[float, ...] = (0.25, 0.125)
"""Candidate stretches (fractions of the recording) of :func:`fit_recent_population`."""

RECENCY_MARGIN = 0.5
"""The recent stretch must forecast with at most this share of the whole's error (a steady crowd's two
errors are both sampling noise, and either wins half the time)."""

RECENCY_MIN_GAIN = 0.05
"""... and gain at least this share of the held-out stretch's mean count (at least this many agents)."""

RECENCY_MIN_WINDOW_S = 300.0
"""Shortest stretch (s) scored: a count histogram over less is a handful of independent values."""


def count_series(tracks: Any) -> IntArray:
    """(T,) agents present once per second, sampled as the scene-level metrics sample them
    (:func:`crowdes.metrics.quadrat_series`: frames ``0, step, 2 step, ...``, ``step = round(fps)``).

    Example:
        >>> from crowdes.scenario import CrowdScenario
        >>> tr = CrowdScenario.from_arrays([0, 0, 1], [0, 1, 1], [0.0, 1.0, 5.0], [0.0] * 3, fps=1.0)
        >>> count_series(tr).tolist()
        [1, 2]
    """
    step = max(round(float(tracks.fps)), 1)
    f = np.asarray(tracks.frame, dtype=np.int64)
    zeros = np.zeros(f.size)
    out: IntArray = quadrat_series(f, zeros, zeros, np.zeros(f.size, dtype=np.int64), length=int(tracks.n_frames),
                                   step=step, bounds=(0.0, 1.0, 0.0, 1.0), grid=1).counts
    return out


def _histogram(counts: IntArray, k: int) -> FloatArray:
    h = np.bincount(np.minimum(counts, k - 1), minlength=k).astype(np.float64)
    out: FloatArray = h / max(h.sum(), 1.0)
    return out


def fit_recent_population(
    tracks: Any,
    *,
    k: int,
    fractions: Sequence[float] = RECENCY_FRACTIONS,
    min_window_s: float = RECENCY_MIN_WINDOW_S,
) -> tuple[FloatArray | None, dict[str, Any]]:
    """The count histogram of a recording's last stretch, where it forecast the stretch after it better.

    For each fraction f (a stretch of ``f x duration``, at least ``min_window_s``): the last stretch
    H is held out; the stretch just before it (the recent level) and everything before H (the
    level a whole-recording P learns) are each scored by the EMD of their count histogram to H's.
    The fraction whose recent stretch scores lowest, if it has at most :data:`RECENCY_MARGIN` of
    everything-before's score and gains :data:`RECENCY_MIN_GAIN` of H's mean count (at least that many
    agents) on it, wins: the result is the histogram of the recording's last stretch of
    that length (the stretch before the test).

    Args:
        tracks: One recording's tracks (:class:`~crowdes.scenario.CrowdScenario`).
        k: Number of count bins (P's length; counts above ``k - 1`` go into the last).
        fractions: Candidate stretches, each in (0, 0.5].
        min_window_s: Shortest stretch scored (s).

    Returns:
        ``(probs or None, record)``: the (k,) histogram (None = keep P) and
        ``{"scores": {fraction: [recent, whole]}, "fraction": f or None}``.

    Example:
        >>> from crowdes.scenario import CrowdScenario
        >>> rng = np.random.default_rng(0)
        >>> level = np.repeat([8, 8, 8, 8, 8, 8, 3, 3], 400)  # the crowd empties at the end
        >>> rows = [(a, t) for t, n in enumerate(level) for a in range(n)]
        >>> tr = CrowdScenario.from_arrays([a for a, _ in rows], [t for _, t in rows], [0.0] * len(rows),
        ...                                [0.0] * len(rows), fps=1.0)
        >>> p, rec = fit_recent_population(tr, k=16)
        >>> rec["fraction"], int(np.argmax(p))
        (0.125, 3)
    """
    if not (isinstance(k, (int, np.integer)) and k >= 2):
        raise ValidationError(f"fit_recent_population: k must be an integer >= 2, got {k!r}")
    fr = [float(f) for f in fractions]
    if not fr or not all(0.0 < f <= 0.5 for f in fr):
        raise ValidationError(f"fit_recent_population: fractions must lie in (0, 0.5], got {fr}")
    counts = count_series(tracks)
    span = counts.size  # seconds
    scores: dict[str, list[float]] = {}
    best: tuple[float, float] | None = None
    for f in fr:
        w = int(span * f)
        if w < min_window_s or 2 * w >= span:
            continue
        capped = np.minimum(counts, int(k) - 1)  # P's last bin holds every larger count
        held = capped[span - w:]
        recent = emd_1d(capped[span - 2 * w: span - w], held)
        whole = emd_1d(capped[: span - w], held)
        scores[f"{f:g}"] = [round(recent, 4), round(whole, 4)]
        gain_needed = RECENCY_MIN_GAIN * max(float(counts[span - w:].mean()), 1.0)
        if recent <= RECENCY_MARGIN * whole and whole - recent >= gain_needed and (best is None or recent < best[1]):
            best = (f, recent)
    if best is None:
        return None, {"scores": scores, "fraction": None}
    w = int(span * best[0])
    return _histogram(counts[span - w:], int(k)), {"scores": scores, "fraction": best[0]}
