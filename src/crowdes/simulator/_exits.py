"""Where agents leave the image: only through an opening (walkable border pixels), and where they are."""

from __future__ import annotations

from typing import Any

import numpy as np

from crowdes.scene import Scene
from crowdes.simulator._kernels import ACTIVE
from crowdes.simulator._state import SimulationState

__all__ = ["leaves_image", "recheck_exits"]


def leaves_image(scene: Scene, px: np.ndarray[Any, Any], *, through_openings: bool) -> np.ndarray[Any, Any]:
    """(N,) whether pixel points ``px`` (N, 2) ``(col, row)`` are off the image (``through_openings``: and
    beyond a walkable border pixel, i.e. leaving through an opening rather than through a wall)."""
    w, h = scene.width, scene.height
    out: np.ndarray[Any, Any] = (px[:, 0] < 0) | (px[:, 0] >= w) | (px[:, 1] < 0) | (px[:, 1] >= h)
    if through_openings and scene.walkable is not None and out.any():
        q = np.nan_to_num(px[out], nan=0.0, posinf=0.0, neginf=0.0)
        col = np.clip(np.rint(q[:, 0]), 0, w - 1).astype(np.int64)
        row = np.clip(np.rint(q[:, 1]), 0, h - 1).astype(np.int64)
        out[np.flatnonzero(out)] = scene.walkable[row, col]
    return out


def recheck_exits(st: SimulationState) -> None:
    """Clear the off-image flag of a segment's next point where that point, moved with the agent's
    separation / projection corrections since the segment was planned, is back inside the image:
    an agent leaves where it is, not where the raw prediction was (it once left 3 m early)."""
    tf = st.future
    pos = st._plan_pos
    i = np.flatnonzero((st._status == ACTIVE) & (pos < tf) & ~st._finishing)
    if i.size == 0:
        return
    k = pos[i]
    flagged = st._plan_out[i, k]
    if not flagged.any():
        return
    i, k = i[flagged], k[flagged]
    px = st.scene.world_to_pixels(st._plan[i, k])
    inside = ~leaves_image(st.scene, px, through_openings=False)
    st._plan_out[i[inside], k[inside]] = False
