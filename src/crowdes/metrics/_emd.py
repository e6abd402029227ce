"""Exact 1-D earth mover's distance (Wasserstein-1) between empirical samples."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from crowdes._types import FloatArray
from crowdes.errors import MetricError

__all__ = ["emd_1d"]


def emd_1d(a: npt.ArrayLike, b: npt.ArrayLike) -> float:
    """Wasserstein-1 distance between two 1-D samples with uniform weights.

    Exact (integral of the absolute CDF difference over the merged sorted
    support), O((n + m) log(n + m)). This is the value POT's network simplex
    converges to with unit ground cost ``|a_i - b_j|``.

    Args:
        a: (n,) sample values (any unit).
        b: (m,) sample values (same unit).

    Returns:
        The distance, in the unit of the samples.

    >>> emd_1d([0.0, 1.0], [1.0, 2.0])
    1.0
    >>> emd_1d([0.0], [0.0, 3.0])
    1.5
    """
    x: FloatArray = np.asarray(a, dtype=np.float64).ravel()
    y: FloatArray = np.asarray(b, dtype=np.float64).ravel()
    if x.size == 0 or y.size == 0:
        raise MetricError(f"EMD of an empty sample (sizes {x.size} and {y.size})")
    xs = np.sort(x)
    ys = np.sort(y)
    allv = np.sort(np.concatenate([xs, ys]))
    deltas = np.diff(allv)
    cdf_x = np.searchsorted(xs, allv[:-1], side="right") / xs.size
    cdf_y = np.searchsorted(ys, allv[:-1], side="right") / ys.size
    return float(np.sum(np.abs(cdf_x - cdf_y) * deltas))
