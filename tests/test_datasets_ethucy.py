"""ETH/UCY readers against the raw data in ../shared/data (fails, not skips, without it)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from crowdes.datasets import ETH_UCY, benchmark_split, load, read_obsmat, rowcol_to_colrow
from crowdes.datasets._ethucy import read_homography_txt, read_vsp
from crowdes.errors import DataFormatError, DatasetError
from crowdes.scene import apply_homography

AGENTS = {
    "seq_eth": 360, "seq_hotel": 390, "crowds_zara01": 148, "crowds_zara02": 204,
    "crowds_zara03": 137, "students001": 415, "students003": 434, "uni_examples": 118,
}
NATIVE_FPS = {"seq_eth": 15.0, "seq_hotel": 25.0}


def _mean_speeds(rec) -> np.ndarray:  # type: ignore[no-untyped-def]
    out = []
    for a in rec.tracks.agents():
        if a.frames.size > 1:
            length = np.linalg.norm(np.diff(a.xy, axis=0), axis=1).sum()
            out.append(length / ((a.frames[-1] - a.frames[0]) / rec.tracks.fps))
    return np.asarray(out)


@pytest.mark.parametrize("name", ETH_UCY)
def test_agent_counts_fps_and_frames(data_dir: Path, name: str) -> None:
    rec = load(name, data_dir)
    assert rec.tracks.n_agents == AGENTS[name]
    assert rec.native_fps == NATIVE_FPS.get(name, 25.0) == rec.tracks.fps == rec.scene.fps
    assert rec.tracks.coords == "world"
    assert rec.tracks.frame.min() == 0
    assert rec.scene.length == rec.tracks.n_frames
    # densified: every agent has a row at every frame of its span
    starts, ends = rec.tracks.agent_bounds
    spans = rec.tracks.frame[ends - 1] - rec.tracks.frame[starts] + 1
    assert np.array_equal(spans, ends - starts)
    assert rec.scene.walkable is not None and rec.scene.semantics_known is False


def test_zara01_reproduces_obsmat(data_dir: Path) -> None:
    """vsp -> linear interpolation -> zara H(row, col) equals the ETH group's obsmat (1e-5 m)."""
    rec = load("crowds_zara01", data_dir)
    frame, ids, xy = read_obsmat(data_dir / "eth_ucy/UCY/zara01/obsmat.txt")
    key = {(a, f): i for i, (a, f) in enumerate(zip(rec.tracks.agent_id.tolist(),
                                                    rec.tracks.frame.tolist(), strict=True))}
    # obsmat frame = vsp frame + 1; our frame 0 = vsp frame rec.frame_offset
    # obsmat ids are 1-based spline numbers, ours 0-based
    rows = [key[(int(a) - 1, int(f) - 1 - rec.frame_offset)] for a, f in zip(ids, frame, strict=True)]
    ours = rec.tracks.xy[rows]
    assert len(rows) == 5024
    assert np.abs(ours - xy).max() < 1e-5


def test_zara02_matches_obsmat_up_to_its_documented_shift(data_dir: Path) -> None:
    """With the +50 row correction, zara02 equals its obsmat up to a constant world shift."""
    rec = load("crowds_zara02", data_dir)
    frame, ids, xy = read_obsmat(data_dir / "eth_ucy/UCY/zara02/obsmat.txt")
    key = {(a, f): i for i, (a, f) in enumerate(zip(rec.tracks.agent_id.tolist(),
                                                    (rec.tracks.frame + rec.frame_offset).tolist(),
                                                    strict=True))}
    rows = [key[(int(a) - 1, int(f) - 1)] for a, f in zip(ids, frame, strict=True)]
    diff = rec.tracks.xy[rows] - xy
    h = read_homography_txt(data_dir / "eth_ucy/UCY/zara02/H.txt")
    # obsmat used (row + 50, col - 720): the remaining difference is H's column-720 term only
    np.testing.assert_allclose(np.median(diff, axis=0), [h[0, 1] * 720, h[1, 1] * 720], atol=1e-4)
    assert np.abs(diff - np.median(diff, axis=0)).max() < 1e-5


def test_eth_homography_takes_row_col(data_dir: Path) -> None:
    base = data_dir / "eth_ucy/ETH/seq_eth"
    h_raw = read_homography_txt(base / "H.txt")
    rec = load("seq_eth", data_dir)
    # the scene's homography takes (col, row): same world point as raw H on (row, col)
    pts = np.array([[100.0, 50.0], [320.5, 240.25], [600.0, 400.0]])  # (col, row)
    np.testing.assert_allclose(rec.scene.pixels_to_world(pts), apply_homography(h_raw, pts[:, ::-1]))
    np.testing.assert_allclose(rowcol_to_colrow(h_raw), rec.scene.homography)
    # obsmat world points land inside the 640x480 frame and on the walkable map ...
    _, _, xy = read_obsmat(base / "obsmat.txt")
    px = rec.scene.world_to_pixels(xy)
    assert (px[:, 0] >= -0.5).all() and (px[:, 0] < 640).all()
    assert (px[:, 1] >= -0.5).all() and (px[:, 1] < 480).all()
    assert rec.scene.is_walkable(xy).mean() > 0.99
    # ... and at (almost) integer pixels, as the annotation tool stored them
    rowcol = apply_homography(np.linalg.inv(h_raw), xy)
    assert np.median(np.abs(rowcol - np.rint(rowcol))) < 0.05
    # inv(H) gives (row, col); read as (col, row) most points would fall off the walkable area
    assert rec.scene.is_walkable(rowcol[:, ::-1], coords="pixel").mean() > 0.99
    assert rec.scene.is_walkable(rowcol, coords="pixel").mean() < 0.6


@pytest.mark.parametrize("name", ETH_UCY)
def test_median_pedestrian_speed(data_dir: Path, name: str) -> None:
    med = float(np.median(_mean_speeds(load(name, data_dir))))
    if name in ("students001", "students003"):
        # the university courtyard is full of standing/strolling people: 0.64 and
        # 0.80 m/s here, 0.68 and 0.76 m/s from the independent Social-GAN
        # calibration (students03/H.txt) -- see the next test and docs/datasets.md
        assert 0.6 <= med <= 0.85
    else:
        assert 0.8 <= med <= 1.6


@pytest.mark.parametrize(("name", "sgan"), [("students001", "students001"),
                                            ("students003", "students003"),
                                            ("crowds_zara01", "crowds_zara01")])
def test_speeds_agree_with_independent_sgan_calibration(data_dir: Path, name: str, sgan: str) -> None:
    a = np.loadtxt(data_dir / f"eth_ucy/sgan/all_data/{sgan}.txt")
    ref = []
    for i in np.unique(a[:, 1]):
        b = a[a[:, 1] == i]
        if len(b) > 1:
            ref.append((np.linalg.norm(np.diff(b[:, 2:4], axis=0), axis=1) / 0.4).mean())
    ours = float(np.median(_mean_speeds(load(name, data_dir))))
    assert abs(ours / np.median(ref) - 1) < 0.1


@pytest.mark.parametrize("name", ["seq_eth", "seq_hotel", "students001", "students003",
                                  "crowds_zara01", "crowds_zara02"])
def test_walkable_fraction_on_test_scenes(data_dir: Path, name: str) -> None:
    rec = load(name, data_dir)
    assert rec.scene.is_walkable(rec.tracks.xy).mean() >= 0.97


def test_zara02_row_correction_is_what_the_maps_say(data_dir: Path) -> None:
    """Without the +50 row shift, zara02 positions would hit the walkable map far less."""
    rec = load("crowds_zara02", data_dir)
    px = rec.tracks_to_pixels().xy
    on = rec.scene.is_walkable(px, coords="pixel").mean()
    off = rec.scene.is_walkable(px - [0.0, 50.0], coords="pixel").mean()
    assert on > 0.99 and off < 0.92


def test_tracks_to_pixels_round_trip(data_dir: Path) -> None:
    rec = load("crowds_zara01", data_dir)
    px = rec.tracks_to_pixels()
    assert px.coords == "pixel"
    np.testing.assert_allclose(px.to_world(rec.scene).xy, rec.tracks.xy, atol=1e-9)
    # pixel coordinates are the vsp pixels: col = x + 360, row = 288 - y
    frames, colrow = read_vsp(data_dir / "eth_ucy/UCY/zara01/annotation.vsp")[0]
    first = px.slice_frames(int(frames[0]), int(frames[0]) + 1)
    np.testing.assert_allclose(first.xy[first.agent_id == 0][0], colrow[0], atol=1e-6)


def test_at_fps_resamples_and_keeps_scene(data_dir: Path) -> None:
    rec = load("crowds_zara01", data_dir)
    r5 = rec.at_fps(5)
    assert r5.tracks.fps == 5 == r5.scene.fps and r5.native_fps == 25
    assert r5.tracks.n_agents == rec.tracks.n_agents
    assert r5.scene.length == (rec.scene.length - 1) // 5 + 1
    # frame k at 5 fps is native frame 5k
    a = r5.tracks.agent_id == 0
    b = (rec.tracks.agent_id == 0) & (rec.tracks.frame % 5 == 0)
    np.testing.assert_allclose(r5.tracks.xy[a], rec.tracks.xy[b])
    assert rec.at_fps(25) is rec
    eth5 = load("seq_eth", data_dir).at_fps(5)  # 15 fps -> every 3rd frame
    assert eth5.tracks.n_agents == 360


@pytest.mark.parametrize(("bench", "test"), [("eth", ("seq_eth",)), ("hotel", ("seq_hotel",)),
                                             ("univ", ("students001", "students003")),
                                             ("zara1", ("crowds_zara01",)),
                                             ("zara2", ("crowds_zara02",))])
def test_eth_ucy_leave_one_out(data_dir: Path, bench: str, test: tuple[str, ...]) -> None:
    s = benchmark_split(bench, data_dir)
    assert s.test_names == test
    assert set(s.train_names) == set(ETH_UCY) - set(test)
    assert "crowds_zara03" in s.train_names and "uni_examples" in s.train_names
    assert s.missing == ()
    s5 = s.at_fps(5)
    assert {r.tracks.fps for r in (*s5.train, *s5.test)} == {5.0}
    assert s5.test_names == s.test_names


def test_load_is_cached_and_unknown_names_fail(data_dir: Path) -> None:
    assert load("seq_hotel", data_dir) is load("seq_hotel", str(data_dir))
    with pytest.raises(DatasetError, match="unknown recording"):
        load("seq_nowhere", data_dir)
    with pytest.raises(DatasetError, match="unknown benchmark"):
        benchmark_split("mars", data_dir)


def test_missing_files_name_path_and_download(tmp_path: Path) -> None:
    (tmp_path / "eth_ucy/ETH/seq_eth").mkdir(parents=True)
    with pytest.raises(DatasetError) as ei:
        load("seq_eth", tmp_path)
    msg = str(ei.value)
    assert str(tmp_path / "eth_ucy/ETH/seq_eth/obsmat.txt") in msg and "https://" in msg
    with pytest.raises(DatasetError, match="does not exist"):
        load("seq_eth", tmp_path / "nope")


def test_malformed_obsmat_line_is_reported(tmp_path: Path) -> None:
    p = tmp_path / "obsmat.txt"
    p.write_text("1 1 0.5 0 0.5 0 0 0\n\n7 1 0.6 0 zz 0 0 0\n", encoding="utf-8")
    with pytest.raises(DataFormatError) as ei:
        read_obsmat(p)
    e = ei.value
    assert (e.path, e.line, e.column, e.value) == (str(p), 3, "pos_y", "zz")
    p.write_text("1 1 0.5 0 0.5 0 0 0\n2 1 0.5 0 0.5 0\n", encoding="utf-8")
    with pytest.raises(DataFormatError, match="line 2"):
        read_obsmat(p)


def test_malformed_vsp_line_is_reported(tmp_path: Path) -> None:
    p = tmp_path / "annotation.vsp"
    p.write_text("1 - the number of splines\r\n2 - Num of control points\r\n"
                 "1.0 2.0 0 90 - (2D point, m_id)\r\nabc 2.0 5 90 - (2D point, m_id)\r\n",
                 encoding="utf-8")
    with pytest.raises(DataFormatError) as ei:
        read_vsp(p)
    assert ei.value.line == 4 and ei.value.path == str(p)
    p.write_text("1 - n\n2 - k\n1 2 5 0 -\n1 2 3 0 -\n", encoding="utf-8")
    with pytest.raises(DataFormatError, match="increase"):
        read_vsp(p)
    p.write_text("2 - n\n1 - k\n1 2 5 0 -\n", encoding="utf-8")
    with pytest.raises(DataFormatError, match="ends early"):
        read_vsp(p)


def test_datasets_import_without_torch() -> None:
    code = "import sys, crowdes.datasets, crowdes.scene; assert 'torch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_malformed_homography_file(tmp_path: Path) -> None:
    p = tmp_path / "H.txt"
    p.write_text("1 0 0\n0 1 0\n", encoding="utf-8")
    with pytest.raises(DataFormatError, match="3x3"):
        read_homography_txt(p)
    p.write_text("1 0 0\n0 1 0\n0 0 one\n", encoding="utf-8")
    with pytest.raises(DataFormatError) as ei:
        read_homography_txt(p)
    assert (ei.value.line, ei.value.value) == (3, "one")
