"""``crowdes data info`` / ``crowdes data export`` against the real data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from crowdes.cli import main
from crowdes.datasets._stats import INFO_KEYS
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene


def test_data_info_json(data_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "info.json"
    rc = main(["data", "info", "--data-dir", str(data_dir), "--json", str(out),
               "crowds_zara01", "seq_eth", "hyang_8"])
    assert rc == 0
    table = capsys.readouterr().out
    assert "crowds_zara01" in table and "hyang_8" in table
    info = json.loads(out.read_text())
    assert list(info) == ["crowds_zara01", "seq_eth", "hyang_8"]
    for v in info.values():
        assert tuple(v) == INFO_KEYS
    z = info["crowds_zara01"]
    assert (z["agents"], z["frames"], z["native_fps"]) == (148, 9015, 25.0)
    assert z["duration_s"] == pytest.approx(9015 / 25)
    assert 1.1 < z["median_speed_mps"] < 1.3 and z["walkable_fraction"] >= 0.99
    assert z["agent_types"] == {"pedestrian": 148, "rider": 0, "vehicle": 0}
    assert 10 <= z["max_simultaneous"] <= 40
    assert info["hyang_8"]["agent_types"] == {"pedestrian": 10, "rider": 4, "vehicle": 0}
    assert info["seq_eth"]["native_fps"] == 15.0
    # trips: zara01's crossings take 12-13 s over 15-16 m and begin and end at the image border; seq_eth's
    # annotation begins and ends inside the view for most agents
    assert 11 < z["median_trip_s"] < 14 and 14 < z["median_trip_m"] < 17
    assert z["opening_start_share"] > 0.95 and z["opening_end_share"] > 0.95
    e = info["seq_eth"]
    assert e["opening_start_share"] < 0.4 and e["opening_end_share"] < 0.5
    assert e["median_trip_m"] / e["median_trip_s"] == pytest.approx(e["median_speed_mps"], rel=0.15)


def test_data_export_reproduces_golden_reference(data_dir: Path, golden_dir: Path,
                                                 tmp_path: Path) -> None:
    """The golden zara01 reference (pixels, 25 fps) is exactly our export of crowds_zara01."""
    csv, scene = tmp_path / "gt.csv.gz", tmp_path / "scene.json"
    rc = main(["data", "export", "crowds_zara01", "--data-dir", str(data_dir), "--out", str(csv),
               "--scene-out", str(scene), "--map-out", str(tmp_path / "map.png")])
    assert rc == 0
    case = golden_dir / "zara01_vs_zara03"
    ref = CrowdScenario.from_csv(case / "reference.csv.gz", fps=25, coords="pixel")
    ours = CrowdScenario.from_csv(csv, fps=25, coords="pixel")
    assert ours.scene == "crowds_zara01"
    np.testing.assert_array_equal(ours.agent_id, ref.agent_id)
    np.testing.assert_array_equal(ours.frame, ref.frame)
    np.testing.assert_allclose(ours.xy, ref.xy, atol=1e-9)
    golden_scene = json.loads((case / "scene.json").read_text())
    mine = json.loads(scene.read_text())
    for k in ("height", "width", "length", "fps"):
        assert mine[k] == golden_scene[k]
    np.testing.assert_allclose(mine["homography_pixel_xy_to_world"],
                               golden_scene["homography_pixel_xy_to_world"], rtol=1e-12, atol=1e-15)
    back = Scene.from_image(tmp_path / "map.png", homography=np.asarray(mine["homography_pixel_xy_to_world"]))
    assert back.walkable.shape == (576, 720)


def test_data_export_resampled(data_dir: Path, tmp_path: Path) -> None:
    csv, scene = tmp_path / "gt.csv", tmp_path / "scene.json"
    assert main(["data", "export", "seq_eth", "--data-dir", str(data_dir), "--fps", "5",
                 "--out", str(csv), "--scene-out", str(scene)]) == 0
    sc = Scene.from_json(scene)
    tr = CrowdScenario.from_csv(csv, fps=sc.fps, coords="pixel")
    assert sc.fps == 5 and tr.n_agents == 360 and sc.length == (11602 - 1) // 3 + 1
    w = tr.to_world(sc)
    assert np.abs(w.x).max() < 30


def test_data_cli_errors_are_one_line(data_dir: Path, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["data", "info", "--data-dir", str(data_dir), "nowhere_9x"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("crowdes: error:") and "unknown recording" in err and "\n" not in err
    assert main(["data", "export", "coupa_0", "--data-dir", str(data_dir), "--out",
                 str(tmp_path / "a.csv"), "--scene-out", str(tmp_path / "s.json")]) == 2
    err = capsys.readouterr().err
    assert "coupa/video0/annotations.txt" in err and "https://" in err
    assert main(["data", "info", "--data-dir", str(tmp_path / "missing")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["data", "info", "--data-dir", str(data_dir), "--fps", "-1", "seq_eth"]) == 2


def test_recording_info_trips_and_openings_without_agents_to_count() -> None:
    """Agents on screen the whole recording have no inner start or end: the opening shares are NaN (null in
    --json), the trip statistics still exist; an empty recording has none of them."""
    from crowdes.datasets import Recording
    from crowdes.datasets._stats import recording_info

    m = np.zeros((40, 80), bool)
    m[11:29, :] = True  # a corridor open at both ends, 0.1 m/px
    scene = Scene.from_walkable(m, meters_per_pixel=0.1, name="corridor")
    f = np.repeat(np.arange(11), 2)
    ids = np.tile([0, 1], 11)
    x = np.where(ids == 0, 1.0 + 0.5 * f, 7.0 - 0.25 * f)
    tracks = CrowdScenario.from_arrays(ids, f, x, np.full(f.size, 2.0), fps=5.0)
    info = recording_info(Recording(name="c", dataset="test", scene=scene, tracks=tracks, native_fps=5.0))
    assert info["median_trip_s"] == pytest.approx(2.0) and info["median_trip_m"] == pytest.approx(3.75)
    assert np.isnan(info["opening_start_share"]) and np.isnan(info["opening_end_share"])
    empty = CrowdScenario.from_arrays([], [], [], [], fps=5.0)
    e = recording_info(Recording(name="e", dataset="test", scene=scene, tracks=empty, native_fps=5.0))
    assert np.isnan(e["median_trip_s"]) and np.isnan(e["opening_start_share"]) and e["agents"] == 0
