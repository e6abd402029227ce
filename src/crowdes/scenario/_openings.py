"""Where tracks begin and end relative to a scene's openings (:meth:`crowdes.scene.Scene.openings`)."""

from __future__ import annotations

import numpy as np

from crowdes._model import Record
from crowdes.scenario._scenario import CrowdScenario
from crowdes.scene import OPENING_RADIUS_M, Scene

__all__ = ["OpeningShares", "inner_endpoints", "opening_shares"]


class OpeningShares(Record):
    """Shares of a crowd's appearances and disappearances near an opening.

    Attributes:
        start: Share of the agents that appear inside the recording (not at its
            first frame) whose first position is within ``radius_m`` of an opening.
        end: The same for the agents that vanish before the last frame (last position).
        n_start / n_end: How many agents each share is over.
        far_start / far_end: How many appear / vanish farther than ``radius_m``.
        radius_m: The distance used (m).
    """

    start: float
    end: float
    n_start: int
    n_end: int
    far_start: int
    far_end: int
    radius_m: float


def inner_endpoints(tracks: CrowdScenario) -> tuple[np.ndarray, np.ndarray]:
    """``(starts, ends)``: (N, 2) first positions of the agents that appear inside the recording (not at its
    first frame) and (M, 2) last positions of those that vanish before its last frame, in ``tracks``'
    coordinates; the recording cuts the others.

    >>> tr = CrowdScenario.from_arrays([0, 0, 1, 1], [0, 1, 1, 2], [0.0, 1.0, 5.0, 6.0], [0.0] * 4, fps=1.0)
    >>> s, e = inner_endpoints(tr)
    >>> s.tolist(), e.tolist()
    ([[5.0, 0.0]], [[1.0, 0.0]])
    """
    f = tracks.frame
    if f.size == 0:
        return np.zeros((0, 2)), np.zeros((0, 2))
    first, last = tracks.agent_bounds
    xy = np.column_stack([tracks.x, tracks.y])
    return xy[first[f[first] > f.min()]], xy[last[f[last - 1] < f.max()] - 1]


def opening_shares(tracks: CrowdScenario, scene: Scene, *, radius_m: float = OPENING_RADIUS_M) -> OpeningShares:
    """How many of ``tracks``' agents appear and vanish within ``radius_m`` of one of ``scene``'s openings.

    Agents present at the first frame are left out of the start share, those
    present at the last frame out of the end share (the recording cut them).
    A share over no agent is NaN.

    Args:
        tracks: World-metre tracks in ``scene``.
        scene: The scene (a walkable mask).
        radius_m: Distance (m) within which a point is at an opening.
    """
    if tracks.coords != "world":
        tracks = tracks.to_world(scene)
    op = scene.openings()
    if tracks.frame.size == 0:
        return OpeningShares(start=float("nan"), end=float("nan"), n_start=0, n_end=0, far_start=0, far_end=0,
                             radius_m=float(radius_m))
    starts, ends = inner_endpoints(tracks)
    ds = op.distance(starts)
    de = op.distance(ends)
    near_s, near_e = int((ds <= radius_m).sum()), int((de <= radius_m).sum())
    return OpeningShares(
        start=near_s / ds.size if ds.size else float("nan"), end=near_e / de.size if de.size else float("nan"),
        n_start=int(ds.size), n_end=int(de.size), far_start=int(ds.size - near_s), far_end=int(de.size - near_e),
        radius_m=float(radius_m),
    )
