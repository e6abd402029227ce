"""Keep output tracks apart: no two agents closer than a minimum distance at any frame.

The simulator separates agents at its own 5-fps frames, but two agents that
pass each other between two such frames can come closer than a body width in
the linearly resampled output (e.g. 15 or 25 fps). :func:`separate_tracks`
removes those overlaps at the output rate: every close pair of rows (same
frame) is pushed apart symmetrically by the missing distance, and each
agent's push is spread over its neighbouring frames with a triangular kernel
(capped by the largest push nearby) so that the track bends smoothly instead
of jumping; a few rounds resolve the pushes that create new overlaps.

Smooth rounds alone do not converge in dense crowds (a push spread over a
neighbour's frames, or undone by the projection back onto the walkable area,
makes new pairs). What they leave goes to an exact pass (:func:`_exact_pass`)
on the frames that still have a close pair: per-frame position projections
without spreading (each pair pushed apart to the distance, a row that the
walls held back gives its share to its partner), re-projected onto the
walkable area after every sweep, until no pair is closer than
``min_distance`` or :data:`EXACT_SWEEPS` sweeps. Only a crowd that cannot fit
(more agents at a frame than the walkable area around them holds) leaves
pairs; the caller is told how many rows.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from crowdes._types import FloatArray, IntArray

__all__ = ["separate_tracks"]

EXACT_SWEEPS = 400
"""Most sweeps of the exact final pass."""
_FRAME_GAP = 1.0e4  # metres between frames in the (x, y, frame) search space: no cross-frame pairs


def _close_pairs(frame: IntArray, x: FloatArray, y: FloatArray, dist: float) -> IntArray:
    """(P, 2) row indices of same-frame pairs closer than ``dist`` (strictly)."""
    from scipy.spatial import cKDTree

    pts = np.column_stack([x, y, frame.astype(np.float64) * _FRAME_GAP])
    pairs: IntArray = cKDTree(pts).query_pairs(dist, output_type="ndarray")
    if pairs.size:
        d = np.hypot(x[pairs[:, 0]] - x[pairs[:, 1]], y[pairs[:, 0]] - y[pairs[:, 1]])
        pairs = pairs[d < dist]
    return pairs


def _directions(x: FloatArray, y: FloatArray, i: IntArray, j: IntArray) -> tuple[FloatArray, FloatArray]:
    """Distances (P,) of the row pairs ``(i, j)`` and unit vectors (P, 2) from ``j`` to ``i``
    (coincident rows: split along a fixed axis)."""
    d = np.column_stack([x[i] - x[j], y[i] - y[j]])
    dist = np.hypot(d[:, 0], d[:, 1])
    u = d / np.maximum(dist, 1e-12)[:, None]
    u[dist < 1e-12] = (1.0, 0.0)
    return dist, u


def _onto_walkable(navmesh: Any, x: FloatArray, y: FloatArray, moved: IntArray) -> IntArray:
    """Project the ``moved`` rows that left the walkable area back onto it, in place; returns those rows."""
    p = np.column_stack([x[moved], y[moved]])
    off = ~np.asarray(navmesh.contains(p), bool)
    if off.any():
        q = np.asarray(navmesh.nearest_walkable(p[off]), np.float64)
        x[moved[off]], y[moved[off]] = q[:, 0], q[:, 1]
    out: IntArray = moved[off]
    return out


def _spread(push: FloatArray, starts: IntArray, ends: IntArray, half: int) -> FloatArray:
    """Spread each agent's per-row push over +-``half`` frames of its own track."""
    from scipy.ndimage import maximum_filter1d

    out = np.zeros_like(push)
    k = 1.0 - np.abs(np.arange(-half, half + 1)) / (half + 1.0)  # triangular, peak 1
    mag = np.hypot(push[:, 0], push[:, 1])
    for s, e in zip(starts.tolist(), ends.tolist(), strict=True):
        if not mag[s:e].any():
            continue
        p = push[s:e]
        sm = np.column_stack([np.convolve(p[:, c], k)[half:half + e - s] for c in (0, 1)])
        # a long overlap must not add up: cap at the largest push within reach
        cap = maximum_filter1d(mag[s:e], size=2 * half + 1, mode="constant")
        n = np.hypot(sm[:, 0], sm[:, 1])
        scale = np.where(n > cap, cap / np.maximum(n, 1e-12), 1.0)
        out[s:e] = sm * scale[:, None]
    return out


def _wall_shares(x: FloatArray, y: FloatArray, i: IntArray, j: IntArray, w: FloatArray, navmesh: Any,
                 starts: IntArray, ends: IntArray, half: int) -> tuple[FloatArray, FloatArray]:
    """Each close pair's shares of its push (2 = the whole gap): an agent that its half would take
    off the walkable area is held, near that frame, and its partner moves the whole gap.

    Without this the row pushed into the wall is projected back while its neighbouring frames keep
    their spread push: the track zig-zags from frame to frame (a 3 cm zig-zag at 25 fps is ~40 m/s^2
    of acceleration). A hold covers the agent's frames within the spread's reach, so that the pushes of
    one close passage share one split instead of alternating.
    """
    n = x.size
    off = np.zeros(n, bool)
    for rows, sign in ((i, 1.0), (j, -1.0)):
        p = np.column_stack([x[rows] + sign * w[:, 0], y[rows] + sign * w[:, 1]])
        off[rows[~np.asarray(navmesh.contains(p), bool)]] = True
    if not off.any():
        one = np.ones(i.size)
        return one, one
    if half:
        from scipy.ndimage import maximum_filter1d

        hit = np.unique(np.searchsorted(starts, np.flatnonzero(off), side="right") - 1)
        for a in hit.tolist():
            s, e = int(starts[a]), int(ends[a])
            off[s:e] = maximum_filter1d(off[s:e].astype(np.uint8), size=2 * half + 1, mode="constant") > 0
    hi, hj = off[i], off[j]
    si = np.where(hi & ~hj, 0.0, np.where(hj & ~hi, 2.0, 1.0))
    return si, 2.0 - si


def separate_tracks(
    agent_id: IntArray,
    frame: IntArray,
    x: FloatArray,
    y: FloatArray,
    *,
    fps: float,
    min_distance: float = 0.2,
    spread_s: float = 0.4,
    rounds: int = 20,
    navmesh: Any = None,
) -> tuple[FloatArray, FloatArray, int]:
    """Push apart the rows of different agents that are closer than ``min_distance``.

    Args:
        agent_id: (R,) agent of each row; rows sorted by (agent, frame), each
            agent's frames consecutive.
        frame: (R,) frame index.
        x, y: (R,) world positions (m).
        fps: Frame rate of the rows (frames per second).
        min_distance: Smallest allowed centre distance between two agents (m).
        spread_s: Each push fades out linearly over this many seconds before
            and after the frame that needs it.
        rounds: Most push rounds (a round can create a new close pair).
        navmesh: Optional; rows pushed off the walkable area are projected back
            with ``nearest_walkable``.

    Returns:
        ``(x, y, n_close)``: new positions (copies) and the number of rows
        still closer than ``min_distance`` to another agent afterwards
        (0 unless the crowd is too dense to resolve in ``rounds``).

    >>> x, y, left = separate_tracks(np.array([0, 0, 1, 1]), np.array([0, 1, 0, 1]),
    ...                              np.array([0.0, 1.0, 0.05, 3.0]), np.zeros(4), fps=1.0)
    >>> round(float(x[2] - x[0]), 3) >= 0.2, left
    (True, 0)
    """
    x = np.array(x, dtype=np.float64)
    y = np.array(y, dtype=np.float64)
    if x.size < 2 or min_distance <= 0:
        return x, y, 0
    frame = np.asarray(frame, np.int64)
    aid = np.asarray(agent_id)
    cut = np.flatnonzero(aid[1:] != aid[:-1]) + 1
    starts = np.concatenate([[0], cut]).astype(np.int64)
    ends = np.concatenate([cut, [aid.size]]).astype(np.int64)
    half = max(round(spread_s * fps), 0)
    target = min_distance * (1.0 + 1e-3)  # land outside the strict threshold (with room for rounding)
    pairs = _close_pairs(frame, x, y, min_distance)
    for _ in range(rounds):
        if pairs.size == 0:
            break
        i, j = pairs[:, 0], pairs[:, 1]
        dist, u = _directions(x, y, i, j)
        w = (0.5 * (target - dist))[:, None] * u
        si = sj = np.ones(i.size)
        if navmesh is not None:
            si, sj = _wall_shares(x, y, i, j, w, navmesh, starts, ends, half)
        push = np.zeros((x.size, 2))
        np.add.at(push, i, w * si[:, None])
        np.add.at(push, j, -w * sj[:, None])
        if half:
            push = _spread(push, starts, ends, half)
        x += push[:, 0]
        y += push[:, 1]
        if navmesh is not None:
            _onto_walkable(navmesh, x, y, np.flatnonzero(np.abs(push).sum(axis=1) > 0))
        pairs = _close_pairs(frame, x, y, min_distance)
    if pairs.size:
        pairs = _exact_pass(frame, x, y, pairs, min_distance=min_distance, navmesh=navmesh)
    n_close = int(np.unique(pairs).size) if pairs.size else 0
    return x, y, n_close


def _exact_pass(frame: IntArray, x: FloatArray, y: FloatArray, pairs: IntArray, *, min_distance: float,
                navmesh: Any) -> IntArray:
    """Resolve the remaining close pairs frame by frame, in place; returns the pairs left.

    Works on the rows of the frames that have a close pair only. Each sweep
    pushes every close pair apart to ``min_distance`` (plus a relative 1e-3);
    a row's pushes are averaged and over-relaxed (x 1.5), and a row that the
    last projection held at a wall moves 0.1 of its share, its partner the
    rest. Rows off the walkable area are projected back (``nearest_walkable``).
    """
    rows = np.flatnonzero(np.isin(frame, np.unique(frame[pairs[:, 0]])))
    fx, fy, ff = x[rows], y[rows], frame[rows]
    target = min_distance * (1.0 + 1e-3)
    held = np.zeros(rows.size, bool)
    local = _close_pairs(ff, fx, fy, min_distance)
    for _ in range(EXACT_SWEEPS):
        if local.size == 0:
            break
        i, j = local[:, 0], local[:, 1]
        dist, u = _directions(fx, fy, i, j)
        wi = np.where(held[i], 0.1, 1.0)
        wj = np.where(held[j], 0.1, 1.0)
        gap = (target - dist)[:, None] * u
        push = np.zeros((rows.size, 2))
        np.add.at(push, i, gap * (wi / (wi + wj))[:, None])
        np.add.at(push, j, -gap * (wj / (wi + wj))[:, None])
        cnt = np.bincount(local.ravel(), minlength=rows.size).astype(np.float64)
        push *= (1.5 / np.maximum(cnt, 1.0))[:, None]
        fx += push[:, 0]
        fy += push[:, 1]
        held[:] = False
        if navmesh is not None:
            held[_onto_walkable(navmesh, fx, fy, np.flatnonzero(cnt > 0))] = True
        local = _close_pairs(ff, fx, fy, min_distance)
    x[rows], y[rows] = fx, fy
    return rows[local] if local.size else local
