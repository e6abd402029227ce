"""The rollout's per-frame kernels (numba): advance, separation, arrival and lifetime rules.

The per-frame bookkeeping of every agent, compiled: a frame costs a few kernel
calls instead of ~100 small numpy calls. Same arithmetic as the vectorised rules
(no fastmath), so the output is the same bit for bit, except where one agent gets
3+ separation pushes in one iteration (another summation order).
"""

from __future__ import annotations

from typing import Any

import numba as nb
import numpy as np

__all__ = ["ACTIVE", "DONE", "PENDING", "advance_kernel", "rules_kernel", "separate_kernel", "walk_on"]

PENDING, ACTIVE, DONE = 0, 1, 2
"""Slot status codes: waiting to enter, walking, gone."""
_PENDING, _ACTIVE, _DONE = PENDING, ACTIVE, DONE


@nb.njit(cache=True)
def advance_kernel(
    f: int, nxt: int, status: Any, external: Any, finishing: Any, entry: Any, plan: Any, plan_out: Any,
    plan_pos: Any, hist: Any, hist_mask: Any,
) -> tuple[Any, int]:
    """Frame ``f``: walking agents take their segment's next point, pending agents due enter.

    Returns the (m,) slots of the crowd agents present at ``f`` (ascending) and the
    number of pending agents without a segment that enter before frame ``nxt``.
    """
    n, th, tf = hist.shape[0], hist.shape[1], plan.shape[1]
    act = np.empty(n, np.int64)
    m = 0
    ahead = 0
    for i in range(n):
        if external[i]:
            continue
        if status[i] == _ACTIVE:
            if finishing[i] and plan_pos[i] >= tf:  # reached the goal on the final straight walk
                status[i] = _DONE
                continue
            k = plan_pos[i]
            for t in range(th - 1):
                hist[i, t, 0] = hist[i, t + 1, 0]
                hist[i, t, 1] = hist[i, t + 1, 1]
                hist_mask[i, t] = hist_mask[i, t + 1]
            hist[i, th - 1, 0] = plan[i, k, 0]
            hist[i, th - 1, 1] = plan[i, k, 1]
            hist_mask[i, th - 1] = True
            plan_pos[i] = k + 1
            if plan_out[i, k]:  # left the image (not emitted)
                status[i] = _DONE
                continue
        elif status[i] == _PENDING and entry[i] <= f:
            status[i] = _ACTIVE  # its history (and maybe a first segment) is already there
        else:
            if status[i] == _PENDING and entry[i] < nxt and plan_pos[i] >= tf:
                ahead += 1
            continue
        act[m] = i
        m += 1
    return act[:m], ahead


@nb.njit(cache=True)
def separate_kernel(p0: Any, fixed: Any, sep: float) -> Any:
    """(n, 2) positions pushed apart to ``sep`` (3 Jacobi iterations) and away from ``fixed`` (M, 2).

    Close pairs come from a sweep along x (O(n log n) for spread-out crowds).
    """
    p = p0.copy()
    n, nf = p.shape[0], fixed.shape[0]
    if sep <= 0 or (n < 2 and nf == 0):
        return p
    push = np.zeros_like(p)
    for _ in range(3):
        push[:] = 0.0
        hit = False
        order = np.argsort(p[:, 0])
        for a in range(n):
            ia = order[a]
            for b in range(a + 1, n):
                ib = order[b]
                if p[ib, 0] - p[ia, 0] > sep:
                    break
                i, j = min(ia, ib), max(ia, ib)  # pairs oriented by slot (the coincident case)
                dx, dy = p[i, 0] - p[j, 0], p[i, 1] - p[j, 1]
                dist = np.sqrt(dx * dx + dy * dy)
                if dist > sep:
                    continue
                hit = True
                if dist < 1e-9:  # coincident: split along a fixed, order-dependent axis
                    ux, uy = 1.0, 0.0
                else:
                    ux, uy = dx / max(dist, 1e-9), dy / max(dist, 1e-9)
                h = 0.5 * (sep - dist)
                push[i, 0] += h * ux
                push[i, 1] += h * uy
                push[j, 0] += -(h * ux)
                push[j, 1] += -(h * uy)
        for i in range(n):
            for k in range(nf):
                dx, dy = p[i, 0] - fixed[k, 0], p[i, 1] - fixed[k, 1]
                dist = np.sqrt(dx * dx + dy * dy)
                if dist < sep:
                    hit = True
                    if dist < 1e-9:
                        ux, uy = 1.0, 0.0
                    else:
                        ux, uy = dx / max(dist, 1e-9), dy / max(dist, 1e-9)
                    push[i, 0] += (sep - dist) * ux
                    push[i, 1] += (sep - dist) * uy
        if not hit:
            break
        p = p + push
    return p


@nb.njit(cache=True)
def rules_kernel(
    f: int, act: Any, p: Any, hist: Any, hist_mask: Any, plan: Any, plan_out: Any,
    plan_pos: Any, status: Any, finishing: Any, armed: Any, goal: Any, agent_ints: Any, pace: Any,
    consts: Any, finish_at_goal: bool, out_i: Any, out_f: Any, r0: int,
) -> tuple[int, int]:
    """Frame ``f`` after the separation / projection ``p`` (m, 2) of agents ``act``.

    Moves their positions (and the rest of their segments) to ``p``, writes their rows
    (id, type, frame into ``out_i[r0:]``, x, y into ``out_f[r0:]``) and applies the
    arrival and lifetime rules. ``agent_ints`` (N, 5): id, type, entry, expected,
    max_life; ``consts``: fps, goal_radius, pass_radius. Returns the new row count and the
    number of these agents that need a new segment.
    """
    th, tf = hist.shape[1], plan.shape[1]
    fps, goal_radius, pass_radius = consts[0], consts[1], consts[2]
    need = 0
    for a in range(act.shape[0]):
        i = act[a]
        dx, dy = p[a, 0] - hist[i, th - 1, 0], p[a, 1] - hist[i, th - 1, 1]
        if abs(dx) + abs(dy) > 0:  # the displacement is carried to the rest of the segment
            hist[i, th - 1, 0], hist[i, th - 1, 1] = p[a, 0], p[a, 1]
            for t in range(tf):
                plan[i, t, 0] += dx
                plan[i, t, 1] += dy
        px, py = hist[i, th - 1, 0], hist[i, th - 1, 1]
        r = r0 + a
        out_i[r, 0], out_i[r, 1], out_i[r, 2] = agent_ints[i, 0], agent_ints[i, 1], f
        out_f[r, 0], out_f[r, 1] = px, py
        # arrival, lifetime
        gx, gy = goal[i, 0], goal[i, 1]
        dgoal = np.sqrt((gx - px) * (gx - px) + (gy - py) * (gy - py))
        age = f - agent_ints[i, 2]
        expected = agent_ints[i, 3]
        has_prev = th >= 2 and hist_mask[i, th - 2]
        dseg, dprev = dgoal, np.inf
        if has_prev:
            qx, qy = hist[i, th - 2, 0], hist[i, th - 2, 1]
            # closest approach on the last step (a fast agent may step over the goal disc)
            sx, sy = px - qx, py - qy
            tt = min(max(((gx - qx) * sx + (gy - qy) * sy) / max(sx * sx + sy * sy, 1e-12), 0.0), 1.0)
            ex, ey = qx + tt * sx - gx, qy + tt * sy - gy
            dseg = np.sqrt(ex * ex + ey * ey)
            dprev = np.sqrt((gx - qx) * (gx - qx) + (gy - qy) * (gy - qy))
        # armed once it has been away from the goal, or has walked its expected travel time
        arm = armed[i] or age >= expected
        arrived = arm and (
            dseg < goal_radius or (dprev < pass_radius and dgoal > dprev + 0.01 and 2 * age >= expected)  # passed by
        )
        armed[i] = arm or dgoal > goal_radius
        arrived = arrived and not finishing[i]
        too_old = age >= agent_ints[i, 4]
        if (finish_at_goal and arrived and not too_old and dgoal < goal_radius and dgoal <= dprev
                and dgoal > 1e-6):
            # inside the goal disc and not moving away: walk the rest straight to the goal at the
            # agent's pace (a track ends at its goal; removing it 0.5 m early shortens it)
            step = max(pace[i] / fps, 1e-3)
            k = min(max(np.int64(np.ceil(dgoal / step)), 1), tf)
            for t in range(tf):
                frac = min((t + 1.0) / k, 1.0)  # type: ignore[operator]
                plan[i, t, 0] = px + frac * (gx - px)
                plan[i, t, 1] = py + frac * (gy - py)
                plan_out[i, t] = t + 1 > k  # type: ignore[operator]  # nothing is emitted after the goal
            plan_pos[i] = 0
            finishing[i] = True
        elif arrived or too_old:
            status[i] = _DONE
        elif plan_pos[i] >= tf and not finishing[i]:
            need += 1
    return r0 + act.shape[0], need


def walk_on(hist: np.ndarray[Any, Any], mask: np.ndarray[Any, Any], steps: Any) -> np.ndarray[Any, Any]:
    """(n, S, 2) positions ``steps`` (S,) or (n, S) frames after the last of ``hist`` (n, T_h, 2) at its last velocity."""
    last = hist[:, -1]
    v = np.where(mask[:, -2:-1], last - hist[:, -2], 0.0) if hist.shape[1] >= 2 else np.zeros_like(last)
    k = np.broadcast_to(np.asarray(steps, np.float64), (hist.shape[0], np.shape(steps)[-1]))
    out: np.ndarray[Any, Any] = last[:, None, :] + k[..., None] * v[:, None, :]
    return out
