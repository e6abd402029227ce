"""``CrowdStream``: an endless crowd, chunk by chunk, with flat memory and a closed loop."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from crowdes._types import FloatArray
from crowdes.errors import ValidationError
from crowdes.navmesh import NavMesh
from crowdes.params import AgentParams, Controls
from crowdes.pipeline._run import GenerationRun, TrackRows
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene

__all__ = ["CrowdStream", "CrowdWindow", "concat_rows"]


def concat_rows(rows: list[TrackRows]) -> TrackRows:
    """Chunks of ``(agent_id, agent_type, frame, x, y)`` rows -> one set of columns."""
    if rows:
        c = [np.concatenate([r[i] for r in rows]) for i in range(5)]
        return c[0], c[1], c[2], c[3], c[4]
    z = np.zeros(0, np.int64)
    return z, z, z, np.zeros(0), np.zeros(0)


@dataclass(frozen=True, eq=False)
class CrowdWindow:
    """One chunk of a :class:`CrowdStream` (output time, world metres).

    Attributes:
        index: 0-based chunk number.
        start_frame: First frame of the chunk (at ``fps``, output numbering).
        n_frames: Frames in the chunk.
        fps: Frame rate (the simulator's, 5 by default).
        tracks: Positions of the crowd agents during the chunk (raw rollout,
            not smoothed; external agents are not included).
        arrivals: Agents that entered during the chunk (``agent_id`` set).
        departures: Ids of the agents that left (or were removed) during the chunk.
        agent_ids: (N,) ids of the crowd agents walking at the chunk's last frame.
        positions: (N, 2) their positions then, metres.
    """

    index: int
    start_frame: int
    n_frames: int
    fps: float
    tracks: CrowdScenario
    arrivals: tuple[AgentParams, ...]
    departures: tuple[int, ...]
    agent_ids: np.ndarray[Any, Any]
    positions: FloatArray


class CrowdStream(Iterator[CrowdWindow]):
    """Iterator of :class:`CrowdWindow` chunks from :meth:`CrowdES.stream` (never ends by itself).

    The emitter runs at every window boundary (every T_w frames); the simulator
    advances ``chunk_frames`` frames per ``next()``. Memory stays flat: rows
    are handed out and forgotten, gone agents are dropped.

    Args:
        run: The generation run to drive (not started yet).
        chunk_frames: Frames per chunk; a positive divisor of T_w (default T_w).
    """

    def __init__(self, run: GenerationRun, chunk_frames: int | None) -> None:
        w = run.w
        cf = w if chunk_frames is None else chunk_frames
        if isinstance(cf, bool) or int(cf) != cf or cf < 1 or w % int(cf):
            raise ValidationError(f"chunk_frames must be a positive divisor of T_w = {w}, got {chunk_frames!r}")
        self._run = run
        self.chunk_frames = int(cf)
        self._index = 0
        self._removed: list[int] = []
        run.warm_up()  # emitted and simulated before the first chunk, then discarded

    @property
    def scene(self) -> Scene:
        """The scene being populated."""
        return self._run.scene

    @property
    def navmesh(self) -> NavMesh:
        """The scene's navigation mesh (world metres)."""
        return self._run.nav

    @property
    def frame(self) -> int:
        """Next output frame to be produced."""
        return self._run.frame - self._run.w

    @property
    def n_agents(self) -> int:
        """Crowd agents walking now."""
        return self._run.state.n_active

    @property
    def n_slots(self) -> int:
        """Agent slots the rollout holds now (waiting, walking, external): bounded by the live
        crowd, since gone agents are dropped after every chunk (memory monitoring)."""
        return int(self._run.state.slot_ids().size)

    def __iter__(self) -> CrowdStream:
        return self

    def __next__(self) -> CrowdWindow:
        run = self._run
        if (run.frame % run.w) == 0:
            with torch.inference_mode():
                run.emit_window()
        f0 = run.frame
        with torch.inference_mode():
            res = run.step(self.chunk_frames)
        ids, types, frames, x, y = concat_rows(run.take_rows())
        arrivals = []
        for i, e in zip(res.arrived.tolist(), res.arrival_frames.tolist(), strict=True):
            p = run.state.agent_params(i)
            if p is not None:
                arrivals.append(p.model_copy(update={"start_time": max(e - run.w, 0) / run.fps}))
        departed = self._removed + res.departed.tolist()
        self._removed = []
        now = run.state.active()
        win = CrowdWindow(
            index=self._index, start_frame=f0 - run.w, n_frames=self.chunk_frames, fps=run.fps,
            tracks=CrowdScenario.from_arrays(ids, frames, x, y, agent_type=types, fps=run.fps,
                                             scene=run.scene.name),
            arrivals=tuple(arrivals), departures=tuple(sorted(set(departed))),
            agent_ids=now.ids, positions=now.positions,
        )
        run.compact()
        self._index += 1
        return win

    # ---------------------------------------------------------------- closed loop
    def set_external(self, positions: Any, velocities: Any = None) -> None:
        """Place external agents (a robot, players) that the crowd avoids, for the next chunks.

        Args:
            positions: (M, 2) world metres now (M = 0 removes them all).
            velocities: Optional (M, 2) m/s; positions are extrapolated linearly
                frame by frame until the next call.
        """
        self._run.state.set_external(positions, velocities)

    def add_agents(self, agents: Sequence[AgentParams]) -> list[int]:
        """Add crowd agents (output time: ``start_time`` >= the current time; earlier = now).

        Returns:
            The agent ids given to them.

        Raises:
            ValidationError: an agent whose start/end is not walkable or not connected.
        """
        run = self._run
        if not agents:
            return []
        if isinstance(agents, AgentParams) or not all(isinstance(a, AgentParams) for a in agents):
            raise ValidationError("add_agents takes a list of AgentParams")
        Controls(agents=tuple(agents)).validate_agents(run.nav, label="add_agents")
        now = self.frame / run.fps
        used = set(run.state.slot_ids().tolist())
        out = []
        for a in agents:
            if a.agent_id is not None and (a.agent_id in used or a.agent_id < 0):
                raise ValidationError(f"agent id {a.agent_id} is already in the stream (or negative)")
            b = a.model_copy(update={"start_time": max(a.start_time, now)})
            out.append(run.to_internal(b))
        run.add(out)
        return [int(a.agent_id) for a in out if a.agent_id is not None]

    def remove_agents(self, agent_ids: Sequence[int]) -> list[int]:
        """Remove crowd agents now (they appear in the next chunk's ``departures``).

        Returns:
            The ids removed; ids not in the stream (already departed, or never
            there) are left out, so a caller can tell.

        Raises:
            ValidationError: ``agent_ids`` is not a sequence of integers >= 0.
        """
        raw = [agent_ids] if isinstance(agent_ids, (int, np.integer)) else list(agent_ids)
        if any(isinstance(i, bool) or not isinstance(i, (int, np.integer)) or i < 0 for i in raw):
            raise ValidationError(f"remove_agents takes agent ids (integers >= 0), got {raw[:5]!r}")
        gone = self._run.state.remove_agents([int(i) for i in raw])
        self._removed.extend(gone)
        return gone
