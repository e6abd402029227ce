"""Per-agent kinematic quantities (metres, seconds)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crowdes._types import FloatArray, IntArray

__all__ = ["AgentKinematics", "agent_kinematics"]


@dataclass(frozen=True)
class AgentKinematics:
    """Per-agent travel statistics of one scenario.

    Agents with fewer than 2 samples have no speed and agents with fewer than 3
    no acceleration: they are left out of those two arrays (``velocity`` and
    ``acceleration`` may be shorter than ``distance`` and ``time``).

    Attributes:
        velocity: mean speed per agent, m/s (agents with >= 2 samples).
        acceleration: mean magnitude of the second difference of positions
            times ``fps**2`` per agent, m/s^2 (agents with >= 3 samples).
        distance: path length per agent, m (all agents; 0 for one sample).
        time: ``(last frame - first frame) / fps`` per agent, s (all agents).
    """

    velocity: FloatArray
    acceleration: FloatArray
    distance: FloatArray
    time: FloatArray


def agent_kinematics(
    x: FloatArray, y: FloatArray, frame: IntArray, starts: IntArray, ends: IntArray, fps: float
) -> AgentKinematics:
    """Per-agent speed, acceleration, path length and duration.

    Args:
        x: (R,) world x in metres, rows grouped by agent and sorted by frame.
        y: (R,) world y in metres.
        frame: (R,) frame indices.
        starts: (N,) first row of each agent.
        ends: (N,) one past the last row of each agent.
        fps: frames per second.
    """
    n = ends - starts
    # step lengths, with steps that cross agent boundaries masked out
    dx = np.diff(x)
    dy = np.diff(y)
    step = np.hypot(dx, dy)
    same = np.ones(x.size, dtype=bool)
    same[starts] = False  # row r (r>0) continues its agent iff it is not a start
    valid1 = same[1:]
    step_v = np.where(valid1, step, 0.0)
    cum1 = np.concatenate([[0.0], np.cumsum(step_v)])
    dist = cum1[np.maximum(ends - 1, starts)] - cum1[starts]
    has_v = n >= 2
    vel = dist[has_v] / (n[has_v] - 1) * fps
    ddx = dx[1:] - dx[:-1]
    ddy = dy[1:] - dy[:-1]
    acc = np.hypot(ddx, ddy) * fps * fps
    valid2 = valid1[1:] & valid1[:-1]
    acc_v = np.where(valid2, acc, 0.0)
    cum2 = np.concatenate([[0.0], np.cumsum(acc_v)])
    has_a = n >= 3
    s, e = starts[has_a], ends[has_a]
    acc_mean = (cum2[e - 2] - cum2[s]) / (n[has_a] - 2)
    time = (frame[ends - 1] - frame[starts]) / fps
    return AgentKinematics(
        velocity=vel.astype(np.float64),
        acceleration=acc_mean.astype(np.float64),
        distance=dist.astype(np.float64),
        time=time.astype(np.float64),
    )
