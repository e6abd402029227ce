"""Empty :class:`CrowdScenario`: every query and transformation gives a correct empty result or a clear error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from crowdes.errors import DataFormatError, MetricError
from crowdes.metrics import evaluate
from crowdes.params import AgentParams
from crowdes.scenario import CrowdScenario, agent_params_from_tracks, smooth_tracks
from crowdes.scene import Scene


def _empty(coords: str = "world") -> CrowdScenario:
    return CrowdScenario.from_arrays([], [], [], [], fps=5, coords=coords)  # type: ignore[arg-type]


def _one() -> CrowdScenario:
    return CrowdScenario.from_arrays([3, 3, 3], [0, 1, 2], [1.0, 2.0, 3.0], [1.0, 1.0, 1.0], fps=5)


def _assert_empty(s: CrowdScenario) -> None:
    assert s.n_rows == 0 and s.n_agents == 0 and s.n_frames == 0 and len(s) == 0
    for name in ("agent_id", "agent_type", "frame", "x", "y"):
        assert getattr(s, name).shape == (0,)
    assert s.agent_ids.shape == (0,)
    assert s.xy.shape == (0, 2)
    assert list(s.agents()) == []


def test_agent_bounds_are_two_empty_arrays() -> None:
    starts, ends = _empty().agent_bounds
    assert starts.shape == (0,) and ends.shape == (0,)
    assert starts.dtype == np.int64 and ends.dtype == np.int64


def test_queries() -> None:
    s = _empty()
    _assert_empty(s)
    assert s.duration == 0.0
    assert "agents=0" in repr(s)


@pytest.mark.parametrize("fps", [1, 2.5, 5, 10, 25, 30])
def test_resample_keeps_it_empty(fps: float) -> None:
    r = _empty().resample(fps)
    _assert_empty(r)
    assert r.fps == float(fps)


@pytest.mark.parametrize(("start", "stop"), [(0, 10), (5, 5), (10, 0), (0, 0)])
def test_slice_frames(start: int, stop: int) -> None:
    _assert_empty(_empty().slice_frames(start, stop))


def test_slice_that_empties_a_scenario() -> None:
    s = _one().with_params({3: AgentParams(pace=1.0, start_time=0.0, start=(1.0, 1.0), end=(3.0, 1.0))})
    e = s.slice_frames(10, 20)
    _assert_empty(e)
    assert dict(e.params) == {}
    _assert_empty(e.resample(25))


def test_with_params_empty_and_unknown() -> None:
    s = _empty().with_params({})
    _assert_empty(s)
    from crowdes.errors import ScenarioError

    with pytest.raises(ScenarioError, match="no track rows"):
        _empty().with_params({1: AgentParams(pace=1.0, start_time=0.0, start=(0.0, 0.0), end=(1.0, 0.0))})


def test_to_world_and_pixels() -> None:
    scene = Scene(height=20, width=30, homography=np.diag([0.5, 0.5, 1.0]))
    p = _empty().to_pixels(scene)
    assert p.coords == "pixel"
    _assert_empty(p)
    w = _empty("pixel").to_world(scene)
    assert w.coords == "world"
    _assert_empty(w)


def test_to_csv_writes_the_header_only(tmp_path: Path) -> None:
    out = tmp_path / "e.csv"
    _empty().to_csv(out)
    assert out.read_text(encoding="utf-8") == "scene,agent_id,agent_type,frame,x,y\n"
    gz = tmp_path / "e.csv.gz"
    _empty().to_csv(gz)
    # a header-only file is refused on reading with a clear error (documented: "no data rows")
    with pytest.raises(DataFormatError, match="no data rows"):
        CrowdScenario.from_csv(gz, fps=5)


def test_statistics_of_an_empty_scenario() -> None:
    assert agent_params_from_tracks(_empty()) == {}
    _assert_empty(smooth_tracks(_empty(), 0.4))


def test_pickle_round_trip() -> None:
    import pickle

    _assert_empty(pickle.loads(pickle.dumps(_empty())))


@pytest.mark.parametrize("resample_fps", [None, 2.5, 10])
@pytest.mark.parametrize("which", ["generated", "reference", "both"])
def test_evaluate_against_an_empty_scenario_is_a_metric_error(which: str, resample_fps: float | None) -> None:
    scene = Scene(height=20, width=20, fps=5)
    gen = _empty() if which in ("generated", "both") else _one()
    ref = _empty() if which in ("reference", "both") else _one()
    with pytest.raises(MetricError, match="empty"):
        evaluate(gen, ref, scene=scene, resample_fps=resample_fps, length=10)
