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
    with pytest.raises(ValidationError, match=r"agent ids \(integers"):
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


# ---------------------------------------------------------------- issue 20: a burst added at one point
_START, _GOAL = (30.0, 20.0), (10.0, 12.0)  # both walkable on campus; 21.5 m apart


def _walk_stats(tracks, ids: set[int]) -> tuple[float, float, float, float]:
    """(max step speed, 95th percentile of the per-agent max, arrived fraction, median path length)."""
    top, arrived, plen = [], 0, []
    for t in tracks.agents():
        if t.agent_id not in ids:
            continue
        d = np.linalg.norm(np.diff(t.xy, axis=0), axis=1)
        top.append(float(d.max()) * tracks.fps if d.size else 0.0)
        plen.append(float(d.sum()))
        arrived += bool(np.linalg.norm(t.xy[-1] - np.array(_GOAL)) < 1.0)
    assert len(top) == len(ids)
    return max(top), float(np.percentile(top, 95)), arrived / len(ids), float(np.median(plen))


def test_agents_added_to_a_stream_walk_like_controls_agents(model: CrowdES) -> None:
    """50 agents at one point: through ``stream.add_agents`` and through ``Controls.agents`` in
    ``generate`` alike, they queue at the start (no 7-15 m entry push, no 25 m/s steps) and arrive."""
    from crowdes.scenario import CrowdScenario

    agents = [AgentParams(pace=1.3, start_time=0.0, start=_START, end=_GOAL) for _ in range(50)]
    g = model.rollout("campus", 70, Controls(population=0, agents=tuple(agents)), seed=0)
    gen = g.to_scenario(smoothing_s=0.0, min_distance=0.0)
    s = model.stream("campus", Controls(population=0), seed=0, chunk_frames=10)
    next(s)
    ids = set(s.add_agents(agents))
    ws = [next(s) for _ in range(34)]
    cols = [np.concatenate([getattr(w.tracks, k) for w in ws]) for k in ("agent_id", "frame", "x", "y")]
    st = CrowdScenario.from_arrays(*cols, fps=5.0)
    firsts = np.array([t.xy[0] for t in st.agents() if t.agent_id in ids])
    assert np.abs(firsts - np.array(_START)).max() < 0.5  # everyone enters at the start point
    for tracks, who in ((gen, set(gen.agent_ids.tolist())), (st, ids)):
        top, p95, arrived, plen = _walk_stats(tracks, who)
        assert top < 4.0 and p95 < 3.2, (top, p95)  # pace 1.3 m/s (before the fix: 27 m/s)
        assert arrived >= 0.9, arrived  # (before: 73 %)
        assert 20.0 < plen < 25.0, plen  # the 21.5 m walk (before: 45 m)
    a, b = _walk_stats(gen, set(gen.agent_ids.tolist())), _walk_stats(st, ids)
    assert abs(a[2] - b[2]) <= 0.1 and abs(a[3] - b[3]) < 1.5 and abs(a[1] - b[1]) < 0.6


def test_a_burst_queues_two_abreast(model: CrowdES) -> None:
    s = model.stream("campus", Controls(population=0), seed=0, chunk_frames=10)
    next(s)
    ids = s.add_agents([AgentParams(pace=1.3, start_time=0.0, start=_START, end=_GOAL) for _ in range(10)])
    entered: dict[int, int] = {}
    for _ in range(3):
        w = next(s)
        entered.update({a.agent_id: round(a.start_time * w.fps) for a in w.arrivals})
    frames = sorted(entered[i] for i in ids)
    # 2 frames = 0.3 m at 1.3 m/s and 5 fps: two agents per 2 frames
    assert frames == [frames[0] + 2 * (k // 2) for k in range(10)], frames


def test_user_ids_are_never_reused_by_the_emitter(model: CrowdES) -> None:
    s = model.stream("campus", Controls(population=8), seed=0, chunk_frames=50)
    w0 = next(s)
    top = int(max(w0.tracks.agent_ids.max(initial=0), w0.agent_ids.max(initial=0))) + 1
    mine = list(range(top, top + 40))  # the ids the emitter would hand out next
    s.add_agents([AgentParams(pace=1.3, start_time=0.0, start=_START, end=_GOAL, agent_id=i) for i in mine])
    seen: set[int] = set()
    for _ in range(4):
        w = next(s)
        for a in w.arrivals:
            assert a.agent_id not in seen
            seen.add(a.agent_id)
    assert set(mine) <= seen


# ---------------------------------------------------------------- issue 20: empty windows
def test_empty_windows_are_consistent(model: CrowdES) -> None:
    # a thin crowd (0.3 x P) so that some chunks are empty (since the class preference of session 7
    # the full crowd of this seed never empties; 15 of these 200 chunks do)
    s = model.stream("campus", Controls(population_multiplier=0.3), seed=1, chunk_frames=5)
    n_empty = 0
    for _ in range(200):
        w = next(s)
        assert w.agent_ids.dtype == np.int64 and w.agent_ids.ndim == 1
        assert w.positions.shape == (w.agent_ids.size, 2) and w.positions.dtype == np.float64
        assert w.tracks.fps == 5.0 and w.tracks.scene == "campus"
        if w.tracks.n_rows == 0:
            n_empty += 1
            assert w.tracks.agent_ids.shape == (0,) and w.tracks.xy.shape == (0, 2)
            assert list(w.tracks.agents()) == []
        else:
            assert len(list(w.tracks.agents())) == w.tracks.agent_ids.size
    assert n_empty >= 1
