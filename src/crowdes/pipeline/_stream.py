"""``CrowdStream``: an endless crowd, chunk by chunk, with flat memory and a closed loop."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from crowdes._types import FloatArray
from crowdes.errors import ValidationError
from crowdes.navmesh import NavMesh
from crowdes.params import AgentParams, Controls
from crowdes.pipeline._run import GenerationRun, TrackRows, check_agent_ground
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene

__all__ = ["MAX_STREAM_AGENTS", "CrowdStream", "CrowdWindow", "concat_rows"]

MAX_STREAM_AGENTS = 10_000
"""Default :attr:`CrowdStream.max_agents`: slots :meth:`CrowdStream.add_agents` may fill."""
_MAX_ID = np.iinfo(np.int64).max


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

    max_agents: int = MAX_STREAM_AGENTS
    """Most agent slots (waiting, walking) :meth:`add_agents` may bring the rollout to; raise it
    on the instance for a legitimately bigger crowd (memory and time grow with it)."""

    def __init__(self, run: GenerationRun, chunk_frames: int | None) -> None:
        w = run.w
        cf = w if chunk_frames is None else chunk_frames
        if isinstance(cf, (bool, np.bool_)) or not isinstance(cf, (int, np.integer)) or cf < 1 or w % int(cf):
            divs = ", ".join(str(d) for d in range(1, w + 1) if w % d == 0)
            raise ValidationError(f"chunk_frames must be a positive integer divisor of T_w = {w} "
                                  f"({divs}), got {chunk_frames!r}")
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

        They walk exactly like the same agents given to :meth:`CrowdES.generate` in
        ``Controls.agents``: same entry history, same planning; agents sharing a start
        point (within ``min_separation``) and entering together queue there two abreast
        (see ``docs/pipeline.md``, Streaming). Ids given here are never reused by the
        emitter.

        Args:
            agents: A list or tuple of :class:`AgentParams` (ids optional, unique, >= 0).

        Returns:
            The agent ids given to them.

        Raises:
            ValidationError: not a list/tuple of AgentParams, a duplicate or used id, an
                id past int64, a start/end not walkable or not connected, or more than
                :attr:`max_agents` slots in all.
        """
        run = self._run
        items = _agent_list(agents)
        if not items:
            return []
        ids = [a.agent_id for a in items if a.agent_id is not None]
        used = set(run.state.slot_ids().tolist())
        seen: set[int] = set()
        for k, a in enumerate(items):
            i = a.agent_id
            if i is None:
                continue
            if not 0 <= i <= _MAX_ID:
                raise ValidationError(f"add_agents[{k}].agent_id must be an integer in 0 .. 2**63 - 1, got {i!r}")
            if i in used or i in seen:
                raise ValidationError(f"add_agents[{k}].agent_id {i} is already in the stream"
                                      + (" (twice in this call)" if i in seen else ""))
            seen.add(i)
        total = len(used) + len(items)
        if total > self.max_agents:
            raise ValidationError(f"add_agents: {len(items)} agents would make {total} slots, over "
                                  f"max_agents = {self.max_agents} (raise stream.max_agents to allow more)")
        check_agent_ground(run.scene, items, "add_agents")
        Controls(agents=tuple(items)).validate_agents(run.nav, label="add_agents")
        now = self.frame / run.fps
        run.reserve(ids)  # the emitter's fresh ids skip them, now and later
        out = [run.to_internal(a.model_copy(update={"start_time": max(a.start_time, now)})) for a in items]
        run.add(out)
        return [int(a.agent_id) for a in out if a.agent_id is not None]

    def remove_agents(self, agent_ids: Sequence[int]) -> list[int]:
        """Remove crowd agents now (they appear in the next chunk's ``departures``).

        Args:
            agent_ids: Agent ids (integers >= 0, numpy integers included), or one id.

        Returns:
            The ids removed; ids not in the stream (already departed, or never
            there) are left out, so a caller can tell.

        Raises:
            ValidationError: ``agent_ids`` is not an integer or a sequence of
                integers in 0 .. 2**63 - 1.
        """
        gone = self._run.state.remove_agents(_id_list(agent_ids))
        self._removed.extend(gone)
        return gone


def _agent_list(agents: Any) -> list[AgentParams]:
    """``add_agents``' argument as a list of :class:`AgentParams`, or a ValidationError naming it."""
    if agents is None or isinstance(agents, AgentParams) or not isinstance(agents, (list, tuple)):
        what = "a single AgentParams" if isinstance(agents, AgentParams) else type(agents).__name__
        raise ValidationError(f"add_agents takes a list or tuple of AgentParams, got {what}"
                              + (" (pass list(...) of it)" if isinstance(agents, Iterator) else ""))
    for k, a in enumerate(agents):
        if not isinstance(a, AgentParams):
            raise ValidationError(f"add_agents[{k}] must be an AgentParams, got {type(a).__name__}")
    return list(agents)


def _id_list(agent_ids: Any) -> list[int]:
    """``remove_agents``' argument as a list of ints, or a ValidationError naming it."""
    if isinstance(agent_ids, (int, np.integer)) and not isinstance(agent_ids, (bool, np.bool_)):
        raw: list[Any] = [agent_ids]
    elif isinstance(agent_ids, (str, bytes, dict)) or agent_ids is None or not isinstance(agent_ids, Iterable):
        raise ValidationError(f"remove_agents takes agent ids (integers >= 0), got {type(agent_ids).__name__} "
                              f"{agent_ids!r:.40}")
    else:
        raw = list(np.asarray(agent_ids).ravel()) if isinstance(agent_ids, np.ndarray) else list(agent_ids)
    bad = [i for i in raw if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer))
           or not 0 <= int(i) <= _MAX_ID]
    if bad:
        raise ValidationError(f"remove_agents takes agent ids (integers >= 0, up to 2**63 - 1), got {bad[:5]!r}")
    return [int(i) for i in raw]
