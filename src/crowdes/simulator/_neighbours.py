"""Where every agent of a rollout will be over the next frames, as known now (planning ahead)."""

from __future__ import annotations

from typing import Any

import numpy as np

from crowdes.simulator._kernels import ACTIVE, PENDING, walk_on
from crowdes.simulator._state import SimulationState

__all__ = ["tracks_ahead"]

_ACTIVE, _PENDING = ACTIVE, PENDING


def tracks_ahead(st: SimulationState, n: int) -> tuple[np.ndarray[Any, Any], ...]:
    """Every agent's track over frames ``f - T_h + 1 .. f + n`` as known at frame ``f`` (now).

    Walking agents follow their plans (without the separation pushes still to
    come), external agents their lines, and pending agents walk on along their
    entry history (at their pace towards their control point) from their
    entry frame.

    Returns:
        ``(slots (M,), xy (M, T_h + n, 2), mask (M, T_h + n), alive (M, n + 1))``
        with ``alive[:, j]``: the agent is present at frame ``f + j``.
    """
    f, th, tf = st.frame, st.history, st.future
    walk = (st._status == _ACTIVE) & ~st._external
    ext = (st._status == _ACTIVE) & st._external
    pend = (st._status == _PENDING) & (st._entry <= f + n)
    slots = np.flatnonzero(walk | ext | pend)
    m = slots.size
    j = np.arange(1, n + 1)
    xy = np.concatenate([st._hist[slots], np.zeros((m, n, 2))], axis=1)
    mask = np.concatenate([st._hist_mask[slots], np.ones((m, n), bool)], axis=1)
    alive = np.ones((m, n + 1), bool)
    w = np.flatnonzero(walk[slots])
    if w.size:
        s = slots[w]
        k = st._plan_pos[s, None] + j[None, :] - 1  # plan index used at frame f + j
        kc = np.minimum(k, tf - 1)
        xy[w, th:] = np.take_along_axis(st._plan[s], kc[..., None], axis=1)
        out = np.take_along_axis(st._plan_out[s], kc, axis=1) | (k >= tf)  # left, or its (final) segment is over
        alive[w, 1:] = ~np.logical_or.accumulate(out, axis=1)
        # agents replanned in this very batch have no plan yet: they walk on at their last velocity
        re = np.flatnonzero((st._plan_pos[s] >= tf) & ~st._finishing[s])
        if re.size:
            xy[w[re], th:] = walk_on(st._hist[s[re]], st._hist_mask[s[re]], j)
            alive[w[re]] = True
    x = np.flatnonzero(ext[slots])
    if x.size:
        s = slots[x]
        t = (f + j[None, :] - st._entry[s, None]) / st.fps
        xy[x, th:] = st._start[s, None, :] + st._ext_vel[s, None, :] * t[..., None]
    p = np.flatnonzero(pend[slots])
    if p.size:
        s = slots[p]
        e = st._entry[s]
        hist, hmask = st._hist[s], st._hist_mask[s]
        i = np.arange(th + n)[None, :] - (e - f)[:, None]  # index into the entry history (T_h - 1: entry)
        ic = np.clip(i, 0, th - 1)
        line = walk_on(hist, hmask, np.maximum(i - (th - 1), 0))
        before = i < th
        xy[p] = np.where(before[..., None], np.take_along_axis(hist, ic[..., None], axis=1), line)
        mask[p] = np.where(before, np.take_along_axis(hmask, ic, axis=1) & (i >= 0), True)
        alive[p] = np.arange(n + 1)[None, :] >= (e - f)[:, None]
    return slots, xy, mask, alive
