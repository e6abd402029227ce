"""Per-recording statistics (``crowdes data info``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from crowdes.datasets._common import Recording
from crowdes.params import AgentType
from crowdes.scenario import CrowdScenario

__all__ = ["INFO_KEYS", "agent_mean_speeds", "recording_info"]

#: Keys of :func:`recording_info` (and of ``crowdes data info --json``).
INFO_KEYS = (
    "agents", "frames", "native_fps", "duration_s", "median_speed_mps", "max_simultaneous",
    "walkable_fraction", "agent_types",
)


def agent_mean_speeds(tracks: CrowdScenario) -> np.ndarray[Any, np.dtype[np.float64]]:
    """(N',) mean speed of each agent seen on >= 2 frames: path length / duration (units/s)."""
    starts, ends = tracks.agent_bounds
    if tracks.n_rows < 2:
        return np.zeros(0)
    step = np.hypot(np.diff(tracks.x), np.diff(tracks.y))
    same = np.diff(tracks.agent_id) == 0
    step = np.where(same, step, 0.0)
    csum = np.concatenate([[0.0], np.cumsum(step)])
    length = csum[ends - 1] - csum[starts]
    dur = (tracks.frame[ends - 1] - tracks.frame[starts]) / tracks.fps
    ok = dur > 0
    out: np.ndarray[Any, np.dtype[np.float64]] = length[ok] / dur[ok]
    return out


def recording_info(rec: Recording) -> dict[str, Any]:
    """The statistics of one recording (at its current fps).

    Returns:
        ``agents``, ``frames`` (``max(frame) + 1``), ``native_fps``, ``duration_s``,
        ``median_speed_mps`` (median over agents of their mean speed),
        ``max_simultaneous`` (most agents on one frame), ``walkable_fraction``
        (share of track positions on walkable pixels of the scene),
        ``agent_types`` (agents per type name).
    """
    tr = rec.tracks
    speeds = agent_mean_speeds(tr)
    starts, _ = tr.agent_bounds
    types = np.bincount(tr.agent_type[starts], minlength=len(AgentType))
    walk = rec.scene.is_walkable(tr.xy).mean() if tr.n_rows and rec.scene.walkable is not None else float("nan")
    return {
        "agents": tr.n_agents,
        "frames": tr.n_frames,
        "native_fps": rec.native_fps,
        "duration_s": round(tr.n_frames / tr.fps, 3),
        "median_speed_mps": round(float(np.median(speeds)), 4) if speeds.size else float("nan"),
        "max_simultaneous": int(np.bincount(tr.frame).max()) if tr.n_rows else 0,
        "walkable_fraction": round(float(walk), 4),
        "agent_types": {t.name.lower(): int(types[t.value]) for t in AgentType},
    }
