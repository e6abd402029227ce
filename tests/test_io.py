"""crowdes.io: track files with their metadata and params, agent-parameter files, and their bad twins."""

from __future__ import annotations

import gzip
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

import crowdes.io as cio
from crowdes.errors import DataFormatError, FieldValidationError, ValidationError
from crowdes.io import TrackMetadata
from crowdes.params import AgentParams, AgentType
from crowdes.scenario import CrowdScenario


def _params(aid: int, **kw: object) -> AgentParams:
    base: dict[str, object] = {"pace": 1.3 + aid / 7, "start_time": 0.1 * aid, "start": (aid * 0.3, -1.0 / 3),
                               "end": (10.0 + aid, 2.0 ** 0.5), "group_id": None if aid % 2 else aid}
    base.update(kw)
    return AgentParams(**base)  # type: ignore[arg-type]


def _scenario(coords: str = "world", fps: float = 2.5, with_params: bool = True) -> CrowdScenario:
    rng = np.random.default_rng(0)
    ids = np.repeat([0, 3, 7], [4, 3, 5])
    frames = np.concatenate([np.arange(4), np.arange(2, 5), np.arange(1, 6)])
    x, y = rng.normal(size=ids.size) * 3.0, rng.normal(size=ids.size) / 3.0
    types = np.repeat([0, 1, 2], [4, 3, 5])
    params = {0: _params(0), 3: _params(3, agent_type=AgentType.RIDER), 7: _params(7, agent_type=2, agent_id=7)}
    return CrowdScenario.from_arrays(ids, frames, x, y, agent_type=types, fps=fps, scene="zara1",
                                     coords=coords, params=params if with_params else None)  # type: ignore[arg-type]


def _same(a: CrowdScenario, b: CrowdScenario, params: bool = True) -> None:
    for name in ("agent_id", "agent_type", "frame", "x", "y"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert (a.fps, a.coords, a.scene) == (b.fps, b.coords, b.scene)
    if params:
        assert dict(a.params) == dict(b.params)


# ---------------------------------------------------------------- metadata
def test_metadata_units_follow_coords_and_must_agree() -> None:
    assert TrackMetadata(coords="world", fps=5).units == "m"
    assert TrackMetadata(coords="pixel", fps=25).units == "px"
    with pytest.raises(FieldValidationError, match="units"):
        TrackMetadata(coords="pixel", fps=25, units="m")


@pytest.mark.parametrize("bad", [{"fps": 0}, {"fps": -1}, {"fps": float("nan")}, {"fps": float("inf")},
                                 {"coords": "metres"}, {"extra": 1}, {"fps": "5"}])
def test_metadata_refuses_bad_fields(bad: dict[str, object]) -> None:
    kw: dict[str, object] = {"coords": "world", "fps": 5.0, **bad}
    with pytest.raises(FieldValidationError):
        TrackMetadata(**kw)  # type: ignore[arg-type]


def test_metadata_is_frozen() -> None:
    m = TrackMetadata(coords="world", fps=5)
    with pytest.raises(FieldValidationError):
        m.fps = 6  # type: ignore[misc]


# ---------------------------------------------------------------- CSV + sidecar
@pytest.mark.parametrize("name", ["t.csv", "t.csv.gz"])
@pytest.mark.parametrize("coords", ["world", "pixel"])
def test_csv_round_trip_keeps_params_and_metadata(tmp_path: Path, name: str, coords: str) -> None:
    sc = _scenario(coords)
    p = cio.write_tracks(sc, tmp_path / name, metadata=TrackMetadata(coords=coords, fps=2.5, scene="zara1",
                                                                      source="test"))  # type: ignore[arg-type]
    assert p == tmp_path / name and cio.sidecar_path(p).is_file()
    _same(cio.read_tracks(p), sc)
    meta = cio.read_metadata(p)
    assert meta is not None and (meta.fps, meta.coords, meta.source, meta.scene) == (2.5, coords, "test", "zara1")
    # the CSV itself keeps exactly the six columns
    text = gzip.decompress(p.read_bytes()).decode() if name.endswith(".gz") else p.read_text()
    assert text.splitlines()[0] == "scene,agent_id,agent_type,frame,x,y"


def test_scenario_save_load(tmp_path: Path) -> None:
    sc = _scenario()
    p = sc.save(tmp_path / "s.csv")
    _same(CrowdScenario.load(p), sc)
    _same(CrowdScenario.load(p, fps=2.5, coords="world"), sc)  # agreeing flags are fine


def test_csv_without_params_has_no_agents_key(tmp_path: Path) -> None:
    p = _scenario(with_params=False).save(tmp_path / "s.csv")
    assert "agents" not in json.loads(cio.sidecar_path(p).read_text())
    assert not CrowdScenario.load(p).params


@pytest.mark.parametrize(("flag", "value"), [("fps", 25.0), ("coords", "pixel")])
def test_csv_flag_contradicting_the_sidecar_is_an_error(tmp_path: Path, flag: str, value: object) -> None:
    p = _scenario().save(tmp_path / "s.csv")
    with pytest.raises(DataFormatError) as ei:
        cio.read_tracks(p, **{flag: value})  # type: ignore[arg-type]
    assert ei.value.column == flag and "s.csv" in str(ei.value) and "contradicts" in str(ei.value)
    assert str(value) in str(ei.value)


def test_plain_csv_needs_fps_and_warns_on_coords(tmp_path: Path) -> None:
    p = tmp_path / "plain.csv"
    _scenario().to_csv(p)
    with pytest.raises(DataFormatError, match="no frame rate") as ei:
        cio.read_tracks(p)
    assert ei.value.path == str(p)
    with pytest.warns(UserWarning, match="world metres"):
        sc = cio.read_tracks(p, fps=2.5)
    assert sc.coords == "world" and cio.read_metadata(p) is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert cio.read_tracks(p, fps=2.5, coords="pixel").coords == "pixel"


@pytest.mark.parametrize(("text", "key"), [
    ("{", None), ("[]", None), ('{"format": "other", "version": 1}', "format"),
    ('{"format": "crowdes-tracks", "version": 9, "coords": "world", "fps": 5}', "version"),
    ('{"format": "crowdes-tracks", "version": 1, "coords": "world", "fps": -5}', "fps"),
    ('{"format": "crowdes-tracks", "version": 1, "coords": "sky", "fps": 5}', "coords"),
    ('{"format": "crowdes-tracks", "version": 1, "fps": 5}', "coords"),
    ('{"format": "crowdes-tracks", "version": 1, "coords": "world", "fps": 5, "agents": []}', "agents"),
    ('{"format": "crowdes-tracks", "version": 1, "coords": "world", "fps": 5, "agents": {"x": {}}}', "agents"),
    ('{"format": "crowdes-tracks", "version": 1, "coords": "world", "fps": 5, "agents": {"0": {"pace": -1}}}',
     "agents.0.pace"),
])
def test_bad_sidecar_names_the_sidecar_and_key(tmp_path: Path, text: str, key: str | None) -> None:
    p = tmp_path / "s.csv"
    _scenario().to_csv(p)
    cio.sidecar_path(p).write_text(text)
    with pytest.raises(DataFormatError) as ei:
        cio.read_tracks(p)
    assert ei.value.path == str(cio.sidecar_path(p)) and ei.value.column == key


def test_sidecar_params_of_removed_agents_are_dropped_with_a_warning(tmp_path: Path) -> None:
    sc = _scenario()
    p = sc.save(tmp_path / "s.csv")
    lines = p.read_text().splitlines(keepends=True)
    p.write_text("".join(line for line in lines if not line.split(",")[1] == "7"))
    with pytest.warns(UserWarning, match="1 agent"):
        back = cio.read_tracks(p)
    assert set(back.params) == {0, 3}


def test_write_metadata_must_agree_with_the_tracks(tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match="fps"):
        cio.write_tracks(_scenario(), tmp_path / "s.csv", metadata=TrackMetadata(coords="world", fps=25))
    with pytest.raises(ValidationError, match="coords"):
        cio.write_tracks(_scenario(), tmp_path / "s.csv", metadata=TrackMetadata(coords="pixel", fps=2.5))


@pytest.mark.parametrize("name", ["t.xyz", "t", "t.csv.bz2"])
def test_unknown_suffix_and_format(tmp_path: Path, name: str) -> None:
    with pytest.raises(ValidationError, match="track format"):
        cio.write_tracks(_scenario(), tmp_path / name)
    with pytest.raises(ValidationError, match="unknown track format"):
        cio.write_tracks(_scenario(), tmp_path / "t.csv", fmt="nope")


def test_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(DataFormatError, match="no such file") as ei:
        cio.read_tracks(tmp_path / "none.csv", fps=5)
    assert ei.value.path == str(tmp_path / "none.csv")


def test_formats_table_lists_names_and_suffixes() -> None:
    assert "csv" in cio.FORMATS
    for name, f in cio.FORMATS.items():
        assert f.name == name and f.suffixes and f.description
        assert cio.format_of(f"x{f.suffixes[0]}") is f


# ---------------------------------------------------------------- agent parameter files
@pytest.mark.parametrize("as_mapping", [False, True])
def test_params_json_round_trip_is_exact(tmp_path: Path, as_mapping: bool) -> None:
    ps = [_params(i, agent_id=i, agent_type=i % 3) for i in range(5)]
    src = {p.agent_id: p for p in ps} if as_mapping else ps
    p = cio.save_params(src, tmp_path / "a.json")  # type: ignore[arg-type]
    doc = json.loads(p.read_text())
    assert (doc["format"], doc["version"], len(doc["agents"])) == ("crowdes-agents", 1, 5)
    assert cio.load_params(p) == ps


def test_params_mapping_fills_agent_id_from_key(tmp_path: Path) -> None:
    p = cio.save_params({4: _params(1)}, tmp_path / "a.json")
    assert cio.load_params(p)[0].agent_id == 4
    with pytest.raises(ValidationError, match="contradicts its key"):
        cio.save_params({4: _params(1, agent_id=5)}, tmp_path / "a.json")


def test_params_from_a_scenario(tmp_path: Path) -> None:
    sc = _scenario()
    back = cio.load_params(cio.save_params(sc.params, tmp_path / "a.json"))
    assert [p.agent_id for p in back] == [0, 3, 7]
    assert [p.model_copy(update={"agent_id": None}) for p in back[:2]] == [sc.params[0], sc.params[3]]


@pytest.mark.parametrize(("text", "key"), [
    ("not json", None), ('"a"', None), ('{"format": "crowdes-tracks", "version": 1}', "format"),
    ('{"format": "crowdes-agents", "version": 2, "agents": []}', "version"),
    ('{"format": "crowdes-agents", "version": 1}', "agents"),
    ('{"format": "crowdes-agents", "version": 1, "agents": [1]}', "agents[0]"),
    ('{"format": "crowdes-agents", "version": 1, "agents": [{"pace": 1}]}', "agents[0].start_time"),
    ('{"format": "crowdes-agents", "version": 1, "agents": [{"pace": 1, "start_time": 0, "start": [0, 0], '
     '"end": [1, "x"]}]}', "agents[0].end.1"),
    ('{"format": "crowdes-agents", "version": 1, "agents": [{"pace": 99, "start_time": 0, "start": [0, 0], '
     '"end": [1, 1]}]}', "agents[0]"),
])
def test_bad_params_json_names_file_and_field(tmp_path: Path, text: str, key: str | None) -> None:
    p = tmp_path / "a.json"
    p.write_text(text)
    with pytest.raises(DataFormatError) as ei:
        cio.load_params(p)
    assert ei.value.path == str(p) and ei.value.column == key


@pytest.mark.parametrize("bad", [[1], "abc", {1: "x"}, 5])
def test_save_params_refuses_non_params(tmp_path: Path, bad: object) -> None:
    with pytest.raises(ValidationError, match="AgentParams"):
        cio.save_params(bad, tmp_path / "a.json")  # type: ignore[arg-type]


def test_params_suffix_is_checked(tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match=r"\.json or \.parquet"):
        cio.save_params([], tmp_path / "a.yaml")
    (tmp_path / "a.yaml").write_text("[]")
    with pytest.raises(ValidationError, match=r"\.json or \.parquet"):
        cio.load_params(tmp_path / "a.yaml")
