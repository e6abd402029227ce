"""Scene-level metrics: quadrat density, frequency, coverage, and population.

All four sample the tracks once per second: at frames ``range(0, length,
step)`` with ``step = round(fps)``. Seconds without agents count as 0 for
Dens./Freq./Cov.; Pop. skips them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from crowdes._types import FloatArray, IntArray
from crowdes.errors import MetricError
from crowdes.metrics._emd import emd_1d

__all__ = ["OutsideRule", "QuadratSeries", "quadrat_series"]

OutsideRule = Literal["published", "clip"]


@dataclass(frozen=True)
class QuadratSeries:
    """Per-second crowd statistics of one scenario.

    Attributes:
        counts: (T,) agents present at each sampled frame.
        density: (T,) mean agents per quadrat (``counts / Q**2``).
        frequency: (T,) mean number of distinct agent types per quadrat.
        coverage: (T,) fraction of occupied quadrats.
    """

    counts: IntArray
    density: FloatArray
    frequency: FloatArray
    coverage: FloatArray


def quadrat_series(
    frame: IntArray,
    x: FloatArray,
    y: FloatArray,
    agent_type: IntArray,
    *,
    length: int,
    step: int,
    bounds: tuple[float, float, float, float],
    grid: int = 10,
    outside: OutsideRule = "published",
) -> QuadratSeries:
    """Quadrat statistics at frames ``0, step, 2 step, ... < length``.

    Args:
        frame: (R,) frame index of each row.
        x: (R,) x coordinate (pixel column, or world x with an extent).
        y: (R,) y coordinate (pixel row, or world y).
        agent_type: (R,) agent type of each row.
        length: Number of frames compared (frames ``0 .. length-1``).
        step: Sampling step in frames (the frame rate: one sample per second).
        bounds: ``(xmin, xmax, ymin, ymax)`` of the quadrat grid (the image is
            ``(0, width, 0, height)``).
        grid: Q, quadrats per side.
        outside: Kept for compatibility; ``"published"`` (the default) and
            ``"clip"`` are the same rule, the published evaluation's: both
            quadrat indices are ``floor_divide(coordinate, cell size)`` clipped
            to ``0..Q-1``, so a point outside the grid counts in its nearest
            border quadrat and no point is dropped.

    Returns:
        The four per-second series.

    >>> s = quadrat_series(np.array([0, 0, 5]), np.array([1.0, 9.0, 1.0]),
    ...                    np.array([1.0, 9.0, 1.0]), np.array([0, 1, 0]), length=10, step=5,
    ...                    bounds=(0.0, 10.0, 0.0, 10.0), grid=2)
    >>> s.counts.tolist(), s.coverage.tolist(), s.frequency.tolist()
    ([2, 1], [0.5, 0.25], [0.5, 0.25])
    """
    if step < 1:
        raise MetricError(f"sampling step must be >= 1 frame, got {step}")
    if grid < 1:
        raise MetricError(f"grid must be >= 1 quadrat per side, got {grid}")
    n_t = (length + step - 1) // step if length > 0 else 0
    keep = (frame >= 0) & (frame < length) & (frame % step == 0)
    t = (frame[keep] // step).astype(np.int64)
    xs, ys, ty = x[keep], y[keep], agent_type[keep].astype(np.int64)
    if outside not in ("published", "clip"):
        raise MetricError(f"outside must be 'published' or 'clip', got {outside!r}")
    xmin, xmax, ymin, ymax = bounds
    # Floor *division* by the cell size, as the published code does: it is not
    # floor(x / cell) when x is an exact multiple of a cell size that has no exact
    # binary form (288 // 57.6 == 4.0 but floor(288 / 57.6) == 5.0).
    qx = np.clip(np.floor_divide(xs - xmin, (xmax - xmin) / grid), 0, grid - 1).astype(np.int64)
    qy = np.clip(np.floor_divide(ys - ymin, (ymax - ymin) / grid), 0, grid - 1).astype(np.int64)
    counts = np.bincount(t, minlength=n_t).astype(np.int64)
    cell = qy * grid + qx
    n_cells = grid * grid
    occupied = np.unique(t * n_cells + cell)
    cov = np.bincount(occupied // n_cells, minlength=n_t)
    n_types = int(ty.max()) + 1 if ty.size else 1
    typed = np.unique((t * n_cells + cell) * n_types + ty)
    freq = np.bincount(typed // (n_cells * n_types), minlength=n_t)
    q2 = float(n_cells)
    return QuadratSeries(
        counts=counts,
        density=counts / q2,
        frequency=freq / q2,
        coverage=cov / q2,
    )


def population_emd(gen_counts: IntArray, ref_counts: IntArray) -> float:
    """EMD of per-second agent counts, empty seconds skipped, both divided by
    the reference mean (the published Pop.)."""
    g = gen_counts[gen_counts > 0].astype(np.float64)
    r = ref_counts[ref_counts > 0].astype(np.float64)
    if r.size == 0:
        raise MetricError("population: the reference has no agent at any sampled second")
    if g.size == 0:
        raise MetricError("population: the generated scenario has no agent at any sampled second")
    mu = float(r.mean())
    return emd_1d(g / mu, r / mu)
