"""SDD, GCS and Edinburgh readers and their splits (real data from ../shared/data)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from crowdes.datasets import benchmark_split, load
from crowdes.datasets._edinburgh import read_edinburgh_tracks, resample_track
from crowdes.datasets._gcs import GCS_MAX_SPEED, read_gcs_file
from crowdes.datasets._sdd import SDD_TEST, read_sdd_annotations
from crowdes.datasets._stats import agent_mean_speeds
from crowdes.errors import DataFormatError, DatasetError
from crowdes.params import AgentType
from crowdes.scene import SemanticClass, apply_homography

# ------------------------------------------------------------------- SDD
# tracks per type by the label on the first row (data README tables)
SDD_TYPES = {
    "hyang_8": (10, 4, 0),        # Ped 10, Biker 3, Skater 1
    "nexus_5": (16, 2, 27),       # Car 25, Ped 16, Bus 2, Biker 1, Skater 1
    "deathCircle_2": (17, 14, 4),  # Ped 17, Biker 14, Cart 4
    "gates_8": (46, 27, 8),       # Ped 46, Biker 26, Car 5, Bus 2, Cart 1, Skater 1
}


@pytest.mark.parametrize("name", sorted(SDD_TYPES))
def test_sdd_type_mapping(data_dir: Path, name: str) -> None:
    rec = load(name, data_dir)
    starts, _ = rec.tracks.agent_bounds
    original = rec.tracks.agent_ids % 100000  # later parts of split tracks: id + 100000 k
    first_type = {}
    for tid, t in zip(original.tolist(), rec.tracks.agent_type[starts].tolist(), strict=True):
        assert first_type.setdefault(tid, t) == t  # a track keeps its type across parts
    counts = np.bincount(list(first_type.values()), minlength=3)
    assert tuple(counts.tolist()) == SDD_TYPES[name]
    assert rec.native_fps == 30.0 and rec.dataset == "sdd"


def test_sdd_box_centres_scale_and_lost_rows(data_dir: Path) -> None:
    rec = load("hyang_8", data_dir)
    folder = data_dir / "sdd/annotations/hyang/video8"
    tid, frame, centre, lost, _ = read_sdd_annotations(folder / "annotations.txt")
    scale = rec.scene.homography[0, 0]
    assert scale == pytest.approx(0.0355, rel=0.2)  # estimated_scales.yaml, hyang video8
    np.testing.assert_allclose(rec.scene.homography, np.diag([scale, scale, 1.0]))
    px = rec.tracks_to_pixels()
    key = {(a, f): i for i, (a, f) in enumerate(zip(px.agent_id.tolist(), px.frame.tolist(), strict=True))}
    vis = np.flatnonzero(lost == 0)
    rows = [key[(int(tid[i]) % 100000, int(frame[i]) - rec.frame_offset)] for i in vis[:: 97]
            if (int(tid[i]), int(frame[i]) - rec.frame_offset) in key]
    assert len(rows) > 20
    idx = [i for i in vis[:: 97] if (int(tid[i]), int(frame[i]) - rec.frame_offset) in key]
    np.testing.assert_allclose(px.xy[rows], centre[idx], atol=1e-6)
    # frames where a track was lost carry no row (no interpolation across long gaps)
    lost_keys = {(int(tid[i]), int(frame[i]) - rec.frame_offset) for i in np.flatnonzero(lost == 1)}
    assert lost_keys and not lost_keys & set(key)


def test_sdd_ynet_classes_follow_agent_types(data_dir: Path) -> None:
    rec = load("deathCircle_4", data_dir)
    assert rec.scene.semantics_known and "ynet" in rec.map_source.lower()
    px = rec.tracks_to_pixels()
    col = np.clip(np.rint(px.x).astype(int), 0, rec.scene.width - 1)
    row = np.clip(np.rint(px.y).astype(int), 0, rec.scene.height - 1)
    cls = rec.scene.semantic[row, col]
    veh = px.agent_type == AgentType.VEHICLE
    ped = px.agent_type == AgentType.PEDESTRIAN
    assert (cls[veh] == SemanticClass.ROAD).mean() > 0.8
    assert (cls[ped] == SemanticClass.ROAD).mean() < (cls[veh] == SemanticClass.ROAD).mean()
    assert set(np.unique(rec.scene.semantic)) <= {0, 3, 4, 5, 6}


def test_sdd_luna_map_when_no_ynet_mask(data_dir: Path) -> None:
    rec = load("hyang_12", data_dir)
    assert not rec.scene.semantics_known and "segmentation.jpg" in rec.map_source
    assert rec.scene.is_walkable(rec.tracks.xy).mean() > 0.95


def test_sdd_split(data_dir: Path) -> None:
    s = benchmark_split("sdd", data_dir)
    assert s.test_names == ("gates_2", "hyang_8", "little_0", "nexus_5",
                            "quad_0", "quad_1", "quad_2", "quad_3")
    missing_test = {m[5:] for m in s.missing if m.startswith("test:")}
    assert missing_test == set(SDD_TEST) - set(s.test_names) and len(missing_test) == 9
    assert len(s.train) == 15 and not set(s.train_names) & set(SDD_TEST)
    assert "train:bookstore_0" in s.missing


def test_sdd_malformed_lines(tmp_path: Path) -> None:
    p = tmp_path / "annotations.txt"
    p.write_text('0 1 2 3 4 0 0 0 0 "Pedestrian"\n0 1 2 3 4 1 0 0 0 "Unicorn"\n', encoding="utf-8")
    with pytest.raises(DataFormatError) as ei:
        read_sdd_annotations(p)
    assert (ei.value.line, ei.value.column, ei.value.value) == (2, "label", '"Unicorn"')
    p.write_text('0 1 2 3 4 0 0 0 0 "Biker"\n0 1 2 x 4 1 0 0 0 "Biker"\n', encoding="utf-8")
    with pytest.raises(DataFormatError) as ei:
        read_sdd_annotations(p)
    assert (ei.value.line, ei.value.column) == (2, "xmax")
    p.write_text('0 1 2 3 4 0 0 0 "Biker"\n', encoding="utf-8")
    with pytest.raises(DataFormatError, match=r"line 1.*10 fields"):
        read_sdd_annotations(p)


def test_sdd_missing_video_names_download(data_dir: Path) -> None:
    with pytest.raises(DatasetError, match=r"coupa/video0/annotations.txt.*cvgl.stanford.edu"):
        load("coupa_0", data_dir)


# ------------------------------------------------------------------- GCS
@pytest.fixture(scope="module")
def gcs(data_dir: Path):  # type: ignore[no-untyped-def]
    return load("gcs", data_dir)


def test_gcs_reader(gcs, data_dir: Path) -> None:  # type: ignore[no-untyped-def]
    assert gcs.native_fps == 25.0 and gcs.tracks.n_frames == 120001
    assert (gcs.scene.width, gcs.scene.height) == (1920, 1080)
    files = 12684
    assert gcs.tracks.n_agents > files  # tracks split at gaps and jumps
    assert len(np.unique(gcs.tracks.agent_ids // 1000)) == files
    fr, px = read_gcs_file(data_dir / "gcs/Annotation/000001.txt")
    h = np.asarray(json.loads((data_dir / "gcs/H.json").read_text())["homog"])
    a = gcs.tracks.agent_id == 1000
    got = gcs.tracks.xy[a][fr[: 5] - fr[0]] if fr[0] == gcs.tracks.frame[a][0] else None
    assert got is not None
    # OpenTraj convention: H.json on (row, col, 1), then x 0.8
    np.testing.assert_allclose(got, 0.8 * apply_homography(h, px[:5, ::-1]), rtol=1e-9)
    speeds = agent_mean_speeds(gcs.tracks)
    assert 0.8 < np.median(speeds) < 1.6
    step = np.hypot(np.diff(gcs.tracks.x), np.diff(gcs.tracks.y)) * 25
    same = np.diff(gcs.tracks.agent_id) == 0
    # jumps are cut between annotations (every 20 frames); interpolation in
    # pixels under the perspective H lets single frames exceed the bound a little
    assert step[same].max() <= 1.2 * GCS_MAX_SPEED


def test_gcs_split_is_80_20_of_the_annotated_time(gcs, data_dir: Path) -> None:  # type: ignore[no-untyped-def]
    """The files run to frame 120000, the annotation (the paper's 1.11 h) to ~frame 101500: the split
    is 80/20 of the annotated span, so the test part is a crowd, not minutes of stragglers."""
    from crowdes.datasets._common import annotated_span

    a0, a1 = annotated_span(gcs.tracks.frame, fps=gcs.tracks.fps)
    assert a0 == 0 and 99_000 <= a1 <= 102_000  # 1.10-1.13 h
    assert (gcs.tracks.frame >= a1).mean() < 0.01  # what is left out: < 1 % of the rows
    s = benchmark_split("gcs", data_dir)
    (train,), (test,) = s.train, s.test
    cut = int(0.8 * (a1 - a0))
    assert train.scene.length == cut and test.scene.length == a1 - a0 - cut
    assert train.tracks.frame.max() < cut and test.tracks.frame.min() == 0
    assert test.frame_offset == gcs.frame_offset + cut
    assert test.scene.is_walkable(test.tracks.xy[::50]).mean() > 0.97  # map made from train only
    # every minute of the test part has a crowd (>= 10 % of the training part's median per minute)
    per_min = lambda t: np.bincount(t.frame // 1500) / 1500  # noqa: E731
    assert per_min(test.tracks).min() >= 0.1 * np.median(per_min(train.tracks))


def test_annotated_span_trims_sparse_ends_only() -> None:
    from crowdes.datasets._common import annotated_span

    busy = np.repeat(np.arange(100, 900), 8)  # 8 agents per frame, frames 100-899
    sparse = np.arange(900, 3000, 40)  # a straggler now and then after the annotation ends
    gap = np.repeat(np.arange(400, 420), 1)  # a quiet stretch inside stays
    f = np.sort(np.concatenate([busy[(busy < 400) | (busy >= 420)], gap, sparse, [5]]))
    assert annotated_span(f, fps=10.0) == (100, 900)
    assert annotated_span(np.zeros(0, np.int64), fps=10.0) == (0, 0)
    assert annotated_span(np.arange(50), fps=10.0) == (0, 50)  # uniform: everything


def test_gcs_malformed_file(tmp_path: Path) -> None:
    p = tmp_path / "000001.txt"
    p.write_text("1\n2\n0\n3\n4\nq\n", encoding="ascii")
    with pytest.raises(DataFormatError) as ei:
        read_gcs_file(p)
    assert (ei.value.line, ei.value.value) == (6, "q")
    p.write_text("1\n2\n0\n3\n4\n", encoding="ascii")
    with pytest.raises(DataFormatError, match="triplets"):
        read_gcs_file(p)


# ------------------------------------------------------------- Edinburgh
def _edin_file(path: Path, tracks: dict[int, list[tuple[float, float, float]]]) -> None:
    lines = [f"% Total number of trajectories in file are  {len(tracks)}", ""]
    for k, pts in tracks.items():
        lines.append(f"Properties.R{k}=[{len(pts)} 0 0 1.0 ];")
        lines.append(f" TRACK.R{k}=[" + ";".join(f"[{x:g} {y:g} {t:g}]" for x, y, t in pts) + "];")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def test_edinburgh_real_day(data_dir: Path) -> None:
    rec = load("edin_01Jul", data_dir)
    assert rec.tracks.n_agents == 1262 and rec.native_fps == 10.0
    np.testing.assert_allclose(rec.scene.homography, np.diag([0.0247, 0.0247, 1.0]))
    assert 0.8 < np.median(agent_mean_speeds(rec.tracks)) < 1.6
    raw = read_edinburgh_tracks(data_dir / "edinburgh/annotations/tracks.01Jul.txt")
    assert sum(a.shape[0] for _, a in raw) == 111230


def test_edinburgh_timestamp_resampling(tmp_path: Path) -> None:
    # capture index t at ~9 fps, with a dropped frame (3 -> 5) and a repeated one (6, 6)
    pts = [(0, 0, 0), (9, 0, 1), (18, 0, 2), (27, 0, 3), (45, 0, 5), (50, 0, 6), (60, 0, 6), (63, 0, 7)]
    _edin_file(tmp_path / "edinburgh/annotations/tracks.05Dec.txt", {3: pts})
    rec = load("edin_05Dec", tmp_path)  # any day's file is accepted
    t = np.array([p[2] for p in pts], dtype=float) / 9.0
    x = np.array([p[0] for p in pts], dtype=float)
    # the two t = 6 samples average to x = 55
    tu, xu = np.array([0, 1, 2, 3, 5, 6, 7]) / 9.0, np.array([0, 9, 18, 27, 45, 55, 63.0])
    frames = rec.tracks.frame
    assert frames.tolist() == list(range(int(np.floor(t[-1] * 10 + 1e-9)) + 1))
    np.testing.assert_allclose(rec.tracks.x / 0.0247, np.interp(frames / 10.0, tu, xu), atol=1e-9)
    assert rec.tracks.agent_ids.tolist() == [3000] and rec.tracks.fps == 10.0
    assert x.size == 8


def test_resample_track_splits_long_gaps() -> None:
    parts = resample_track(np.array([0.0, 0.5, 5.0, 5.5]), np.zeros((4, 2)), fps=10, t0=0.0, max_gap=2.0)
    assert [p[0].tolist() for p in parts] == [list(range(6)), list(range(50, 56))]


def test_edin_split_latest_day_tests(tmp_path: Path) -> None:
    for day, k in (("01Jul", 1), ("05Dec", 2), ("24Aug", 3)):
        _edin_file(tmp_path / f"edinburgh/annotations/tracks.{day}.txt",
                   {k: [(10, 10, 0), (20, 20, 9), (30, 30, 18)]})
    s = benchmark_split("edin", tmp_path)
    assert s.test_names == ("edin_05Dec",) and s.train_names == ("edin_01Jul", "edin_24Aug")
    assert any("December" in m for m in s.missing)


def test_edin_split_single_day_is_80_20(data_dir: Path) -> None:
    s = benchmark_split("edin", data_dir)
    (train,), (test,) = s.train, s.test
    full = load("edin_01Jul", data_dir)
    assert train.scene.length + test.scene.length == full.scene.length
    assert abs(train.scene.length / full.scene.length - 0.8) < 1e-3
    assert train.tracks.n_agents + test.tracks.n_agents >= full.tracks.n_agents


def test_edinburgh_malformed_line(tmp_path: Path) -> None:
    p = tmp_path / "edinburgh/annotations/tracks.02Jul.txt"
    p.parent.mkdir(parents=True)
    p.write_text("% c\nProperties.R1=[1 2];\n TRACK.R1=[[1 2 3];[4 five 6]];\n", encoding="utf-8")
    with pytest.raises(DataFormatError) as ei:
        load("edin_02Jul", tmp_path)
    assert (ei.value.line, ei.value.column) == (3, "TRACK.R1[2]")
    p.write_text("hello\n", encoding="utf-8")
    with pytest.raises(DataFormatError, match="line 1"):
        read_edinburgh_tracks(p)
    p.write_text(" TRACK.R1=[[1 2 3];[4 5 2]];\n", encoding="utf-8")
    with pytest.raises(DataFormatError, match="decrease"):
        read_edinburgh_tracks(p)


def _edin_walk(k0: int, y: float, t0: float = 0.0) -> dict[int, list[tuple[float, float, float]]]:
    """Five tracks walking along row ``y`` (pixels) at ~9 capture frames per second."""
    return {k0 + i: [(40 + 10 * j, y + 3 * i, t0 + 9 * i + j) for j in range(50)] for i in range(5)}


@pytest.mark.parametrize("test_rows", [300.0, 120.0])
def test_edin_test_day_map_never_uses_its_own_tracks(tmp_path: Path, test_rows: float) -> None:
    """Several days: the test day's map is the training days' map, whatever the test tracks are."""
    _edin_file(tmp_path / "edinburgh/annotations/tracks.01Jul.txt", _edin_walk(1, 100.0))
    _edin_file(tmp_path / "edinburgh/annotations/tracks.02Jul.txt", _edin_walk(1, 200.0))
    _edin_file(tmp_path / "edinburgh/annotations/tracks.03Jul.txt", _edin_walk(1, test_rows))
    s = benchmark_split("edin", tmp_path)
    assert s.test_names == ("edin_03Jul",)
    (test,) = s.test
    ref = tmp_path / "ref"
    _edin_file(ref / "edinburgh/annotations/tracks.01Jul.txt", _edin_walk(1, 100.0))
    _edin_file(ref / "edinburgh/annotations/tracks.02Jul.txt", _edin_walk(1, 200.0))
    _edin_file(ref / "edinburgh/annotations/tracks.03Jul.txt", _edin_walk(1, 400.0))  # other test tracks
    (other,) = benchmark_split("edin", ref).test
    assert np.array_equal(test.scene.walkable, other.scene.walkable)
    for tr in s.train:  # one map for every day
        assert np.array_equal(tr.scene.walkable, test.scene.walkable)
    walk = test.scene.walkable
    assert walk[100, 200] and walk[200, 200]  # the training days' paths
    assert not walk[300, 200]  # a path only the test day walked is not on its map
    assert "training days" in test.map_source


def test_edin_single_day_test_map_comes_from_the_training_part(tmp_path: Path) -> None:
    """One day: the last 20 % tests, on the map of the first 80 %; changing the test part's tracks
    leaves it unchanged."""
    maps = []
    for late_row in (300.0, 400.0):
        root = tmp_path / str(int(late_row))
        tracks = {**_edin_walk(1, 100.0), **_edin_walk(10, late_row, t0=400.0)}
        _edin_file(root / "edinburgh/annotations/tracks.01Jul.txt", tracks)
        (test,) = benchmark_split("edin", root).test
        assert test.tracks.n_agents > 0 and np.median(test.tracks.y / 0.0247) > 250
        maps.append(test.scene.walkable)
    assert np.array_equal(maps[0], maps[1])
    assert maps[0][100, 200] and not maps[0][300, 200]
