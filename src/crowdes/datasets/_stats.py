"""Per-recording statistics (``crowdes data info``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from crowdes.datasets._common import Recording
from crowdes.params import AgentType
from crowdes.scenario import CrowdScenario, opening_shares

__all__ = ["INFO_KEYS", "agent_mean_speeds", "agent_trips", "recording_info"]

#: Keys of :func:`recording_info` (and of ``crowdes data info --json``).
INFO_KEYS = (
    "agents", "frames", "native_fps", "duration_s", "median_speed_mps", "max_simultaneous",
    "walkable_fraction", "agent_types", "median_trip_s", "median_trip_m", "opening_start_share",
    "opening_end_share",
)


def agent_trips(tracks: CrowdScenario) -> tuple[np.ndarray[Any, np.dtype[np.float64]], np.ndarray[Any, np.dtype[np.float64]]]:
    """``(duration, length)``: (N',) seconds and path length (units) of each agent seen on >= 2 frames.

    Example:
        >>> tr = CrowdScenario.from_arrays([0, 0, 0, 1], [0, 1, 2, 0], [0.0, 1.0, 1.0, 5.0], [0.0, 0.0, 1.0, 0.0],
        ...                                fps=2.0)
        >>> dur, length = agent_trips(tr)
        >>> dur.tolist(), length.tolist()
        ([1.0], [2.0])
    """
    starts, ends = tracks.agent_bounds
    if tracks.n_rows < 2:
        return np.zeros(0), np.zeros(0)
    step = np.hypot(np.diff(tracks.x), np.diff(tracks.y))
    same = np.diff(tracks.agent_id) == 0
    step = np.where(same, step, 0.0)
    csum = np.concatenate([[0.0], np.cumsum(step)])
    length = csum[ends - 1] - csum[starts]
    dur = (tracks.frame[ends - 1] - tracks.frame[starts]) / tracks.fps
    ok = dur > 0
    return dur[ok].astype(np.float64), length[ok].astype(np.float64)


def agent_mean_speeds(tracks: CrowdScenario) -> np.ndarray[Any, np.dtype[np.float64]]:
    """(N',) mean speed of each agent seen on >= 2 frames: path length / duration (units/s)."""
    dur, length = agent_trips(tracks)
    out: np.ndarray[Any, np.dtype[np.float64]] = length / dur
    return out


def recording_info(rec: Recording) -> dict[str, Any]:
    """The statistics of one recording (at its current fps).

    Returns:
        ``agents``, ``frames`` (``max(frame) + 1``), ``native_fps``, ``duration_s``,
        ``median_speed_mps`` (median over agents of their mean speed),
        ``max_simultaneous`` (most agents on one frame), ``walkable_fraction``
        (share of track positions on walkable pixels of the scene),
        ``agent_types`` (agents per type name), ``median_trip_s`` / ``median_trip_m`` (median over
        agents of the time from first to last frame, s, and of the path length, m: world tracks),
        ``opening_start_share`` / ``opening_end_share`` (the share of the agents appearing / vanishing
        inside the recording within 2 m of an opening of the scene,
        :func:`crowdes.scenario.opening_shares`; NaN without a map or such agents).
    """
    tr = rec.tracks
    dur, length = agent_trips(tr)
    speeds = length / dur
    starts, _ = tr.agent_bounds
    types = np.bincount(tr.agent_type[starts], minlength=len(AgentType))
    mapped = bool(tr.n_rows) and rec.scene.walkable is not None
    walk = rec.scene.is_walkable(tr.xy).mean() if mapped else float("nan")
    start = end = float("nan")
    if mapped:
        sh = opening_shares(tr, rec.scene)
        start, end = sh.start, sh.end
    return {
        "agents": tr.n_agents,
        "frames": tr.n_frames,
        "native_fps": rec.native_fps,
        "duration_s": round(tr.n_frames / tr.fps, 3),
        "median_speed_mps": round(float(np.median(speeds)), 4) if speeds.size else float("nan"),
        "max_simultaneous": int(np.bincount(tr.frame).max()) if tr.n_rows else 0,
        "walkable_fraction": round(float(walk), 4),
        "agent_types": {t.name.lower(): int(types[t.value]) for t in AgentType},
        "median_trip_s": _median(dur),
        "median_trip_m": _median(length),
        "opening_start_share": round(float(start), 4),
        "opening_end_share": round(float(end), 4),
    }


def _median(v: np.ndarray[Any, np.dtype[np.float64]]) -> float:
    return round(float(np.median(v)), 4) if v.size else float("nan")
