"""Hostile input to ``CrowdES.stream`` and its closed-loop methods (issue 20).

Every case asserts either the specific error (``ValidationError``, the argument named) or a
correct result; never a raw TypeError / AttributeError / IndexError / OverflowError.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crowdes import AgentParams, Controls, CrowdES
from crowdes.errors import FieldValidationError, ValidationError
from crowdes.pipeline import CrowdStream


@pytest.fixture(scope="module")
def model() -> Iterator[CrowdES]:
    yield CrowdES.from_pretrained()


@pytest.fixture(scope="module")
def stream(model: CrowdES) -> Iterator[CrowdStream]:
    s = model.stream("campus", Controls(population=3), seed=1, chunk_frames=5)
    next(s)
    yield s


def _agent(**kw: Any) -> AgentParams:
    base: dict[str, Any] = {"pace": 1.3, "start_time": 0.0, "start": (30.0, 20.0), "end": (40.0, 22.0)}
    return AgentParams(**{**base, **kw})


# ---------------------------------------------------------------- chunk_frames
BAD_CHUNKS = [True, False, "5", "abc", 0, -1, -50, 7.5, 10.0, 3, 7, 49, 51, 100, 2**70, float("nan"),
              float("inf"), None.__class__, [5], (5,), np.float64(10.0), np.bool_(True), 1 + 0j]


@pytest.mark.parametrize("cf", BAD_CHUNKS, ids=repr)
def test_bad_chunk_frames(model: CrowdES, cf: Any) -> None:
    with pytest.raises(ValidationError, match=r"chunk_frames must be a positive integer divisor of T_w = 50 "
                                              r"\(1, 2, 5, 10, 25, 50\)"):
        model.stream("campus", Controls(population=1), chunk_frames=cf)


@pytest.mark.parametrize("cf", [1, 2, 5, 10, 25, 50, np.int64(10), np.int32(25), np.uint8(5), None])
def test_good_chunk_frames(model: CrowdES, cf: Any) -> None:
    s = model.stream("campus", Controls(population=1), seed=0, chunk_frames=cf)
    w = next(s)
    assert s.chunk_frames == (50 if cf is None else int(cf)) and type(s.chunk_frames) is int
    assert w.n_frames == s.chunk_frames and s.frame == s.chunk_frames


# ---------------------------------------------------------------- set_external
BAD_EXTERNAL: list[tuple[Any, Any, str]] = [
    (None, None, r"positions must be an \(M, 2\) array of numbers, got NoneType"),
    ("abc", None, "positions must be an .* got str"),
    (b"ab", None, "positions must be an .* got bytes"),
    ({"x": 1}, None, "positions must be an .* got dict"),
    (5, None, r"positions must be an \(M, 2\) array in m, got shape \(\)"),
    ([1.0, 2.0], None, r"got shape \(2,\)"),
    ([[1.0, 2.0, 3.0]], None, r"got shape \(1, 3\)"),
    (np.zeros((2, 2, 2)), None, r"got shape \(2, 2, 2\)"),
    ([[1, 2], [3]], None, "ragged or non-numeric"),
    ([["a", "b"]], None, "numeric"),
    ([[object(), 1]], None, "numeric"),
    ([[np.nan, 20.0]], None, "1 rows hold NaN or inf"),
    ([[np.inf, 20.0]], None, "NaN or inf"),
    ([[20.0, -np.inf], [np.nan, np.nan]], None, "2 rows hold NaN or inf"),
    ([[1e300, 20.0]], None, "more than 10 scene sizes outside the scene"),
    ([[-1e6, 20.0]], None, "outside the scene"),
    ([[20.0, 1e5]], None, "outside the scene"),
    ([[2000.0, 20.0]], None, "outside the scene"),
    ([[20.0, 20.0]], [[1.0, 2.0, 3.0]], r"velocities must be an \(M, 2\) array in m/s, got shape \(1, 3\)"),
    ([[20.0, 20.0]], [[1.0, 1.0], [0.0, 0.0]], r"positions \(1, 2\) and velocities \(2, 2\)"),
    ([[20.0, 20.0]], "fast", "velocities must be an .* got str"),
    ([[20.0, 20.0]], [[np.nan, 0.0]], "velocities must be finite"),
    ([[20.0, 20.0]], [[1e9, 0.0]], "1e[+]09 m/s is over the limit of 100 m/s"),
    ([[20.0, 20.0]], [[0.0, -101.0]], "over the limit of 100 m/s"),
    ([[20.0, 20.0]], [[1, 2], [3]], "ragged"),
    (np.zeros((10_001, 2)), None, "10001 agents, over the limit of 10000"),
]


@pytest.mark.parametrize(("pos", "vel", "msg"), BAD_EXTERNAL, ids=[f"ext{i}" for i in range(len(BAD_EXTERNAL))])
def test_bad_set_external(stream: CrowdStream, pos: Any, vel: Any, msg: str) -> None:
    with pytest.raises(ValidationError, match=msg):
        stream.set_external(pos, vel)


GOOD_EXTERNAL: list[tuple[Any, Any, int]] = [
    ([[20.0, 20.0]], None, 1),
    (np.array([[20.0, 20.0], [30.0, 33.0]]), [[0.5, 0.0], [0.0, -0.5]], 2),
    ([[20, 20]], [[1, 0]], 1),  # ints are numbers
    (np.zeros((0, 2)), None, 0),
    ([], None, 0),
    ([[-30.0, 20.0]], None, 1),  # off the image but within 10 scene sizes: allowed
    ([[-500.0, 400.0]], None, 1),
    ([[20.0, 20.0]], [[99.0, 0.0]], 1),
    (np.array([[20.0, 20.0]], np.float32), np.array([[0.0, 1.0]], np.float32), 1),
]


@pytest.mark.parametrize(("pos", "vel", "m"), GOOD_EXTERNAL, ids=[f"ok{i}" for i in range(len(GOOD_EXTERNAL))])
def test_good_set_external(model: CrowdES, pos: Any, vel: Any, m: int) -> None:
    s = model.stream("campus", Controls(population=2), seed=3, chunk_frames=5)
    s.set_external(pos, vel)
    w = next(s)
    assert (w.tracks.agent_id >= 0).all() and np.isfinite(w.tracks.xy).all()
    s.set_external(np.zeros((0, 2)))
    next(s)


# ---------------------------------------------------------------- remove_agents
BAD_REMOVE: list[tuple[Any, str]] = [
    ([2**70], r"integers >= 0, up to 2\*\*63 - 1\), got \[1180591620717411303424\]"),
    ([2**63], "integers >= 0, up to"),
    (2**64, "integers >= 0, up to"),
    ([-1], "integers >= 0, up to"),
    (-5, "integers >= 0, up to"),
    ("3", "got str '3'"),
    (b"3", "got bytes"),
    (None, "got NoneType"),
    (3.0, "got float"),
    ([3.0], r"got \[3.0\]"),
    ([np.float64(1)], "integers >= 0, up to"),
    ([True], "integers >= 0, up to"),
    (True, "got bool True"),
    ([np.bool_(True)], "integers >= 0, up to"),
    (["x"], "integers >= 0, up to"),
    ([None], "integers >= 0, up to"),
    ({"a": 1}, "got dict"),
    ([[1, 2]], "integers >= 0, up to"),
    (object(), "got object"),
    (np.array([1.5, 2.0]), "integers >= 0, up to"),
]


@pytest.mark.parametrize(("ids", "msg"), BAD_REMOVE, ids=[f"rm{i}" for i in range(len(BAD_REMOVE))])
def test_bad_remove_agents(stream: CrowdStream, ids: Any, msg: str) -> None:
    with pytest.raises(ValidationError, match=r"remove_agents takes agent ids .*" + msg):
        stream.remove_agents(ids)


@pytest.mark.parametrize("ids", [[], (), [10**9], 10**9, np.int64(10**9), np.array([10**9, 10**9 + 1]),
                                 range(10**9, 10**9 + 3), (i for i in [10**9]), {10**9}, [2**63 - 1]],
                         ids=lambda v: type(v).__name__)
def test_remove_unknown_ids_is_an_empty_result(stream: CrowdStream, ids: Any) -> None:
    assert stream.remove_agents(ids) == []


def test_remove_numpy_ids(model: CrowdES) -> None:
    s = model.stream("campus", Controls(population=6), seed=2, chunk_frames=10)
    w = next(s)
    ids = w.agent_ids[:2]
    assert s.remove_agents(ids) == ids.tolist()  # an int64 array of the window's ids
    assert set(ids.tolist()) <= set(next(s).departures)


# ---------------------------------------------------------------- add_agents
@pytest.mark.parametrize("aid", [2**63, 2**70])
def test_agent_ids_past_int64_are_refused_by_the_record(aid: int) -> None:
    with pytest.raises(FieldValidationError, match="agent_id"):
        _agent(agent_id=aid)


BAD_ADD: list[tuple[Any, str]] = [
    ([_agent(agent_id=7), _agent(agent_id=7)], r"add_agents\[1\]\.agent_id 7 is already in the stream \(twice"),
    ([{"pace": 1.3}], r"add_agents\[0\] must be an AgentParams, got dict"),
    ([_agent(), "agent"], r"add_agents\[1\] must be an AgentParams, got str"),
    ([_agent(), None], r"add_agents\[1\] must be an AgentParams, got NoneType"),
    (_agent(), "got a single AgentParams"),
    ((a for a in [_agent()]), r"got generator \(pass list\(\.\.\.\) of it\)"),
    (iter([_agent()]), "got list_iterator"),
    (None, "got NoneType"),
    ("agents", "got str"),
    (5, "got int"),
    ({_agent().model_dump_json(): 1}, "got dict"),
    ([_agent(start=(10.0, 5.0))], r"add_agents\[0\]: start .* not on the walkable area"),
    ([_agent(), _agent(end=(10.0, 5.0))], r"add_agents\[1\]: end"),
]


@pytest.mark.parametrize(("agents", "msg"), BAD_ADD, ids=[f"add{i}" for i in range(len(BAD_ADD))])
def test_bad_add_agents(stream: CrowdStream, agents: Any, msg: str) -> None:
    n = stream.n_slots
    with pytest.raises(ValidationError, match=msg):
        stream.add_agents(agents)
    assert stream.n_slots == n  # nothing half-added


def test_add_an_id_already_walking(model: CrowdES) -> None:
    s = model.stream("campus", Controls(population=6), seed=2, chunk_frames=10)
    w = next(s)
    aid = int(w.agent_ids[0])
    with pytest.raises(ValidationError, match=rf"add_agents\[0\]\.agent_id {aid} is already in the stream$"):
        s.add_agents([_agent(agent_id=aid)])


def test_add_over_max_agents(model: CrowdES) -> None:
    s = model.stream("campus", Controls(population=0), seed=0, chunk_frames=10)
    s.max_agents = 5
    with pytest.raises(ValidationError, match=r"over max_agents = 5 .*raise stream\.max_agents"):
        s.add_agents([_agent() for _ in range(6)])
    s.max_agents = 6
    assert len(s.add_agents([_agent() for _ in range(6)])) == 6


@pytest.mark.parametrize("agents", [[], ()], ids=["list", "tuple"])
def test_add_nothing(stream: CrowdStream, agents: Any) -> None:
    assert stream.add_agents(agents) == []


@pytest.mark.parametrize("start_time", [0.0, 1.0, 2.0, 3.0])
def test_added_agent_enters_at_its_time(model: CrowdES, start_time: float) -> None:
    s = model.stream("campus", Controls(population=0), seed=0, chunk_frames=10)
    next(s)
    [aid] = s.add_agents([_agent(start_time=start_time)])
    want = max(round(start_time * 5), s.frame)
    got = None
    for _ in range(3):
        w = next(s)
        got = next((round(a.start_time * 5) for a in w.arrivals if a.agent_id == aid), got)
    assert got == want


# ---------------------------------------------------------------- hypothesis: random external arrays
@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.lists(st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**30, 10**30),
                                   st.text(max_size=2), st.none()), min_size=0, max_size=3), max_size=4))
def test_set_external_never_raises_raw(stream: CrowdStream, rows: list[list[Any]]) -> None:
    try:
        ids = stream.set_external(rows)
    except ValidationError as e:
        assert "external" in str(e)
    else:
        assert ids is None
    stream.set_external(np.zeros((0, 2)))


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.one_of(st.integers(-2**80, 2**80), st.lists(st.integers(-2**80, 2**80), max_size=4),
                 st.floats(allow_nan=True), st.text(max_size=3), st.lists(st.floats(), max_size=3)))
def test_remove_agents_never_raises_raw(stream: CrowdStream, ids: Any) -> None:
    try:
        got = stream.remove_agents(ids)
    except ValidationError as e:
        assert str(e).startswith("remove_agents takes agent ids")
    else:
        asked = [ids] if isinstance(ids, int) else ids
        assert isinstance(got, list) and set(got) <= set(asked)  # the ids removed were asked for
