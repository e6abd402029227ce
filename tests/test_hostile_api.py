"""Hostile input at the public Python constructors: each case is the specific crowdes error naming the
field/row/value, or a correct result (issue 20). Parsers are also fuzzed with hypothesis."""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from crowdes import params as P
from crowdes.errors import (
    CrowdESError,
    DataFormatError,
    FieldValidationError,
    ScenarioError,
    SceneError,
    ValidationError,
)
from crowdes.params import AgentParams, AgentType, Controls, Region
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene

BASE = {"pace": 1.3, "start_time": 0.0, "start": (0.0, 0.0), "end": (5.0, 0.0)}

# ---------------------------------------------------------------- AgentParams

AGENT_BAD: list[tuple[dict[str, Any], str, str]] = [
    ({"pace": True}, "pace", "boolean"),
    ({"pace": "1.3"}, "pace", "string"),
    ({"pace": b"1"}, "pace", "string"),
    ({"pace": 0}, "pace", "greater than 0"),
    ({"pace": -1.0}, "pace", "greater than 0"),
    ({"pace": math.nan}, "pace", "greater than 0.*got nan"),
    ({"pace": math.inf}, "pace", "greater than|finite|maximum"),
    ({"pace": 1e9}, "pace", "pedestrian maximum of 12"),
    ({"pace": 12.5}, "pace", "pedestrian maximum"),
    ({"pace": 25.0, "agent_type": AgentType.RIDER}, "pace", "rider maximum of 20"),
    ({"pace": 41.0, "agent_type": 2}, "pace", "vehicle maximum of 40"),
    ({"pace": np.float64(1e3)}, "pace", "maximum"),
    ({"start_time": -0.1}, "start_time", "greater than or equal to 0"),
    ({"start_time": math.nan}, "start_time", "greater than or equal to 0.*got nan"),
    ({"start_time": False}, "start_time", "boolean"),
    ({"start_time": "0"}, "start_time", "string"),
    ({"start": (1e300, 0.0)}, "start", "beyond"),
    ({"start": (0.0, math.inf)}, "start", "finite"),
    ({"start": ("a", 0.0)}, "start.0", "valid number"),
    ({"start": (True, 0.0)}, "start.0", "boolean"),
    ({"start": (0.0,)}, "start", ""),
    ({"start": (0.0, 1.0, 2.0)}, "start", ""),
    ({"end": (-2e8, 0.0)}, "end", "beyond"),
    ({"end": None}, "end", ""),
    ({"agent_type": 3}, "agent_type", ""),
    ({"agent_type": True}, "agent_type", "boolean"),
    ({"agent_type": "bus"}, "agent_type", "agent type"),
    ({"agent_type": -1}, "agent_type", ""),
    ({"agent_id": 2**70}, "agent_id", "less than or equal"),
    ({"agent_id": True}, "agent_id", "boolean"),
    ({"agent_id": "7"}, "agent_id", "string"),
    ({"agent_id": 1.5}, "agent_id", ""),
    ({"group_id": -(2**64)}, "group_id", "greater than or equal"),
    ({"colour": "red"}, "colour", "Extra"),
]


@pytest.mark.parametrize(("kw", "field", "msg"), AGENT_BAD)
def test_agent_params_refuses(kw: dict[str, Any], field: str, msg: str) -> None:
    with pytest.raises(FieldValidationError) as info:
        AgentParams(**{**BASE, **kw})
    text = str(info.value)
    assert text.startswith("AgentParams: ")
    assert "\n" not in text
    locs = {".".join(map(str, e["loc"])) for e in info.value.errors()}
    assert field in locs or any(loc.startswith(field) for loc in locs) or (field == "pace" and "" in locs)
    if msg:
        import re

        assert re.search(msg, text), text


AGENT_GOOD: list[tuple[dict[str, Any], str, Any]] = [
    ({"pace": np.float32(1.5)}, "pace", 1.5),
    ({"pace": np.int64(2)}, "pace", 2.0),
    ({"pace": 12.0}, "pace", 12.0),
    ({"pace": 19.0, "agent_type": "rider"}, "agent_type", AgentType.RIDER),
    ({"pace": 39.0, "agent_type": np.int64(2)}, "agent_type", AgentType.VEHICLE),
    ({"agent_type": " Pedestrian "}, "agent_type", AgentType.PEDESTRIAN),
    ({"start": np.array([1.0, 2.0])}, "start", (1.0, 2.0)),
    ({"start": [np.float32(0.5), np.int32(3)]}, "start", (0.5, 3.0)),
    ({"start_time": np.int64(4)}, "start_time", 4.0),
    ({"agent_id": np.int64(2**62)}, "agent_id", 2**62),
    ({"agent_id": np.uint8(7)}, "agent_id", 7),
    ({"group_id": 3.0}, "group_id", 3),
]


@pytest.mark.parametrize(("kw", "field", "want"), AGENT_GOOD)
def test_agent_params_accepts(kw: dict[str, Any], field: str, want: Any) -> None:
    a = AgentParams(**{**BASE, **kw})
    assert getattr(a, field) == pytest.approx(want) if isinstance(want, float) else getattr(a, field) == want
    assert type(a.pace) is float


def test_max_pace_is_overridable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(P.MAX_PACE, AgentType.PEDESTRIAN, 20.0)
    assert AgentParams(**{**BASE, "pace": 15.0}).pace == 15.0


# ---------------------------------------------------------------- Controls

CONTROLS_BAD: list[tuple[dict[str, Any], str, str]] = [
    ({"population": "3"}, "population", "string"),
    ({"population": True}, "population", "boolean"),
    ({"population": -1}, "population", "greater than or equal"),
    ({"population": 2.5}, "population", ""),
    ({"population": 100_000}, "population", "maximum of 2000"),
    ({"population": np.int64(2001)}, "population", "maximum"),
    ({"population_multiplier": -0.5}, "population_multiplier", ""),
    ({"population_multiplier": 50.0}, "population_multiplier", "maximum of 10"),
    ({"population_multiplier": "2"}, "population_multiplier", "string"),
    ({"population": 1500, "population_multiplier": 2.0}, "", "population_multiplier"),
    ({"population_schedule": [(0, 5000)]}, "population_schedule", "2000"),
    ({"population_schedule": [(0, -1)]}, "population_schedule", ">= 0"),
    ({"population_schedule": [("0", 5)]}, "population_schedule", "string"),
    ({"population_schedule": [(0, True)]}, "population_schedule", "boolean"),
    ({"population_schedule": [(0, 5), (0, 6)]}, "population_schedule", "increasing"),
    ({"population_schedule": [(math.nan, 5)]}, "population_schedule", "finite"),
    ({"population_schedule": [(0, 1000)], "population_multiplier": 3}, "", "population_multiplier"),
    ({"pace_scale": 50}, "pace_scale", "outside 0.1 .. 2"),
    ({"pace_scale": 0.01}, "pace_scale", "outside"),
    ({"pace_scale": 0}, "pace_scale", "outside"),
    ({"pace_scale": math.inf}, "pace_scale", "finite"),
    ({"pace_scale": True}, "pace_scale", "boolean"),
    ({"pace_by_type": {"pedestrian": 114.0}}, "pace_by_type", "at most 12"),
    ({"pace_by_type": {"vehicle": 41}}, "pace_by_type", "at most 40"),
    ({"pace_by_type": {"rider": -1}}, "pace_by_type", "positive"),
    ({"pace_by_type": {"rider": "3"}}, "pace_by_type", "string"),
    ({"pace_by_type": {"bus": 3}}, "pace_by_type", "unknown agent type"),
    ({"pace_by_type": {True: 3}}, "pace_by_type", "unknown agent type"),
    ({"type_mix": [1, "a", 0]}, "type_mix", "string"),
    ({"type_mix": [0, 0, 0]}, "type_mix", "not all 0"),
    ({"type_mix": [1, 0]}, "type_mix", ""),
    ({"type_mix": {"car": 1}}, "type_mix", "unknown agent type"),
    ({"type_mix": [True, 0, 0]}, "type_mix", "boolean"),
    ({"group_size_probs": []}, "group_size_probs", ""),
    ({"group_size_probs": [-1, 2]}, "group_size_probs", "shares"),
    ({"meters_per_pixel": 1000}, "meters_per_pixel", "outside 0.001 .. 100"),
    ({"meters_per_pixel": 0.0001}, "meters_per_pixel", "outside"),
    ({"meters_per_pixel": "0.1"}, "meters_per_pixel", "string"),
    ({"meters_per_pixel": True}, "meters_per_pixel", "boolean"),
    ({"homography": [[1, 0, 0], [0, 1], [0, 0, 1]]}, "homography", ""),
    ({"homography": [[1, 0, 0], [0, 1, 0], [0, 0, "x"]]}, "homography", "string"),
    ({"homography": np.zeros((3, 3)).tolist()}, "homography", "invertible"),
    ({"seed": -1}, "seed", "greater than or equal"),
    ({"seed": True}, "seed", "boolean"),
    ({"seed": "1"}, "seed", "string"),
    ({"emitter_seed": 2**70}, "emitter_seed", "less than or equal"),
    ({"simulator_seed": 1.5}, "simulator_seed", ""),
    ({"spawn_region": [(0, 0), (1, 0), (1e300, 1)]}, "spawn_region", "beyond"),
    ({"spawn_region": [("a", "b"), ("c", "d"), ("e", "f")]}, "spawn_region", ""),
    ({"spawn_region": [(0, 0), (1, 0)]}, "spawn_region", "at least 3"),
    ({"destination_region": 5}, "destination_region", "region"),
    ({"agents": [{"pace": 1e9, "start_time": 0, "start": (0, 0), "end": (1, 0)}]}, "agents", "maximum"),
    ({"nonsense": 1}, "nonsense", "Extra"),
]


@pytest.mark.parametrize(("kw", "field", "msg"), CONTROLS_BAD)
def test_controls_refuses(kw: dict[str, Any], field: str, msg: str) -> None:
    with pytest.raises(FieldValidationError) as info:
        Controls(**kw)
    text = str(info.value)
    assert text.startswith("invalid controls (Controls): ") and "\n" not in text
    if field:
        assert f"field '{field}" in text, text
    if msg:
        import re

        assert re.search(msg, text), text


CONTROLS_GOOD: list[tuple[dict[str, Any], str, Any]] = [
    ({"population": np.int64(3)}, "population", 3),
    ({"population": 3.0}, "population", 3),
    ({"population": 2000}, "population", 2000),
    ({"population_multiplier": np.float32(1.5)}, "population_multiplier", 1.5),
    ({"pace_scale": 2.0}, "pace_scale", 2.0),
    ({"pace_scale": np.float64(0.1)}, "pace_scale", 0.1),
    ({"pace_by_type": {"1": 4, AgentType.VEHICLE: np.float32(8)}}, "pace_by_type",
     {AgentType.RIDER: 4.0, AgentType.VEHICLE: 8.0}),
    ({"type_mix": np.array([1, 1, 2])}, "type_mix", (0.25, 0.25, 0.5)),
    ({"population_schedule": [np.array([0, 5]), (np.int64(60), np.float32(30))]}, "population_schedule",
     ((0.0, 5.0), (60.0, 30.0))),
    ({"homography": np.eye(3).tolist()}, "homography", ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))),
    ({"meters_per_pixel": 0.001}, "meters_per_pixel", 0.001),
    ({"seed": 2**70}, "seed", 2**70),
    ({"emitter_seed": np.uint64(2**63)}, "emitter_seed", 2**63),
]


@pytest.mark.parametrize(("kw", "field", "want"), CONTROLS_GOOD)
def test_controls_accepts(kw: dict[str, Any], field: str, want: Any) -> None:
    got = getattr(Controls(**kw), field)
    assert got == (pytest.approx(want) if isinstance(want, float) or field == "type_mix" else want)


def test_controls_json_strings_refused() -> None:
    with pytest.raises(FieldValidationError, match=r"'population'.*string"):
        Controls.model_validate_json('{"population": "3"}')
    with pytest.raises(FieldValidationError, match=r"'population'.*boolean"):
        Controls.model_validate_json('{"population": true}')
    assert Controls.model_validate_json('{"population": 3}').population == 3


def test_population_limit_is_overridable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(P, "MAX_POPULATION", 10_000)
    assert Controls(population=5000).population == 5000


# ---------------------------------------------------------------- Region

@pytest.mark.parametrize(("value", "msg"), [
    ([], "empty"),
    ([[(0, 0), (1, 0), ("a", 1)]], "valid number"),
    ({"polygons": [[(0, 0), (1, 0), (1, 1)]], "colour": 1}, "Extra"),
    (np.zeros((3, 3), bool), "no pixel inside"),
    (np.full((3, 3), np.nan), "boolean or numeric"),
    ([(0, 0), (1, 0), (1, math.inf)], "finite"),
])
def test_region_refuses(value: Any, msg: str) -> None:
    with pytest.raises((FieldValidationError, ValueError), match=msg):
        Region.of(value)


def test_region_of_numpy_polygon() -> None:
    r = Region.of([np.array([0.0, 0.0], dtype=np.float32), (np.int64(4), 0.0), [4.0, np.float32(3.0)]])
    assert r.polygons == (((0.0, 0.0), (4.0, 0.0), (4.0, 3.0)),)
    assert r.contains([[3.0, 1.0], [0.0, 3.0]]).tolist() == [True, False]


# ---------------------------------------------------------------- Scene (constructors of scene.py)

@pytest.mark.parametrize(("build", "msg"), [
    (lambda: Scene(height=0, width=10), "height"),
    (lambda: Scene(height=True, width=10), "height"),
    (lambda: Scene(height=10, width=-3), "width"),
    (lambda: Scene(height=10, width=10, homography=np.zeros((3, 3))), "singular"),
    (lambda: Scene.from_walkable(np.ones(5, bool), meters_per_pixel=0.1), "2-D"),
    (lambda: Scene.from_walkable(np.ones((5, 5), bool), meters_per_pixel=0), "meters_per_pixel"),
    (lambda: Scene.from_walkable(np.ones((5, 5), bool), meters_per_pixel=math.nan), "meters_per_pixel"),
    (lambda: Scene.from_semantic(np.full((5, 5), 9), meters_per_pixel=0.1), "class"),
    (lambda: Scene.from_semantic(np.full((5, 5), 0.5), meters_per_pixel=0.1), "class"),
    (lambda: Scene.from_rgb(np.zeros((5, 5), np.uint8), meters_per_pixel=0.1), r"\(H, W, 3\)"),
])
def test_scene_constructors_refuse(build: Any, msg: str) -> None:
    with pytest.raises(SceneError, match=msg):
        build()


# ---------------------------------------------------------------- CrowdScenario

ARRAYS_BAD: list[tuple[dict[str, Any], type[Exception], str]] = [
    ({"agent_id": [2**70]}, DataFormatError, "row 0: agent id 1180591620717411303424 is outside the 64-bit"),
    ({"agent_id": np.array([2**64 - 1], dtype=np.uint64)}, DataFormatError, "outside the 64-bit"),
    ({"agent_id": [1.5]}, DataFormatError, "agent id must be an integer"),
    ({"agent_id": [math.nan]}, DataFormatError, "NaN or infinite"),
    ({"agent_id": ["x"]}, DataFormatError, "agent id is not a number"),
    ({"agent_id": [True]}, DataFormatError, "boolean"),
    ({"agent_id": [None]}, DataFormatError, "not a number"),
    ({"frame": [-1]}, DataFormatError, "frame index must be >= 0"),
    ({"frame": [2**63]}, DataFormatError, "outside the 64-bit"),
    ({"frame": [0.5]}, DataFormatError, "frame index must be an integer"),
    ({"x": [math.inf]}, DataFormatError, "NaN or infinite coordinate"),
    ({"x": [1e300]}, DataFormatError, "beyond"),
    ({"y": ["abc"]}, DataFormatError, "not a number"),
    ({"y": [True]}, DataFormatError, "not a number"),
    ({"x": [1.0, 2.0]}, ScenarioError, "column 'x' has 2 rows, expected 1"),
    ({"x": [[1.0], [2.0, 3.0]]}, ScenarioError, "column 'x' cannot be read"),
    ({"x": np.zeros((1, 2))}, ScenarioError, "1-D"),
    ({"agent_type": 7}, DataFormatError, "agent type must be 0"),
    ({"agent_type": [0, 1]}, ScenarioError, "agent_type"),
    ({"fps": "5"}, ScenarioError, "fps must be a positive number.*str"),
    ({"fps": True}, ScenarioError, "fps"),
    ({"fps": 0}, ScenarioError, "fps"),
    ({"fps": math.nan}, ScenarioError, "fps"),
    ({"fps": None}, ScenarioError, "fps"),
    ({"coords": "metres"}, ScenarioError, "coords"),
    ({"params": {5: AgentParams(**BASE)}}, ScenarioError, "no track rows"),
]


@pytest.mark.parametrize(("kw", "exc", "msg"), ARRAYS_BAD)
def test_from_arrays_refuses(kw: dict[str, Any], exc: type[Exception], msg: str) -> None:
    args: dict[str, Any] = {"agent_id": [1], "frame": [0], "x": [0.0], "y": [0.0], "fps": 5, **kw}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy warning on the way
        with pytest.raises(exc, match=msg):
            CrowdScenario.from_arrays(**args)


def test_from_arrays_exact_big_ids() -> None:
    s = CrowdScenario.from_arrays([2**62 + 1, -(2**63)], [0, 0], [0.0, 1.0], [0.0, 1.0], fps=np.int64(5))
    assert s.agent_ids.tolist() == [-(2**63), 2**62 + 1]
    assert s.fps == 5.0


@pytest.mark.parametrize(("columns", "msg"), [
    ([1, 2, 3], "mapping of column name"),
    ("agent_id,frame", "mapping"),
    (None, "mapping"),
    ({"agent_id": [1], "frame": [0], "x": [0.0]}, "missing required column 'y'"),
    ({"agent_id": [1, 1], "frame": [0, 1], "x": [0.0, 1], "y": [0.0, 1], "scene": ["a", "b"]}, "one scene"),
    ({"agent_id": [1, 1], "frame": [0, 0], "x": [0.0, 1], "y": [0.0, 1]}, "duplicate .* rows 0 and 1"),
])
def test_from_columns_refuses(columns: Any, msg: str) -> None:
    with pytest.raises(CrowdESError, match=msg):
        CrowdScenario.from_columns(columns, fps=5)


HEADER = "scene,agent_id,agent_type,frame,x,y\n"
GOOD = HEADER + "s,1,0,0,1.5,2.5\ns,1,0,1,1.75,2.5\ns,2,1,0,3.25,4.125\n"

CSV_BAD: list[tuple[str, int | None, str]] = [
    (GOOD[:-1], 4, "ends in the middle of a line"),
    (GOOD[:-3], 4, "truncated"),
    (GOOD[:-7], 4, "ends in the middle"),
    (GOOD[:-12], 4, "middle of a line"),
    (GOOD.replace("s,2,1,0,3.25,4.125", "s,2,1,0,3.25,"), 4, "not a number"),
    (GOOD.replace("s,2,1,0,3.25,4.125", "s,2,1,0,3.25"), 4, "expected 6 fields"),
    (GOOD.replace(",1.75,", ",abc,"), 3, "not a number"),
    (GOOD.replace("s,2,1,0", "s,2,1,-4"), 4, "frame index must be >= 0"),
    (GOOD.replace("s,2,1,0", f"s,{2**70},1,0"), 4, "outside the 64-bit integer range"),
    (GOOD.replace("s,2,1,0", "s,2,9,0"), 4, "agent type must be 0"),
    (GOOD.replace("s,2,1,0", "s,2,1,1e30"), 4, "outside the 64-bit|integer"),
    (GOOD.replace(",1.75,", ",nan,"), 3, "NaN or infinite"),
    (GOOD.replace(",1.75,", ",1e400,"), 3, "NaN or infinite"),
    (GOOD.replace(",1.75,", ",-3e8,"), 3, "beyond"),
    (GOOD.replace("agent_id", "agent"), 1, "missing required column"),
    (HEADER, 1, "no data rows"),
    ("", None, "empty file"),
    ("\n\n", None, "empty file"),
    (GOOD + "s,1\n", 5, "expected 6 fields"),
    (GOOD.replace("s,1,0,1", "s,1,0,0"), None, "duplicate .* lines 2 and 3"),
    (GOOD + "s,1,0,0,9,9\n", None, "duplicate .* lines 2 and 5"),
    (GOOD.replace("s,2,1,0", "t,2,1,0"), None, "one scenario must hold one scene"),
]


@pytest.mark.parametrize(("text", "line", "msg"), CSV_BAD)
def test_from_csv_refuses(tmp_path: Path, text: str, line: int | None, msg: str) -> None:
    p = tmp_path / "t.csv"
    p.write_bytes(text.encode("utf-8"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises((DataFormatError, ScenarioError), match=msg) as info:
            CrowdScenario.from_csv(p, fps=5)
    assert str(p) in str(info.value)
    if line is not None:
        assert isinstance(info.value, DataFormatError) and info.value.line == line, str(info.value)


@pytest.mark.parametrize(("fps", "coords"), [("5", "world"), (True, "world"), (-1, "world"), (5, "pixels")])
def test_from_csv_bad_arguments_before_reading(fps: Any, coords: Any) -> None:
    with pytest.raises(ScenarioError, match=r"fps|coords"):
        CrowdScenario.from_csv("/nonexistent/file.csv", fps=fps, coords=coords)


def test_from_csv_truncated_gzip_and_binary(tmp_path: Path) -> None:
    import gzip

    p = tmp_path / "t.csv.gz"
    p.write_bytes(gzip.compress(GOOD.encode())[:-10])
    with pytest.raises(DataFormatError, match="gzip"):
        CrowdScenario.from_csv(p, fps=5)
    q = tmp_path / "b.csv"
    q.write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(DataFormatError, match="UTF-8"):
        CrowdScenario.from_csv(q, fps=5)


def test_from_csv_valid_round_trip(tmp_path: Path) -> None:
    p = tmp_path / "ok.csv"
    p.write_text(GOOD, encoding="utf-8")
    s = CrowdScenario.from_csv(p, fps=np.float32(5))
    assert s.agent_ids.tolist() == [1, 2] and s.agent_type.tolist() == [0, 0, 1]
    assert s.x.tolist() == [1.5, 1.75, 3.25] and s.scene == "s"
    s.to_csv(tmp_path / "rt.csv")
    r = CrowdScenario.from_csv(tmp_path / "rt.csv", fps=5)
    assert r.x.tolist() == s.x.tolist() and r.frame.tolist() == s.frame.tolist()


def test_resample_refuses_a_huge_result_before_allocating() -> None:
    s = CrowdScenario.from_arrays([0, 0], [0, 10**12], [0.0, 1.0], [0.0, 1.0], fps=5)
    with pytest.raises(ScenarioError, match=r"above the limit.*agent 0"):
        s.resample(25)
    with pytest.raises(ScenarioError, match="fps"):
        s.resample("25")  # type: ignore[arg-type]
    small = CrowdScenario.from_arrays([0, 0], [0, 10], [0.0, 1.0], [0.0, 1.0], fps=5)
    with pytest.raises(ScenarioError, match="limit of 5 "):
        small.resample(25, max_rows=5)
    assert small.resample(np.int64(10)).frame.tolist() == list(range(21))


# ---------------------------------------------------------------- hypothesis: the parsers never raise anything else

CELL = st.one_of(
    st.integers(min_value=-(2**80), max_value=2**80), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=6), st.booleans(), st.none(),
)


@settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=300))
def test_from_csv_random_bytes(data: bytes) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "f.csv"
        p.write_bytes(data)
        _csv_is_error_or_valid(p)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.lists(st.lists(st.sampled_from(["1", "0", "-1", "2.5", "1e309", "x", "", " 3 ", "1e2",
                                          "99999999999999999999", "nan", '"', "4"]),
                         min_size=6, max_size=6), max_size=6),
       st.booleans())
def test_from_csv_random_cells(rows: list[list[str]], newline: bool) -> None:
    import tempfile

    text = HEADER + "\n".join(",".join(r) for r in rows) + ("\n" if newline else "")
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "f.csv"
        p.write_text(text, encoding="utf-8")
        _csv_is_error_or_valid(p)


def _csv_is_error_or_valid(p: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            s = CrowdScenario.from_csv(p, fps=5)
        except CrowdESError as exc:
            assert "\n" not in str(exc)
            return
    _assert_valid(s)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.integers(min_value=0, max_value=5).flatmap(
    lambda n: st.tuples(*(st.lists(CELL, min_size=n, max_size=n) for _ in range(5)))))
def test_from_columns_random_values(cols: tuple[list[Any], ...]) -> None:
    names = ("agent_id", "frame", "x", "y", "agent_type")
    columns = dict(zip(names, cols, strict=True))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            s = CrowdScenario.from_columns(columns, fps=5)
        except CrowdESError as exc:
            assert "\n" not in str(exc)
            return
    _assert_valid(s)
    assert s.n_rows == len(cols[0])


def _assert_valid(s: CrowdScenario) -> None:
    assert s.agent_id.dtype == np.int64 and s.frame.dtype == np.int64
    assert np.all(np.isfinite(s.x)) and np.all(np.isfinite(s.y))
    assert np.all(s.frame >= 0) and set(s.agent_type.tolist()) <= {0, 1, 2}
    starts, ends = s.agent_bounds
    assert starts.shape == ends.shape == (s.n_agents,)
    assert sum(t.frames.size for t in s.agents()) == s.n_rows


# ---------------------------------------------------------------- CrowdES.generate / rollout / stream arguments

@pytest.fixture(scope="module")
def model() -> Any:
    from crowdes import CrowdES

    return CrowdES.from_pretrained("default")


GEN_BAD: list[tuple[dict[str, Any], str]] = [
    ({"duration": True}, "duration must be a number of seconds, got True"),
    ({"duration": "10"}, "duration must be a number"),
    ({"duration": 0}, "duration"),
    ({"duration": -5}, "duration"),
    ({"duration": math.nan}, "duration"),
    ({"duration": 1e9}, "<= 86400"),
    ({"fps": "5"}, "fps must be a number"),
    ({"fps": False}, "fps"),
    ({"fps": 0}, "fps"),
    ({"fps": 1e9}, "output frames is above the limit"),
    ({"seed": True}, "seed must be an integer"),
    ({"seed": 1.5}, "seed"),
    ({"seed": "3"}, "seed"),
    ({"seed": -1}, "seed"),
    ({"min_distance": 50}, "min_distance .* <= 2"),
    ({"min_distance": "0.2"}, "min_distance must be a number"),
    ({"min_distance": True}, "min_distance"),
    ({"min_distance": -0.1}, "min_distance"),
    ({"meters_per_pixel": 1000}, "meters_per_pixel .* <= 100"),
    ({"meters_per_pixel": 0.0001}, "meters_per_pixel"),
    ({"controls": {"meters_per_pixel": 0.5}}, "would rescale the calibrated scene 'campus'"),
    ({"controls": {"homography": np.eye(3).tolist()}}, "Controls.homography"),
    ({"controls": {"population": "3"}}, "population"),
]


@pytest.mark.parametrize(("kw", "msg"), GEN_BAD)
def test_generate_refuses_arguments(model: Any, kw: dict[str, Any], msg: str) -> None:
    args: dict[str, Any] = {"duration": 2, "seed": 0, "progress": False, **kw}
    with pytest.raises(ValidationError, match=msg):
        model.generate("campus", **args)


def test_controls_calibration_refused_on_a_scene_object(model: Any) -> None:
    from crowdes.scenes import resolve_scene

    scene = resolve_scene("campus")
    with pytest.raises(ValidationError, match=r"Controls.meters_per_pixel"):
        model.stream(scene, {"meters_per_pixel": 0.5}, seed=0)
    with pytest.raises(ValidationError, match="seed"):
        model.stream(scene, seed=np.float64(1.0))


def test_generate_accepts_numpy_scalars(model: Any) -> None:
    a = model.generate("campus", duration=np.int64(2), seed=np.int64(3), fps=np.float32(5), progress=False,
                       min_distance=np.float64(0.2))
    b = model.generate("campus", duration=2, seed=3, fps=5, progress=False)
    assert a.fps == 5.0 and a.n_rows == b.n_rows
    assert np.array_equal(a.x, b.x) and np.array_equal(a.agent_id, b.agent_id)
