"""CrowdScenario: construction, CSV I/O, transformations, and bad input."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest

from crowdes import AgentParams, AgentType, CrowdScenario, Scene
from crowdes.errors import CrowdESError, DataFormatError, ScenarioError
from crowdes.scenario import agent_params_from_tracks, smooth_tracks, track_pace
from crowdes.scenario._stats import _smooth_track

HEADER = "scene,agent_id,agent_type,frame,x,y\n"


def write(tmp_path: Path, text: str, name: str = "t.csv") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_round_trip_csv_and_gz(tmp_path: Path) -> None:
    s = CrowdScenario.from_arrays([3, 1, 1], [0, 2, 1], [0.1, 2.0, 1.0], [1 / 3, 0.0, 0.5],
                                  agent_type=[2, 0, 0], fps=25, scene="z")
    for name in ("a.csv", "a.csv.gz"):
        s.to_csv(tmp_path / name)
        t = CrowdScenario.from_csv(tmp_path / name, fps=25)
        for col in ("agent_id", "agent_type", "frame", "x", "y"):
            np.testing.assert_array_equal(getattr(t, col), getattr(s, col))
        assert t.scene == "z"
    assert gzip.decompress((tmp_path / "a.csv.gz").read_bytes()).startswith(HEADER.encode())


def test_sorted_and_basic_queries() -> None:
    s = CrowdScenario.from_arrays([2, 1, 2, 1], [5, 1, 4, 0], [0.0, 1, 2, 3], [0.0, 0, 0, 0], fps=5)
    assert s.agent_id.tolist() == [1, 1, 2, 2] and s.frame.tolist() == [0, 1, 4, 5]
    assert s.n_agents == 2 and s.n_frames == 6 and s.duration == pytest.approx(1.2)
    tracks = list(s.agents())
    assert [t.agent_id for t in tracks] == [1, 2]
    assert tracks[1].xy.tolist() == [[2.0, 0.0], [0.0, 0.0]]
    assert tracks[0].agent_type is AgentType.PEDESTRIAN
    with pytest.raises(ValueError):
        s.x[0] = 5.0  # frozen arrays


def test_from_columns_mapping_ignores_extras_and_needs_required() -> None:
    cols = {"agent_id": [0, 0], "frame": [0, 1], "x": [0.0, 1.0], "y": [0.0, 0.0], "extra": ["a", "b"]}
    s = CrowdScenario.from_columns(cols, fps=5)
    assert s.n_rows == 2
    del cols["x"]
    with pytest.raises(DataFormatError, match="missing required column 'x'"):
        CrowdScenario.from_columns(cols, fps=5)


def test_params_are_attached() -> None:
    p = AgentParams(agent_type=AgentType.RIDER, pace=3.0, start_time=0.0, start=(0, 0), end=(1, 1))
    s = CrowdScenario.from_arrays([7, 7], [0, 1], [0.0, 1.0], [0.0, 1.0], fps=5, params={7: p})
    assert next(s.agents()).params == p
    with pytest.raises(ScenarioError, match="no track rows"):
        s.with_params({8: p})


def test_resample_linear() -> None:
    s = CrowdScenario.from_arrays([0] * 3, [0, 5, 10], [0.0, 5.0, 20.0], [0.0, 0.0, 0.0], fps=25)
    r = s.resample(5)
    assert r.frame.tolist() == [0, 1, 2] and r.x.tolist() == [0.0, 5.0, 20.0]
    up = r.resample(25)
    assert up.frame.tolist() == list(range(11))
    assert up.x[7] == pytest.approx(5.0 + 2 / 5 * 15.0)


def test_world_pixel_round_trip_and_slice() -> None:
    scene = Scene(height=100, width=200, homography=np.array([[0.05, 0, 1], [0, -0.05, 5], [0, 0, 1]]), fps=5)
    s = CrowdScenario.from_arrays([0, 0, 1], [0, 1, 3], [10.0, 20.0, 30.0], [5.0, 6.0, 7.0],
                                  fps=5, coords="pixel")
    w = s.to_world(scene)
    assert w.coords == "world" and w.x[0] == pytest.approx(1.5) and w.y[0] == pytest.approx(4.75)
    back = w.to_pixels(scene)
    np.testing.assert_allclose(back.x, s.x)
    np.testing.assert_allclose(back.y, s.y)
    sl = s.slice_frames(1, 3)
    assert sl.frame.tolist() == [1] and sl.n_agents == 1


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ("", "empty file"),
        ("agent_id,frame,x\n0,0,1\n", "column 'y': missing required column"),
        (HEADER + "s,0,0,0,abc,1\n", r"line 2, column 'x', value 'abc': not a number"),
        (HEADER + "s,0,0,0,1,nan\n", r"line 2, column 'y', value 'nan': NaN or infinite"),
        (HEADER + "s,0,0,0,1,1\ns,0,0,-1,1,1\n", r"line 3, column 'frame', value '-1'.*>= 0"),
        (HEADER + "s,0,0,1.5,1,1\n", r"line 2, column 'frame', value '1.5'.*integer"),
        (HEADER + "s,0,0,0,1,1\ns,1,0,0,1,1\ns,0,0,0,2,2\n", r"duplicate \(agent_id, frame\) = \(0, 0\) at lines 2 and 4"),
        (HEADER + "s,0,7,0,1,1\n", r"column 'agent_type', value '7'"),
        (HEADER + "s,0,0,0,1\n", r"line 2: expected 6 fields"),
        (HEADER, "no data rows"),
        ("scene,agent_id,agent_type,frame,x,y\na,0,0,0,1,1\nb,1,0,0,1,1\n", "one scenario must hold one scene"),
    ],
)
def test_bad_csv_errors_name_file_line_column_value(tmp_path: Path, body: str, match: str) -> None:
    p = write(tmp_path, body)
    with pytest.raises(CrowdESError, match=match) as info:
        CrowdScenario.from_csv(p, fps=5)
    assert str(p) in str(info.value)


def test_missing_file_and_bad_gzip(tmp_path: Path) -> None:
    with pytest.raises(DataFormatError, match="cannot read file"):
        CrowdScenario.from_csv(tmp_path / "nope.csv", fps=5)
    bad = tmp_path / "x.csv.gz"
    bad.write_bytes(b"\x1f\x8bnot really")
    with pytest.raises(DataFormatError, match="gzip"):
        CrowdScenario.from_csv(bad, fps=5)


def test_bad_arrays() -> None:
    with pytest.raises(ScenarioError, match="has 1 rows, expected 2"):
        CrowdScenario.from_arrays([0, 1], [0], [0.0, 1.0], [0.0, 1.0], fps=5)
    with pytest.raises(ScenarioError, match="fps"):
        CrowdScenario.from_arrays([0], [0], [0.0], [0.0], fps=0)
    with pytest.raises(DataFormatError, match="row 1: NaN"):
        CrowdScenario.from_arrays([0, 1], [0, 0], [0.0, np.inf], [0.0, 1.0], fps=5)


def test_agent_params_validation() -> None:
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="pace"):
        AgentParams(pace=0.0, start_time=0.0, start=(0, 0), end=(1, 1))
    with pytest.raises(ValidationError, match="start_time"):
        AgentParams(pace=1.0, start_time=-1.0, start=(0, 0), end=(1, 1))
    with pytest.raises(ValidationError, match="finite"):
        AgentParams(pace=1.0, start_time=0.0, start=(float("nan"), 0), end=(1, 1))
    with pytest.raises(ValidationError):
        AgentParams(pace=1.0, start_time=0.0, start=(0, 0), end=(1, 1), colour="red")  # type: ignore[call-arg]


def test_pickle_round_trip() -> None:
    import pickle

    p = AgentParams(pace=1.0, start_time=0.0, start=(0, 0), end=(1, 1))
    s = CrowdScenario.from_arrays([0, 0], [0, 1], [0.0, 1.0], [0.0, 0.0], fps=5, params={0: p})
    t = pickle.loads(pickle.dumps(s))
    assert t.params[0] == p and t.x.tolist() == [0.0, 1.0] and not t.x.flags.writeable


# ----------------------------------------------------------------- track statistics
def test_track_pace_ignores_standing_steps() -> None:
    xy = np.array([[0, 0], [0, 0], [0.2, 0], [0.4, 0], [0.4, 0]], float)
    assert track_pace(xy, 5.0) == pytest.approx(1.0)
    assert track_pace(np.zeros((4, 2)), 5.0) == pytest.approx(0.1)
    assert track_pace(np.zeros((1, 2)), 5.0) == 0.1


def test_agent_params_from_tracks() -> None:
    s = CrowdScenario.from_arrays([4, 4, 4, 2, 2], [3, 4, 5, 0, 1], [0.0, 0.2, 0.4, 1.0, 1.0], [0.0] * 5,
                                  agent_type=[1, 1, 1, 0, 0], fps=5)
    p = agent_params_from_tracks(s)
    assert list(p) == [2, 4]
    assert p[4].agent_type == AgentType.RIDER and p[4].pace == pytest.approx(1.0)
    assert p[4].start_time == pytest.approx(0.6) and p[4].start == (0.0, 0.0) and p[4].end == (0.4, 0.0)
    assert p[2].agent_id == 2 and p[2].pace == pytest.approx(0.1)
    with pytest.raises(CrowdESError):
        agent_params_from_tracks(CrowdScenario.from_arrays([0], [0], [1.0], [1.0], fps=5, coords="pixel"))


def test_smoothing_keeps_straight_walks_and_end_points() -> None:
    v = 0.25 * np.arange(30.0)
    np.testing.assert_allclose(_smooth_track(v, 1.0), v, atol=1e-12)  # edge replication would move the ends
    rng = np.random.default_rng(0)
    noisy = v + 0.05 * rng.standard_normal(v.size)
    sm = _smooth_track(noisy, 1.0)
    assert np.abs(np.diff(sm, 2)).mean() < 0.5 * np.abs(np.diff(noisy, 2)).mean()
    assert _smooth_track(np.array([1.0, 2.0]), 1.0).shape == (2,)
    # (n, 2) points: each coordinate as on its own, bit for bit
    xy = np.stack([noisy, v[::-1]], axis=1)
    np.testing.assert_array_equal(_smooth_track(xy, 1.0), np.stack([sm, _smooth_track(v[::-1], 1.0)], axis=1))



class _Disc:
    """A walkable disc of radius 3 m around the origin (duck-typed navmesh)."""

    def contains(self, pts):  # type: ignore[no-untyped-def]
        return np.hypot(pts[:, 0], pts[:, 1]) <= 3.0

    def nearest_walkable(self, pts):  # type: ignore[no-untyped-def]
        r = np.hypot(pts[:, 0], pts[:, 1])
        return pts * np.minimum(1.0, 3.0 / np.maximum(r, 1e-12))[:, None]


def _old_smoothing(sc: CrowdScenario, smoothing_s: float, rate: float, navmesh=None) -> CrowdScenario:  # type: ignore[no-untyped-def]
    """The smoothing of ``SimulationState.to_scenario`` before it moved to :func:`smooth_tracks`."""
    sig = smoothing_s * rate
    pts = np.stack([sc.x, sc.y], axis=1)
    for a, b in zip(*sc.agent_bounds, strict=True):
        if b - a > 2:
            pts[a:b] = _smooth_track(pts[a:b], sig)
    if navmesh is not None:
        off = ~np.asarray(navmesh.contains(pts), bool)
        if off.any():
            pts[off] = np.asarray(navmesh.nearest_walkable(pts[off]), np.float64)
    return CrowdScenario.from_arrays(sc.agent_id, sc.frame, pts[:, 0], pts[:, 1], agent_type=sc.agent_type,
                                     fps=rate, scene=sc.scene, params=dict(sc.params))


def test_smooth_tracks_is_the_rollout_smoothing_bit_for_bit() -> None:
    rng = np.random.default_rng(3)
    ids, fr, xs, ys = [], [], [], []
    for a, n in enumerate((1, 2, 3, 7, 40)):
        t0 = int(rng.integers(0, 20))
        ids += [a] * n
        fr += list(range(t0, t0 + n))
        xs += (np.cumsum(rng.normal(0.2, 0.1, n)) - 2.5).tolist()
        ys += (np.cumsum(rng.normal(0.0, 0.3, n))).tolist()
    p = {3: AgentParams(pace=1.0, start_time=0.0, start=(0.0, 0.0), end=(1.0, 1.0), agent_id=3)}
    sc = CrowdScenario.from_arrays(ids, fr, xs, ys, agent_type=[a % 3 for a in ids], fps=5, scene="s", params=p)
    for sigma in (0.1, 0.2, 0.45):
        for nav in (None, _Disc()):
            new, old = smooth_tracks(sc, sigma, navmesh=nav), _old_smoothing(sc, sigma, 5.0, nav)
            for col in ("agent_id", "agent_type", "frame", "x", "y"):
                assert getattr(new, col).tobytes() == getattr(old, col).tobytes(), col
            assert (new.fps, new.scene, dict(new.params)) == (old.fps, old.scene, dict(old.params))
    assert smooth_tracks(sc, 0.0) is sc
    assert not np.array_equal(smooth_tracks(sc, 0.2).x, sc.x)
    inside = smooth_tracks(sc, 0.2, navmesh=_Disc())
    assert (np.hypot(inside.x, inside.y) <= 3.0 + 1e-12).all()


def test_track_statistics_import_no_torch() -> None:
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from crowdes.scenario import CrowdScenario, agent_params_from_tracks, separate_tracks, smooth_tracks\n"
        "s = CrowdScenario.from_arrays([0, 0, 0, 1, 1, 1], [0, 1, 2] * 2, [0.0, 1, 2, 0.05, 1, 2], [0.0] * 6, fps=5)\n"
        "smooth_tracks(s, 0.2); agent_params_from_tracks(s); separate_tracks(s.agent_id, s.frame, s.x, s.y, fps=5)\n"
        "assert 'torch' not in sys.modules\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
