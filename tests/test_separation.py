"""Output separation: no two agents closer than min_distance at any output frame."""

from __future__ import annotations

import numpy as np
import pytest

from crowdes.metrics import collision_rate
from crowdes.scenario import CrowdScenario, separate_tracks


def _crossing(fps: float = 25.0, offset: float = 0.1) -> CrowdScenario:
    """Two agents walking head-on at 1.3 m/s, ``offset`` m apart sideways (they would brush through)."""
    t = np.arange(int(6 * fps)) / fps
    xa = -3.9 + 1.3 * t
    xb = 3.9 - 1.3 * t
    n = t.size
    return CrowdScenario.from_arrays(
        np.r_[np.zeros(n, int), np.ones(n, int)], np.r_[np.arange(n), np.arange(n)],
        np.r_[xa, xb], np.r_[np.zeros(n), np.full(n, offset)], fps=fps,
    )


def test_crossing_pair_is_pushed_apart_smoothly() -> None:
    s = _crossing()
    assert collision_rate(s) > 0
    x, y, left = separate_tracks(s.agent_id, s.frame, s.x, s.y, fps=s.fps, min_distance=0.2)
    assert left == 0
    out = CrowdScenario.from_arrays(s.agent_id, s.frame, x, y, fps=s.fps)
    assert collision_rate(out) == 0.0
    shift = np.hypot(x - s.x, y - s.y)
    assert shift.max() <= 0.06  # half the missing 0.1 m each, plus nothing more
    # far from the meeting point (t = 3 s) the tracks are untouched
    far = np.abs(s.frame / s.fps - 3.0) > 0.5
    assert np.all(shift[far] == 0)
    # the push fades in and out: no jump larger than the whole push in one frame
    for a in (0, 1):
        ya = y[s.agent_id == a]
        assert np.abs(np.diff(ya)).max() < 0.5 * shift.max()


def test_separated_tracks_are_unchanged() -> None:
    s = _crossing(offset=0.5)
    x, y, left = separate_tracks(s.agent_id, s.frame, s.x, s.y, fps=s.fps)
    assert left == 0 and np.array_equal(x, s.x) and np.array_equal(y, s.y)


def test_long_side_by_side_overlap_does_not_add_up() -> None:
    """Two agents walking side by side 0.1 m apart for 5 s are moved 0.05 m each (plus the 0.1 %
    landing margin), not more."""
    fps = 10.0
    t = np.arange(50) / fps
    s = CrowdScenario.from_arrays(np.r_[np.zeros(50, int), np.ones(50, int)], np.r_[np.arange(50), np.arange(50)],
                                  np.r_[t, t], np.r_[np.zeros(50), np.full(50, 0.1)], fps=fps)
    _x, y, left = separate_tracks(s.agent_id, s.frame, s.x, s.y, fps=fps)
    assert left == 0
    gap = y[50:] - y[:50]
    assert gap.min() >= 0.2 and gap.max() <= 0.2 * (1 + 1e-3) + 1e-9  # the target margin, nothing more


def test_coincident_agents_are_split() -> None:
    s = CrowdScenario.from_arrays([0, 1], [0, 0], [1.0, 1.0], [2.0, 2.0], fps=5)
    x, y, left = separate_tracks(s.agent_id, s.frame, s.x, s.y, fps=5.0)
    assert left == 0 and np.hypot(x[0] - x[1], y[0] - y[1]) >= 0.2


@pytest.mark.parametrize("bad", [-0.1, float("nan")])
def test_generate_rejects_bad_min_distance(bad: float) -> None:
    from crowdes import CrowdES
    from crowdes.errors import CrowdESError

    with pytest.raises(CrowdESError, match="min_distance"):
        CrowdES.from_pretrained().generate("campus", 10, seed=0, progress=False, min_distance=bad)


def test_generate_has_no_overlaps_at_a_high_output_rate() -> None:
    from crowdes import Controls, CrowdES

    model = CrowdES.from_pretrained()
    c = Controls(population=40)
    raw = model.generate("campus", 60, c, seed=3, fps=25, progress=False, min_distance=0)
    out = model.generate("campus", 60, c, seed=3, fps=25, progress=False)
    assert collision_rate(raw) > 0  # the resampled rollout alone does overlap
    assert collision_rate(out) == 0.0
    assert np.array_equal(raw.agent_id, out.agent_id) and np.array_equal(raw.frame, out.frame)
    assert np.hypot(out.x - raw.x, out.y - raw.y).max() < 0.2


def test_old_import_path_is_kept() -> None:
    from crowdes._separation import separate_tracks as old

    assert old is separate_tracks


def _corridor_scene(width_m: float = 1.8, length_m: float = 8.0):  # type: ignore[no-untyped-def]
    """A B/W corridor mask with open ends (0.05 m/px), its scene and navmesh."""
    from crowdes.navmesh import NavMesh
    from crowdes.scene import Scene

    mpp = 0.05
    rows, cols = round(width_m / mpp), round(length_m / mpp)
    m = np.zeros((rows + 24, cols), bool)
    m[12:12 + rows, :] = True
    sc = Scene.from_walkable(m, meters_per_pixel=mpp, fps=25, name="corridor")
    return sc, NavMesh.from_scene(sc)


def _dense_corridor_tracks(seed: int, n_agents: int, nav, *, fps: float = 25.0):  # type: ignore[no-untyped-def]
    """``n_agents`` agents walking both ways along the corridor's walkable band at once, with jitter."""
    rng = np.random.default_rng(seed)
    pts = nav.vertices
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    n = int(3 * fps)
    ids, frames, xs, ys = [], [], [], []
    for a in range(n_agents):
        y0 = rng.uniform(lo[1] + 0.05, hi[1] - 0.05)
        x0 = rng.uniform(lo[0], hi[0])
        v = rng.choice([-1.0, 1.0]) * rng.uniform(0.8, 1.6)
        t = np.arange(n) / fps
        x = np.clip(x0 + v * t, lo[0] + 0.01, hi[0] - 0.01)
        y = np.clip(y0 + 0.1 * np.sin(rng.uniform(0, 6) + 2 * t), lo[1] + 0.01, hi[1] - 0.01)
        ids.append(np.full(n, a))
        frames.append(np.arange(n))
        xs.append(x)
        ys.append(y)
    q = nav.nearest_walkable(np.column_stack([np.concatenate(xs), np.concatenate(ys)]))
    return np.concatenate(ids), np.concatenate(frames), q[:, 0].copy(), q[:, 1].copy()


def _closest_per_frame(frame, x, y):  # type: ignore[no-untyped-def]
    from scipy.spatial import cKDTree

    out = []
    for f in np.unique(frame):
        r = frame == f
        p = np.column_stack([x[r], y[r]])
        d, _ = cKDTree(p).query(p, k=2)
        out.append(d[:, 1].min())
    return np.asarray(out)


@pytest.mark.parametrize("seed,n_agents", [(0, 40), (1, 48), (2, 60), (3, 72)])
def test_min_distance_holds_at_every_frame_in_a_dense_corridor(seed: int, n_agents: int) -> None:
    """40+ agents on a 1.8 m x 8 m corridor: the smooth rounds alone leave pairs; the exact pass
    leaves none, and every row stays on the walkable area."""
    _, nav = _corridor_scene()
    aid, fr, x0, y0 = _dense_corridor_tracks(seed, n_agents, nav)
    assert _closest_per_frame(fr, x0, y0).min() < 0.2  # the input overlaps
    x, y, left = separate_tracks(aid, fr, x0, y0, fps=25.0, min_distance=0.2, navmesh=nav)
    assert left == 0
    assert _closest_per_frame(fr, x, y).min() >= 0.2 - 1e-9
    assert nav.contains(np.column_stack([x, y])).all()
    assert np.hypot(x - x0, y - y0).max() < 1.0  # pushes (random starts overlap at will), not teleports


def test_an_impossible_min_distance_is_reported_not_hidden() -> None:
    """More agents than the corridor can hold 1 m apart: separate_tracks says how many rows are left,
    and generate warns (SeparationWarning) instead of returning silent overlaps."""
    from crowdes import Controls, CrowdES
    from crowdes.errors import SeparationWarning

    sc, nav = _corridor_scene()
    aid, fr, x0, y0 = _dense_corridor_tracks(5, 60, nav)
    _, _, left = separate_tracks(aid, fr, x0, y0, fps=25.0, min_distance=1.0, navmesh=nav)
    assert left > 0
    with pytest.warns(SeparationWarning, match="min_distance 1 m could not be kept"):
        CrowdES.from_pretrained().generate(sc, 20, Controls(population=60), seed=0, fps=5, progress=False,
                                           min_distance=1.0)


def test_generate_keeps_min_distance_on_a_dense_corridor_mask() -> None:
    """The issue's case: a B/W corridor mask, dense, 25 fps output; no frame-pair closer than min_distance."""
    import warnings

    from crowdes import Controls, CrowdES
    from crowdes.errors import SeparationWarning

    sc, _ = _corridor_scene(length_m=10.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", SeparationWarning)
        out = CrowdES.from_pretrained().generate(sc, 40, Controls(population=80), seed=0, fps=25, progress=False)
    assert _closest_per_frame(out.frame, out.x, out.y).min() >= 0.2 - 1e-9


def _mean_acceleration(x, y, fps: float) -> float:  # type: ignore[no-untyped-def]
    """The Kinem. metric's per-agent acceleration: mean |second difference| x fps^2 (m/s^2)."""
    return float(np.hypot(np.diff(x, 2), np.diff(y, 2)).mean() * fps * fps)


def test_an_agent_at_the_wall_keeps_its_track_and_its_partner_takes_the_push() -> None:
    """Agent 1 overtakes agent 0, which walks 3 cm from the corridor wall, 8 cm beside it (25 fps).
    Agent 0 cannot give way: it keeps its straight track and agent 1 takes the whole push. (Before,
    agent 0's pushed-in rows were projected back onto the wall frame by frame while its neighbouring
    frames kept their spread push: 0.36 m/s^2 of acceleration on a constant-velocity track.)"""
    _, nav = _corridor_scene()
    lo_y = float(nav.vertices[:, 1].min())
    fps, n = 25.0, 100
    t = np.arange(n) / fps
    aid = np.repeat([0, 1], n)
    fr = np.tile(np.arange(n), 2)
    x0 = np.concatenate([1.0 + 1.2 * t, 0.2 + 1.5 * t])
    y0 = np.concatenate([np.full(n, lo_y + 0.03), np.full(n, lo_y + 0.11)])
    assert nav.contains(np.column_stack([x0, y0])).all()
    assert _closest_per_frame(fr, x0, y0).min() < 0.1
    x, y, left = separate_tracks(aid, fr, x0, y0, fps=fps, min_distance=0.2, navmesh=nav)
    assert left == 0
    assert _closest_per_frame(fr, x, y).min() >= 0.2 - 1e-9
    assert nav.contains(np.column_stack([x, y])).all()
    assert _mean_acceleration(x[:n], y[:n], fps) < 0.05
    assert np.hypot(x[:n] - x0[:n], y[:n] - y0[:n]).max() < 0.01
    assert (y[n:] - y0[n:]).max() > 0.1  # the partner moved the whole gap (0.12 m) away from the wall
