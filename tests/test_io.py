"""crowdes.io: track files with their metadata and params, agent-parameter files, and their bad twins."""

from __future__ import annotations

import gzip
import importlib
import json
import os
import sqlite3
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import crowdes.io as cio
from crowdes.errors import (
    CrowdESError,
    DataFormatError,
    FieldValidationError,
    ScenarioError,
    ValidationError,
)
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


# ---------------------------------------------------------------- every format
def _need(module: str) -> object:
    """The optional package, skipped when missing -- except in CI, which installs the io extra."""
    if os.environ.get("CI"):
        return importlib.import_module(module)
    return pytest.importorskip(module)


# name -> (needs, keeps agent types, keeps params, keeps scene, keeps pixel coords)
FULL = {"t.csv": (None, True, True, True, True), "t.csv.gz": (None, True, True, True, True),
        "t.parquet": ("pyarrow", True, True, True, True), "t.sqlite": (None, True, True, True, False),
        "t.txt": (None, True, True, True, False), "t.ethucy.txt": (None, False, False, False, False)}


@pytest.mark.parametrize("name", sorted(FULL))
def test_every_format_round_trips(tmp_path: Path, name: str) -> None:
    need, types, params, scene, _ = FULL[name]
    if need:
        _need(need)
    sc = _scenario()
    p = sc.save(tmp_path / name)
    back = CrowdScenario.load(p, **({"fps": 2.5} if "ethucy" in name else {}))
    for col in ("agent_id", "frame", "x", "y"):
        np.testing.assert_array_equal(getattr(back, col), getattr(sc, col), err_msg=col)  # exact floats
    np.testing.assert_array_equal(back.agent_type, sc.agent_type if types else 0)
    assert back.fps == 2.5 and back.coords == "world"
    assert dict(back.params) == (dict(sc.params) if params else {})
    assert back.scene == ("zara1" if scene else None)
    meta = cio.read_metadata(p)
    if "ethucy" in name:
        assert meta is None
    else:
        assert meta is not None and meta.fps == 2.5 and meta.coords == "world"


@pytest.mark.parametrize("name", sorted(n for n, v in FULL.items() if not v[4]))
def test_metre_only_formats_refuse_pixel_tracks(tmp_path: Path, name: str) -> None:
    with pytest.raises(ValidationError, match="world metres"):
        _scenario("pixel").save(tmp_path / name)


def test_parquet_pixel_round_trip_and_plain_parquet(tmp_path: Path) -> None:
    pa = _need("pyarrow")
    pq = importlib.import_module("pyarrow.parquet")
    sc = _scenario("pixel", fps=25.0)
    _same(CrowdScenario.load(sc.save(tmp_path / "t.parquet")), sc)
    plain = tmp_path / "plain.parquet"  # written by someone else: no metadata
    pq.write_table(pa.table({"agent_id": [1, 1], "frame": [0, 1], "x": [0.0, 1.0], "y": [0.0, 0.5]}), plain)
    with pytest.raises(DataFormatError, match="no frame rate"):
        cio.read_tracks(plain)
    with pytest.warns(UserWarning, match="world metres"):
        assert cio.read_tracks(plain, fps=10).n_rows == 2
    with pytest.raises(DataFormatError, match="contradicts") as ei:
        cio.read_tracks(tmp_path / "t.parquet", coords="world")
    assert ei.value.column == "coords" and "t.parquet" in str(ei.value)


@pytest.mark.parametrize("keep", [0, 10, 200, -8])
def test_truncated_parquet_is_one_error_naming_the_file(tmp_path: Path, keep: int) -> None:
    _need("pyarrow")
    p = _scenario().save(tmp_path / "t.parquet")
    data = p.read_bytes()
    bad = tmp_path / "cut.parquet"
    bad.write_bytes(data[:keep])
    for read in (cio.read_tracks, cio.read_metadata, cio.load_params):
        with pytest.raises(DataFormatError, match="Parquet") as ei:
            read(bad)  # type: ignore[operator]
        assert ei.value.path == str(bad)


def test_parquet_params_round_trip_and_bad_rows(tmp_path: Path) -> None:
    pa = _need("pyarrow")
    pq = importlib.import_module("pyarrow.parquet")
    ps = [_params(i, agent_id=i if i % 2 else None, agent_type=i % 3) for i in range(6)]
    assert cio.load_params(cio.save_params(ps, tmp_path / "a.parquet")) == ps
    bad = tmp_path / "bad.parquet"
    pq.write_table(pa.table({"pace": [1.0, -1.0], "start_time": [0.0, 0.0], "start_x": [0.0, 0.0],
                             "start_y": [0.0, 0.0], "end_x": [1.0, 1.0], "end_y": [1.0, 1.0]}), bad)
    with pytest.raises(DataFormatError, match="row 1") as ei:
        cio.load_params(bad)
    assert ei.value.column == "pace" and ei.value.path == str(bad)
    pq.write_table(pa.table({"x": [1.0]}), bad)
    with pytest.raises(DataFormatError, match="not an agents table"):
        cio.load_params(bad)


def test_missing_pyarrow_is_one_line_naming_the_extra(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    real = builtins.__import__

    def fake(name: str, *a: object, **k: object) -> object:
        if name.startswith("pyarrow"):
            raise ImportError("no pyarrow")
        return real(name, *a, **k)  # type: ignore[arg-type]

    monkeypatch.setattr(builtins, "__import__", fake)
    for mod in [m for m in sys.modules if m.startswith("pyarrow")]:
        monkeypatch.delitem(sys.modules, mod)
    with pytest.raises(ImportError, match=r'pip install "crowdes\[io\]"') as ei:
        _scenario().save(tmp_path / "t.parquet")
    assert isinstance(ei.value, CrowdESError) and "\n" not in str(ei.value)
    # the CSV reader's fast path falls back to numpy without pyarrow: same result
    p = _scenario().save(tmp_path / "t.csv")
    _same(cio.read_tracks(p), _scenario())


# ---------------------------------------------------------------- JuPedSim SQLite
def test_sqlite_without_the_tables_is_one_error(tmp_path: Path) -> None:
    p = tmp_path / "e.sqlite"
    con = sqlite3.connect(p)
    con.execute("CREATE TABLE foo(a)")
    con.commit()
    con.close()
    for read in (cio.read_tracks, cio.read_metadata):
        with pytest.raises(DataFormatError, match="no table trajectory_data") as ei:
            read(p)  # type: ignore[operator]
        assert ei.value.path == str(p)
    q = tmp_path / "junk.sqlite"
    q.write_bytes(b"not a database at all" * 10)
    with pytest.raises(DataFormatError, match="SQLite") as ei:
        cio.read_tracks(q)
    assert ei.value.path == str(q)


def test_sqlite_schema_is_jupedsim_v2(tmp_path: Path) -> None:
    p = _scenario().save(tmp_path / "t.sqlite")
    con = sqlite3.connect(p)
    cols = {t: [r[1] for r in con.execute(f"PRAGMA table_info({t})")]
            for t in ("trajectory_data", "metadata", "geometry", "frame_data")}
    meta = dict(con.execute("SELECT key, value FROM metadata").fetchall())
    nframes = con.execute("SELECT count(*) FROM frame_data").fetchone()[0]
    hashes = {r[0] for r in con.execute("SELECT geometry_hash FROM frame_data")}
    ghash = con.execute("SELECT hash FROM geometry").fetchall()
    ori = np.array(con.execute("SELECT ori_x, ori_y FROM trajectory_data").fetchall())
    con.close()
    assert cols == {"trajectory_data": ["frame", "id", "pos_x", "pos_y", "ori_x", "ori_y"],
                    "metadata": ["key", "value"], "geometry": ["hash", "wkt"], "frame_data": ["frame", "geometry_hash"]}
    assert meta["version"] == "2" and float(meta["fps"]) == 2.5
    assert nframes == 6 and hashes == {ghash[0][0]} and len(ghash) == 1
    np.testing.assert_allclose(np.hypot(ori[:, 0], ori[:, 1]), 1.0)


@pytest.mark.parametrize(("flag", "value"), [("fps", 7.0), ("coords", "pixel")])
def test_sqlite_flag_contradicting_the_file(tmp_path: Path, flag: str, value: object) -> None:
    p = _scenario().save(tmp_path / "t.sqlite")
    with pytest.raises(DataFormatError, match="contradicts") as ei:
        cio.read_tracks(p, **{flag: value})  # type: ignore[arg-type]
    assert ei.value.column == flag


def test_walkable_area_default_and_given(tmp_path: Path) -> None:
    shapely = pytest.importorskip("shapely")
    sc = _scenario(with_params=False)
    p = sc.save(tmp_path / "t.sqlite")
    wkt = sqlite3.connect(p).execute("SELECT wkt FROM geometry").fetchone()[0]
    x0, y0, x1, y1 = shapely.from_wkt(wkt).bounds
    assert (x0, x1, y0, y1) == pytest.approx((sc.x.min() - 1, sc.x.max() + 1, sc.y.min() - 1, sc.y.max() + 1))
    square = shapely.Polygon([(-50, -50), (50, -50), (50, 50), (-50, 50)])
    p2 = sc.save(tmp_path / "t2.sqlite", walkable=square)
    got = shapely.from_wkt(sqlite3.connect(p2).execute("SELECT wkt FROM geometry").fetchone()[0])
    assert got.equals(square)
    with pytest.raises(ValidationError, match="walkable"):
        sc.save(tmp_path / "t3.sqlite", walkable=42)


def test_pedpy_reads_our_sqlite_and_text(tmp_path: Path) -> None:
    pedpy = _need("pedpy")
    sc = _scenario()
    p = sc.save(tmp_path / "t.sqlite")
    traj = pedpy.load_trajectory_from_jupedsim_sqlite(trajectory_file=p)  # type: ignore[attr-defined]
    area = pedpy.load_walkable_area_from_jupedsim_sqlite(trajectory_file=p)  # type: ignore[attr-defined]
    df = traj.data.sort_values(["id", "frame"])
    assert traj.frame_rate == 2.5 and len(df) == sc.n_rows
    np.testing.assert_array_equal(df["id"].to_numpy(), sc.agent_id)
    np.testing.assert_array_equal(df["x"].to_numpy(), sc.x)
    assert area.polygon.covers(importlib.import_module("shapely").points(sc.xy)).all()
    t = pedpy.load_trajectory_from_txt(trajectory_file=sc.save(tmp_path / "t.txt"))  # type: ignore[attr-defined]
    d2 = t.data.sort_values(["id", "frame"])
    assert t.frame_rate == 2.5
    np.testing.assert_array_equal(d2["y"].to_numpy(), sc.y)


def test_a_jupedsim_simulation_reads_back(tmp_path: Path) -> None:
    jps = _need("jupedsim")
    shapely = importlib.import_module("shapely")
    out = tmp_path / "jps.sqlite"
    writer = jps.SqliteTrajectoryWriter(output_file=out, every_nth_frame=5)  # type: ignore[attr-defined]
    sim = jps.Simulation(model=jps.CollisionFreeSpeedModel(),  # type: ignore[attr-defined]
                         geometry=shapely.Polygon([(0, 0), (10, 0), (10, 10), (0, 10)]), trajectory_writer=writer)
    exit_id = sim.add_exit_stage([(9, 4), (10, 4), (10, 6), (9, 6)])
    journey = sim.add_journey(jps.JourneyDescription([exit_id]))  # type: ignore[attr-defined]
    for pos in [(1, 5), (1, 3), (2, 7)]:
        sim.add_agent(jps.CollisionFreeSpeedModelAgentParameters(  # type: ignore[attr-defined]
            journey_id=journey, stage_id=exit_id, position=pos))
    while sim.agent_count() > 0 and sim.iteration_count() < 3000:
        sim.iterate()
    writer.close()
    sc = CrowdScenario.load(out)
    assert sc.n_agents == 3 and sc.fps == pytest.approx(20.0) and sc.coords == "world"
    first = sc.xy[sc.agent_bounds[0]]
    assert {tuple(np.round(r, 6)) for r in first.tolist()} == {(1.0, 5.0), (1.0, 3.0), (2.0, 7.0)}
    assert sc.x.max() <= 10.0
    back = CrowdScenario.load(sc.save(tmp_path / "again.sqlite"))
    _same(back, sc, params=False)


# ---------------------------------------------------------------- text formats
def test_pedpy_text_layout_and_centimetres(tmp_path: Path) -> None:
    p = _scenario().save(tmp_path / "t.txt")
    lines = p.read_text().splitlines()
    assert "# framerate: 2.5" in lines and "# id frame x/m y/m" in lines
    row = next(line for line in lines if not line.startswith("#")).split()
    assert len(row) == 4 and row[:2] == ["0", "0"]
    cm = tmp_path / "cm.txt"
    cm.write_text("# framerate: 16\n# id frame x/cm y/cm z/cm\n1 0 100 250 170\n1 1 110 250 170\n")
    sc = cio.read_tracks(cm)
    assert sc.fps == 16 and sc.x.tolist() == [1.0, 1.1] and sc.y.tolist() == [2.5, 2.5]
    with pytest.raises(DataFormatError, match="contradicts"):
        cio.read_tracks(cm, fps=25)


def test_ethucy_layout(tmp_path: Path) -> None:
    p = _scenario().save(tmp_path / "t.ethucy.txt")
    first = p.read_text().splitlines()[0].split("\t")
    assert first[:2] == ["0", "0"] and len(first) == 4
    sgan = tmp_path / "biwi.ethucy.txt"
    sgan.write_text("780.0\t1.0\t8.46\t3.59\n790.0\t1.0\t9.57\t3.79\n790.0\t2.0\t1.5\t2.0\n")
    with pytest.raises(DataFormatError, match="no frame rate"):
        cio.read_tracks(sgan)
    sc = cio.read_tracks(sgan, fps=25)
    assert sc.frame.tolist() == [780, 790, 790] and sc.agent_ids.tolist() == [1, 2]
    assert cio.read_tracks(tmp_path / "biwi.ethucy.txt", fmt="ethucy", fps=25).n_rows == 3
    assert cio.read_tracks(sgan.rename(tmp_path / "biwi.data"), fmt="ethucy", fps=25).n_rows == 3


@pytest.mark.parametrize(("text", "line", "column"), [
    ("1 0 x 2\n", 1, "x"), ("# framerate: 5\n1 0 1 2\n1 1.5 1 2\n", 3, "frame"), ("1 0 1\n", 1, None),
    ("1 0 1 2\n1 0 1 2\n", None, None), ("1 0 nan 2\n", None, None), ("a 0 1 2\n", 1, "id"),
])
def test_bad_text_names_file_and_line(tmp_path: Path, text: str, line: int | None, column: str | None) -> None:
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(DataFormatError) as ei:
        cio.read_tracks(p, fps=5, coords="world")
    assert str(p) in str(ei.value) and ei.value.line == line and (column is None or ei.value.column == column)


# ---------------------------------------------------------------- pandas
def test_pandas_round_trip(tmp_path: Path) -> None:
    pd = _need("pandas")
    sc = _scenario("pixel")
    df = sc.to_pandas()
    assert list(df.columns) == ["scene", "agent_id", "agent_type", "frame", "x", "y"] and len(df) == sc.n_rows
    _same(CrowdScenario.from_pandas(df, params=dict(sc.params)), sc)
    with pytest.raises(ScenarioError, match="contradicts"):
        CrowdScenario.from_pandas(df, coords="world")
    plain = pd.DataFrame({"agent_id": [2, 1], "frame": [0, 0], "x": [1.0, 2.0], "y": [0.0, 0.0]})  # type: ignore[attr-defined]
    with pytest.raises(ScenarioError, match="fps is required"):
        CrowdScenario.from_pandas(plain)
    assert CrowdScenario.from_pandas(plain, fps=5).agent_ids.tolist() == [1, 2]
    with pytest.raises(ScenarioError, match="DataFrame"):
        CrowdScenario.from_pandas({"agent_id": [1]}, fps=5)
    # pandas reads our CSV as it is
    p = sc.save(tmp_path / "t.csv")
    assert pd.read_csv(p).shape == (sc.n_rows, 6)  # type: ignore[attr-defined]


# ---------------------------------------------------------------- from_csv fast path == strict path
_CELLS = st.sampled_from(["0", "1", "7", "-1", "2.5", "1e3", " 3", "3 ", "+4", "0.1", "1_0", "nan", "inf", "",
                          "x", "1e400", "9223372036854775808", "00", "3.0", "-0", "1.", ".5", "zara1", "é"])


@settings(max_examples=150, deadline=None, derandomize=True)
@given(rows=st.lists(st.tuples(_CELLS, _CELLS, _CELLS, _CELLS, _CELLS), min_size=1, max_size=5),
       header=st.sampled_from(["agent_id,agent_type,frame,x,y", "scene,agent_id,frame,x,y",
                               "agent_id,frame,x,y,extra", " agent_id , frame,x,y,agent_type"]))
def test_fast_csv_path_equals_the_strict_path(rows: list[tuple[str, ...]], header: str) -> None:
    import tempfile

    import crowdes.scenario._scenario as scen

    text = header + "\n" + "".join(",".join(r) + "\n" for r in rows)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "f.csv"
        p.write_text(text, encoding="utf-8")
        outcomes = []
        for fast in (True, False):
            orig = scen.fast_or_none
            if not fast:
                scen.fast_or_none = lambda *a: None  # type: ignore[assignment]
            try:
                s = CrowdScenario.from_csv(p, fps=5)
                outcomes.append(("ok", s.scene, *(getattr(s, c).tolist() for c in ("agent_id", "agent_type",
                                                                                     "frame", "x", "y"))))
            except CrowdESError as exc:
                outcomes.append((type(exc).__name__, str(exc)))
            finally:
                scen.fast_or_none = orig
    assert outcomes[0] == outcomes[1]


def test_big_csv_fast_path_matches_strict(tmp_path: Path) -> None:
    import crowdes.scenario._scenario as scen

    rng = np.random.default_rng(1)
    n = 20000
    sc = CrowdScenario.from_arrays(np.repeat(np.arange(200), 100), np.tile(np.arange(100), 200),
                                   rng.normal(size=n) * 30, rng.normal(size=n) * 30, fps=5, scene="campus")
    p = tmp_path / "big.csv"
    sc.to_csv(p)
    fast = CrowdScenario.from_csv(p, fps=5)
    orig = scen.fast_or_none
    scen.fast_or_none = lambda *a: None  # type: ignore[assignment]
    try:
        strict = CrowdScenario.from_csv(p, fps=5)
    finally:
        scen.fast_or_none = orig
    _same(fast, strict, params=False)
    _same(fast, sc, params=False)


# ---------------------------------------------------------------- crowdes convert
def _cli(*args: str) -> tuple[int, str]:
    import contextlib
    import io as _io

    from crowdes.cli import main

    err = _io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(list(args))
    return rc, err.getvalue()


def test_convert_between_formats(tmp_path: Path) -> None:
    sc = _scenario()
    src = sc.save(tmp_path / "in.csv")
    rc, err = _cli("convert", str(src), str(tmp_path / "out.sqlite"))
    assert rc == 0, err
    back = CrowdScenario.load(tmp_path / "out.sqlite")
    _same(back, sc)
    meta = cio.read_metadata(tmp_path / "out.sqlite")
    assert meta is not None and meta.source == "crowdes convert"
    rc, err = _cli("convert", str(tmp_path / "out.sqlite"), str(tmp_path / "x.data"), "--to", "pedpy")
    assert rc == 0, err
    _same(cio.read_tracks(tmp_path / "x.data", fmt="pedpy"), sc)


@pytest.mark.parametrize(("args", "msg"), [
    (["--fps", "9"], "contradicts"), (["--coords", "pixel"], "contradicts"),
])
def test_convert_bad_flag_is_one_error_line(tmp_path: Path, args: list[str], msg: str) -> None:
    src = _scenario().save(tmp_path / "in.csv")
    rc, err = _cli("convert", str(src), str(tmp_path / "o.csv"), *args)
    assert rc == 2 and err.count("\n") == 1 and err.startswith("crowdes: error: ") and msg in err
    assert "in.csv" in err


def test_convert_bad_inputs_are_one_error_line(tmp_path: Path) -> None:
    src = _scenario().save(tmp_path / "in.csv")
    cases = [
        ([str(tmp_path / "none.csv"), str(tmp_path / "o.csv")], "no such file"),
        ([str(src), str(tmp_path / "o.xyz")], "track format"),
        ([str(src), str(src)], "same file"),
        ([str(src), str(tmp_path / "nodir" / "o.csv")], "does not exist"),
    ]
    e = tmp_path / "e.sqlite"
    sqlite3.connect(e).execute("CREATE TABLE foo(a)")
    cases.append(([str(e), str(tmp_path / "o.csv")], "no table trajectory_data"))
    plain = tmp_path / "plain.csv"
    _scenario().to_csv(plain)
    cases.append(([str(plain), str(tmp_path / "o.csv")], "no frame rate"))
    pix = _scenario("pixel").save(tmp_path / "pix.csv")
    cases.append(([str(pix), str(tmp_path / "o.sqlite")], "give --scene"))
    for args, msg in cases:
        rc, err = _cli("convert", *args)
        assert rc == 2 and err.startswith("crowdes: error: ") and msg in err, (args, err)
        assert err.strip().count("\n") == 0, err


_CORRUPT = {"empty": lambda b: b"", "half": lambda b: b[: len(b) // 2], "garbage": lambda b: bytes(range(256)) * 3,
            "nul": lambda b: b"\0" * 64, "flipped": lambda b: b[:16] + bytes(x ^ 0xFF for x in b[16:80]) + b[80:96],
            "text": lambda b: b"hello\nworld\n"}


@pytest.mark.parametrize("corrupt", sorted(_CORRUPT))
@pytest.mark.parametrize("name", ["t.csv", "t.csv.gz", "t.parquet", "t.sqlite", "t.txt", "t.ethucy.txt"])
def test_corrupt_files_are_one_data_format_error(tmp_path: Path, name: str, corrupt: str) -> None:
    if name.endswith(".parquet"):
        _need("pyarrow")
    p = _scenario().save(tmp_path / name)
    p.write_bytes(_CORRUPT[corrupt](p.read_bytes()))
    try:
        sc = cio.read_tracks(p, **({"fps": 2.5} if "ethucy" in name else {}))
    except DataFormatError as exc:
        assert str(p) in str(exc) and "\n" not in str(exc)
    else:  # a cut that happens to leave a valid file must read as a valid scenario
        assert corrupt in ("half", "flipped") and isinstance(sc, CrowdScenario)
