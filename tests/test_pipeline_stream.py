"""``CrowdES.stream``: endless windows, closed loop (external agents, add/remove), flat memory."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from crowdes import AgentParams, Controls, CrowdES
from crowdes.errors import ValidationError


@pytest.fixture(scope="module")
def model() -> Iterator[CrowdES]:
    yield CrowdES.from_pretrained()


def test_windows_are_contiguous_and_consistent(model: CrowdES) -> None:
    s = model.stream("campus", Controls(population=10), seed=0, chunk_frames=25)
    seen: set[int] = set()
    gone: set[int] = set()
    for k in range(8):
        w = next(s)
        assert w.index == k and w.start_frame == 25 * k and w.n_frames == 25
        if w.tracks.n_rows:
            assert w.tracks.frame.min() >= w.start_frame and w.tracks.frame.max() < w.start_frame + 25
        ids = set(w.tracks.agent_ids.tolist())
        assert not (ids & gone)  # departed agents never come back
        for a in w.arrivals:
            assert a.agent_id in ids and a.agent_id not in seen
            assert w.start_frame <= round(a.start_time * w.fps) < w.start_frame + 25
        seen |= ids
        gone |= set(w.departures)
        assert set(w.agent_ids.tolist()) <= ids
        assert w.positions.shape == (w.agent_ids.size, 2)
    assert s.frame == 200 and len(seen) > 10


def test_stream_matches_generate_agents(model: CrowdES) -> None:
    """The stream runs the same loop: same seed, same agents (tracks unsmoothed)."""
    c = Controls(population=6)
    g = model.generate("campus", 20, c, seed=4, progress=False)
    s = model.stream("campus", c, seed=4)
    w0, w1 = next(s), next(s)
    ids = set(w0.tracks.agent_ids.tolist()) | set(w1.tracks.agent_ids.tolist())
    assert ids == set(g.agent_ids.tolist())


def test_external_agent_is_avoided(model: CrowdES) -> None:
    c = Controls(population=12, spawn_region=[(0, 27), (2, 27), (2, 30), (0, 30)],
                 destination_region=[(62, 35.8), (64, 35.8), (64, 38.6), (62, 38.6)])

    def run(robot: np.ndarray | None) -> list:
        s = model.stream("campus", c, seed=1, chunk_frames=10)
        if robot is not None:
            s.set_external(robot)  # a "robot" standing still
        return [next(s).tracks for _ in range(12)]

    free = run(None)
    # stand where a crowd agent walks in the free run (mid-way along its track)
    tr = max((t for w in free for t in w.agents()), key=lambda t: len(t.frames))
    robot = tr.xy[len(tr.frames) // 2][None]

    def near(windows: list, r: float) -> int:
        return sum(int((np.linalg.norm(w.xy - robot, axis=1) < r).sum()) for w in windows)

    blocked = run(robot)
    assert near(free, 0.05) >= 1 and near(blocked, 3.0) > 10  # the crowd does pass there
    # ...but keeps clear of the robot (the minimum-separation rule treats it as a neighbour)
    assert near(blocked, 0.1) == 0


def test_moving_external_agents_and_clearing(model: CrowdES) -> None:
    s = model.stream("campus", Controls(population=5), seed=2, chunk_frames=5)
    s.set_external([[30.0, 33.0], [10.0, 28.5]], velocities=[[0.0, 1.0], [1.0, 0.0]])
    w = next(s)
    assert (w.tracks.agent_id >= 0).all()  # external agents are not part of the crowd output
    s.set_external(np.zeros((0, 2)))
    next(s)
    with pytest.raises(ValidationError, match="velocities"):
        s.set_external([[1.0, 1.0]], velocities=[[1.0, 1.0], [0.0, 0.0]])
    with pytest.raises(ValidationError, match=r"must be an \(M, 2\) array in m, got shape \(3, 3\)"):
        s.set_external(np.zeros((3, 3)))
    with pytest.raises(ValidationError, match="numeric"):
        s.set_external([["a", "b"]])


def test_add_and_remove_agents(model: CrowdES) -> None:
    s = model.stream("campus", Controls(population=4), seed=3, chunk_frames=10)
    next(s)
    [aid] = s.add_agents([AgentParams(pace=1.4, start_time=0.0, start=(1.0, 28.5), end=(63.0, 37.0))])
    w = next(s)
    assert aid in [a.agent_id for a in w.arrivals] and aid in w.tracks.agent_ids.tolist()
    tr = w.tracks.slice_frames(0, 10**9)
    first = tr.xy[tr.agent_id == aid][0]
    assert np.linalg.norm(first - np.array([1.0, 28.5])) < 0.5
    assert s.remove_agents([aid, 10**6]) == [aid]  # the unknown id is reported by its absence
    w = next(s)
    assert aid in w.departures and aid not in w.tracks.agent_ids.tolist()
    assert s.remove_agents([aid]) == []  # already gone
    with pytest.raises(ValidationError, match="integers >= 0"):
        s.remove_agents(["x"])  # type: ignore[list-item]
    with pytest.raises(ValidationError, match=r"add_agents\[0\]: start .* not on the walkable area"):
        s.add_agents([AgentParams(pace=1.0, start_time=0, start=(10.0, 5.0), end=(63.0, 37.0))])
    with pytest.raises(ValidationError, match="chunk_frames"):
        model.stream("campus", chunk_frames=7)


def test_memory_stays_flat(model: CrowdES) -> None:
    import tracemalloc

    s = model.stream("campus", Controls(population=6, pace_scale=2.0), seed=5)
    for _ in range(6):  # warm the caches (navmesh goal rows, layouts)
        next(s)
    tracemalloc.start()
    try:
        used = []
        for _ in range(24):  # 4 more minutes of crowd
            next(s)
            used.append(tracemalloc.get_traced_memory()[0])
            assert s.n_slots <= 3 * 6 + 10  # slots are recycled: bounded by the live population
    finally:
        tracemalloc.stop()
    # rows are handed out and gone agents dropped; what grows is the navmesh's bounded goal cache
    assert max(used[12:]) - max(used[:12]) < 1_000_000, used
