"""Groups: split a window's count into groups and place the members beside the group's first agent."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from crowdes._types import FloatArray, IntArray
from crowdes.emitter._features import uv_to_world, world_to_uv
from crowdes.emitter._layout import Layout
from crowdes.navmesh import NavMesh
from crowdes.scene import Scene

__all__ = ["expand_groups", "group_ids", "group_sizes", "snap_beside"]


def group_sizes(n: int, probs: Sequence[float], generator: torch.Generator | None) -> IntArray:
    """Split ``n`` agents into groups with sizes 1, 2, ... drawn from ``probs`` (the last group cut to fit).

    Args:
        n: Agents to split.
        probs: Validated law of the group sizes 1, 2, ... (sums to 1).
        generator: Source of the size draws.

    Returns:
        (G,) int64 sizes summing to ``n``. Without groups (``probs`` only
        puts mass on 1): ``n`` ones, with no random draw.
    """
    if len(probs) == 1 or max(probs[1:]) == 0.0:
        return np.ones(n, dtype=np.int64)
    draw = torch.multinomial(torch.tensor(probs, dtype=torch.float64), n, replacement=True,
                             generator=generator).numpy() + 1
    ends = np.cumsum(draw)
    k = int(np.searchsorted(ends, n))  # groups 0..k cover n agents
    sizes = draw[: k + 1].copy()
    sizes[-1] -= int(ends[k]) - n
    out: IntArray = sizes.astype(np.int64)
    return out


def group_ids(sizes: IntArray) -> IntArray:
    """(sum(sizes),) window-local group index of each agent; -1 for an agent walking alone."""
    gid = np.repeat(np.arange(sizes.size), sizes)
    out: IntArray = np.where(sizes[gid] > 1, gid, -1)
    return out


def expand_groups(
    scene: Scene, layout: Layout, lead: FloatArray, sizes: IntArray, w: int,
    generator: torch.Generator | None, *, fps: float, spacing_m: float, time_s: float,
) -> FloatArray:
    """Raw agent vectors of the groups' first members -> those of all members.

    The others walk beside the first (same type and pace; start and end shifted
    sideways by multiples of ``spacing_m``, alternating sides, on the other side
    where that is not walkable ground of the same island, else on the first
    member's point; a half-normal appearance delay of scale ``time_s``).

    Args:
        scene: The scene (pixel <-> world).
        layout: Its layout (navmesh).
        lead: (G, 7) raw vectors (:data:`~crowdes.emitter.AGENT_FIELDS`) of the first members.
        sizes: (G,) group sizes.
        w: Frames in the window.
        generator: Source of the appearance delays.
        fps: Frame rate of the window (frames per second).
        spacing_m: Side-by-side distance (m).
        time_s: Scale of the appearance delay (s).

    Returns:
        (sum(sizes), 7) raw vectors, each group's first member first.
    """
    nav = layout.navmesh
    rep = np.repeat(np.arange(sizes.size), sizes)
    rank = np.concatenate([np.arange(k) for k in sizes.tolist()])
    out = lead[rep].copy()
    follow = np.flatnonzero(rank > 0)
    delay = torch.randn(follow.size, generator=generator, dtype=torch.float64).abs().numpy()
    out[follow, 1] = np.minimum(out[follow, 1] + delay * time_s * fps / w, 1.0 - 0.5 / w)
    g = sizes.size
    world = nav.nearest_walkable(uv_to_world(
        scene, np.nan_to_num(np.concatenate([lead[:, 3:5], lead[:, 5:7]]), nan=0.5)))
    ws, we = world[:g], world[g:]
    d = we - ws
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    side = np.where(norm > 1e-6, np.column_stack([-d[:, 1], d[:, 0]]) / np.maximum(norm, 1e-6), [[0.0, 1.0]])
    r = rank[follow]
    shift = (np.where(r % 2 == 1, 1.0, -1.0) * ((r + 1) // 2) * spacing_m)[:, None] * side[rep[follow]]
    home = nav.component(ws)[rep[follow]]
    for col, base in ((3, ws), (5, we)):
        p0 = base[rep[follow]]
        best = p0.copy()
        todo = np.ones(follow.size, dtype=bool)
        for sign in (1.0, -1.0):  # this side, else the other
            snap, ok = snap_beside(nav, p0 + sign * shift, home, 0.25 * spacing_m)
            ok &= todo
            best[ok] = snap[ok]
            todo &= ~ok
        out[follow, col:col + 2] = world_to_uv(scene, best)
    return out


def snap_beside(nav: NavMesh, points: FloatArray, home: Any, tol: float) -> tuple[FloatArray, Any]:
    """Snap (N, 2) world points (m) onto the walkable area and say which are usable beside someone.

    Args:
        nav: The scene's navmesh.
        points: (N, 2) candidate points (world metres).
        home: (N,) walkable island each point must lie on (``nav.component`` ids).
        tol: Largest snap distance (m): a point moved further was across a wall or off the map.

    Returns:
        ``(snapped, ok)``: (N, 2) snapped points and the (N,) mask of those moved by less
        than ``tol`` onto island ``home``.
    """
    snap = np.asarray(nav.nearest_walkable(points), dtype=np.float64)
    ok = (np.linalg.norm(snap - points, axis=1) < tol) & (nav.component(snap) == home)
    return snap, ok
