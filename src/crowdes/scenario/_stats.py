"""Statistics and filters of crowd tracks, usable on anyone's :class:`CrowdScenario` (numpy, no torch).

* :func:`track_pace` -- an agent's walking speed (m/s) from its positions,
* :func:`agent_params_from_tracks` -- the ground-truth :class:`AgentParams` of every track,
* :func:`smooth_tracks` -- Gaussian smoothing of every track along time (ends kept).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from crowdes._types import FloatArray
from crowdes.errors import ValidationError
from crowdes.params import MAX_PACE, AgentParams
from crowdes.scenario._scenario import CrowdScenario

__all__ = ["agent_params_from_tracks", "smooth_tracks", "track_pace"]


def track_pace(xy: FloatArray, fps: float, *, min_speed: float = 0.1) -> float:
    """Mean speed (m/s) over the steps faster than ``min_speed`` (0.1 m/s).

    Falls back to the mean speed, then to ``min_speed`` for a standing agent.

    Args:
        xy: (L, 2) positions of one agent at consecutive frames (metres).
        fps: Frame rate of the positions (frames per second).
        min_speed: Steps at or below this speed (m/s) count as standing.

    Example:
        >>> track_pace(np.array([[0.0, 0.0], [0.0, 0.0], [0.2, 0.0], [0.4, 0.0]]), 5.0)
        1.0
    """
    if xy.shape[0] < 2:
        return min_speed
    v = np.linalg.norm(np.diff(xy, axis=0), axis=1) * fps
    fast = v > min_speed
    if fast.any():
        return float(v[fast].mean())
    return max(float(v.mean()), min_speed)


def agent_params_from_tracks(tracks: CrowdScenario) -> dict[int, AgentParams]:
    """Ground-truth :class:`AgentParams` of every track (world metres).

    type from the track, pace = :func:`track_pace` (capped at the type's
    :data:`crowdes.params.MAX_PACE`: noisy real tracks can be faster), start_time = first frame / fps,
    start = first position, end = last position.

    Args:
        tracks: World-metre tracks.

    Returns:
        agent id -> its :class:`AgentParams` (with ``agent_id`` set), in id order.

    Raises:
        ValidationError: the tracks are in pixel coordinates.
    """
    if tracks.coords != "world":
        raise ValidationError("agent_params_from_tracks needs world-metre tracks")
    out: dict[int, AgentParams] = {}
    for tr in tracks.agents():
        out[tr.agent_id] = AgentParams(
            agent_type=tr.agent_type, pace=min(track_pace(tr.xy, tracks.fps), MAX_PACE[tr.agent_type]),
            start_time=float(tr.frames[0]) / tracks.fps,
            start=(float(tr.xy[0, 0]), float(tr.xy[0, 1])), end=(float(tr.xy[-1, 0]), float(tr.xy[-1, 1])),
            agent_id=tr.agent_id,
        )
    return out


def _smooth_track(v: np.ndarray[Any, Any], sigma: float) -> np.ndarray[Any, Any]:
    """Gaussian smoothing of one track (or its (n, 2) points) along time, keeping its end points.

    The track is padded by point reflection (``2 v[0] - v[k]``), so a straight,
    uniform walk is left unchanged up to its first and last point (edge
    replication would pull both ends inwards and shorten every track).
    ``sigma`` is in frames.
    """
    from scipy.ndimage import gaussian_filter1d

    n = v.shape[0]
    m = min(n - 1, int(np.ceil(4.0 * sigma)))
    if m < 1:
        return v.copy()
    head = 2.0 * v[0] - v[m:0:-1]
    tail = 2.0 * v[-1] - v[-2 : -m - 2 : -1]
    out: np.ndarray[Any, Any] = gaussian_filter1d(np.concatenate([head, v, tail]), sigma, axis=0, mode="nearest")
    return out[m : m + n]


def smooth_tracks(tracks: CrowdScenario, sigma_s: float, *, navmesh: Any = None) -> CrowdScenario:
    """Gaussian smoothing of every track along time (each track keeps its end points).

    Tracks of more than two rows are smoothed with a Gaussian of ``sigma_s``
    seconds (``sigma_s x tracks.fps`` frames), padded by point reflection so that a
    straight, uniform walk is unchanged. It removes the jitter of segment joins
    and separation pushes of a rollout.

    Args:
        tracks: Tracks (frames consecutive per agent, as a rollout emits them).
        sigma_s: Standard deviation of the Gaussian in seconds (<= 0: no smoothing).
        navmesh: Optional; anything with ``contains(points) -> (n,) bool`` and
            ``nearest_walkable(points) -> (n, 2)`` (a :class:`crowdes.navmesh.NavMesh`):
            smoothed points off the walkable area are projected back onto it.

    Returns:
        A new scenario (same rows, fps, scene, coordinates and params); ``tracks``
        itself when there is nothing to smooth.

    Example:
        >>> s = CrowdScenario.from_arrays([0] * 5, range(5), [0.0, 1.0, 2.0, 3.0, 4.0], [0.0, 0.3, 0.0, 0.3, 0.0], fps=5)
        >>> smooth_tracks(s, 0.2).x.tolist()
        [0.0, 1.0, 2.0, 3.0, 4.0]
    """
    if not (sigma_s > 0 and tracks.n_rows):
        return tracks
    sig = sigma_s * tracks.fps
    pts = np.stack([tracks.x, tracks.y], axis=1)
    for a, b in zip(*tracks.agent_bounds, strict=True):
        if b - a > 2:
            pts[a:b] = _smooth_track(pts[a:b], sig)
    if navmesh is not None:
        off = ~np.asarray(navmesh.contains(pts), bool)
        if off.any():
            pts[off] = np.asarray(navmesh.nearest_walkable(pts[off]), np.float64)
    return CrowdScenario.from_arrays(
        tracks.agent_id, tracks.frame, pts[:, 0], pts[:, 1], agent_type=tracks.agent_type, fps=tracks.fps,
        scene=tracks.scene, coords=tracks.coords, params=dict(tracks.params),
    )
