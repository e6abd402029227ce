"""Collision rate: agent-frames with another agent closer than a threshold."""

from __future__ import annotations

import numba as nb
import numpy as np

from crowdes._types import BoolArray, FloatArray, IntArray

__all__ = ["colliding_rows"]


@nb.njit(cache=True)
def _sweep(frame: IntArray, x: FloatArray, y: FloatArray, order: IntArray, thr: float) -> BoolArray:  # pragma: no cover - jitted
    n = order.size
    hit = np.zeros(n, dtype=np.bool_)
    thr2 = thr * thr
    for a in range(n):
        ia = order[a]
        for b in range(a + 1, n):
            ib = order[b]
            if frame[ib] != frame[ia] or x[ib] - x[ia] >= thr:
                break
            dx = x[ib] - x[ia]
            dy = y[ib] - y[ia]
            if dx * dx + dy * dy < thr2:
                hit[ia] = True
                hit[ib] = True
    return hit


def colliding_rows(
    frame: IntArray, x: FloatArray, y: FloatArray, *, threshold: float = 0.2
) -> BoolArray:
    """Which rows have another row of the same frame closer than ``threshold``.

    Rows of one frame are swept in x order, so the cost is O(R log R) rather
    than quadratic in the agents per frame.

    Args:
        frame: (R,) frame of each row (distinct agents per frame assumed).
        x: (R,) world x, metres.
        y: (R,) world y, metres.
        threshold: collision distance, metres (strict ``<``).

    Returns:
        (R,) bool.

    >>> colliding_rows(np.array([0, 0, 1]), np.array([0.0, 0.1, 0.0]), np.array([0.0, 0.0, 0.0])).tolist()
    [True, True, False]
    """
    order = np.lexsort((x, frame)).astype(np.int64)
    return _sweep(
        np.ascontiguousarray(frame, dtype=np.int64),
        np.ascontiguousarray(x, dtype=np.float64),
        np.ascontiguousarray(y, dtype=np.float64),
        order,
        float(threshold),
    )
