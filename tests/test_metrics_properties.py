"""Properties of the metrics on constructed and random inputs."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from crowdes import CrowdScenario
from crowdes.errors import MetricError
from crowdes.metrics import (
    collision_rate,
    diversity,
    dtw,
    dtw_distance,
    emd_1d,
    evaluate,
    kinematics,
    min_pairwise_dtw,
)

EXTENT = (-20.0, 40.0, -20.0, 40.0)


def random_scenario(seed: int, n_agents: int = 6, fps: float = 5.0) -> CrowdScenario:
    rng = np.random.default_rng(seed)
    ids, frames, xs, ys, types = [], [], [], [], []
    for a in range(n_agents):
        start = int(rng.integers(0, 30))
        length = int(rng.integers(3, 40))
        f = np.arange(start, start + length)
        p0 = rng.uniform(0, 20, 2)
        v = rng.normal(0, 1.2, 2) / fps
        steps = np.cumsum(rng.normal(0, 0.03, (length, 2)), axis=0)
        xy = p0 + np.arange(length)[:, None] * v + steps
        ids.append(np.full(length, a))
        frames.append(f)
        xs.append(xy[:, 0])
        ys.append(xy[:, 1])
        types.append(np.full(length, int(rng.integers(0, 3))))
    return CrowdScenario.from_arrays(
        np.concatenate(ids), np.concatenate(frames), np.concatenate(xs), np.concatenate(ys),
        agent_type=np.concatenate(types), fps=fps,
    )


def shifted(s: CrowdScenario, dx: float, dy: float) -> CrowdScenario:
    return CrowdScenario.from_arrays(
        s.agent_id, s.frame, s.x + dx, s.y + dy, agent_type=s.agent_type, fps=s.fps
    )


SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(st.integers(0, 10_000))
def test_identical_inputs_give_zero_distances_and_full_diversity(seed: int) -> None:
    s = random_scenario(seed)
    r = evaluate(s, s, extent=EXTENT, length=80).to_dict()
    for k in ("density", "frequency", "coverage", "population", "kinematics", "dtw",
              "travel_velocity", "travel_acceleration", "travel_distance", "travel_time"):
        assert r[k] == pytest.approx(0.0, abs=1e-12), k
    assert r["diversity"] == 1.0


@SETTINGS
@given(st.integers(0, 10_000), st.integers(0, 10_000))
def test_dtw_and_diversity_are_symmetric(s1: int, s2: int) -> None:
    a, b = random_scenario(s1), random_scenario(s2, n_agents=5)
    assert dtw_distance(a, b, length=80) == pytest.approx(dtw_distance(b, a, length=80), rel=1e-12)
    assert diversity(a, b, length=80) == pytest.approx(diversity(b, a, length=80), rel=1e-12)


@SETTINGS
@given(st.integers(0, 10_000), st.floats(-50, 50), st.floats(-50, 50))
def test_translation_leaves_agent_level_metrics_unchanged(seed: int, dx: float, dy: float) -> None:
    a, b = random_scenario(seed), random_scenario(seed + 1)
    base = (kinematics(a, b, length=80), dtw_distance(a, b, length=80), diversity(a, b, length=80),
            collision_rate(a))
    moved = (kinematics(shifted(a, dx, dy), shifted(b, dx, dy), length=80),
             dtw_distance(shifted(a, dx, dy), shifted(b, dx, dy), length=80),
             diversity(shifted(a, dx, dy), shifted(b, dx, dy), length=80),
             collision_rate(shifted(a, dx, dy)))
    assert moved == pytest.approx(base, rel=1e-7, abs=1e-9)


def test_constructed_collision_percentage() -> None:
    # agents 0 and 1 are 0.1 m apart on frames 0-4 and 1 m apart on 5-9; agent 2 is far away
    f = np.arange(10)
    ids = np.repeat([0, 1, 2], 10)
    x = np.concatenate([np.zeros(10), np.where(f < 5, 0.1, 1.0), np.full(10, 50.0)])
    s = CrowdScenario.from_arrays(ids, np.tile(f, 3), x, np.zeros(30), fps=5)
    # 10 of the 30 agent-frames collide
    assert collision_rate(s) == pytest.approx(100.0 * 10 / 30)
    assert collision_rate(s, threshold=0.05) == 0.0
    # exactly at the threshold is not a collision (strict <)
    s2 = CrowdScenario.from_arrays([0, 1], [0, 0], [0.0, 0.25], [0.0, 0.0], fps=5)
    assert collision_rate(s2) == 0.0
    assert collision_rate(s2, threshold=0.2500001) == 100.0


def _brute_min(a: list[np.ndarray], b: list[np.ndarray]) -> tuple[np.ndarray, ...]:
    d = np.array([[dtw(x, y) for y in b] for x in a])
    return d.min(1), d.argmin(1), d.min(0), d.argmin(0)


@SETTINGS
@given(st.integers(0, 100_000))
def test_pruned_dtw_equals_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)

    def tracks(n: int) -> list[np.ndarray]:
        out = []
        for _ in range(n):
            length = int(rng.integers(1, 30))
            out.append(rng.uniform(0, 10, 2) + np.cumsum(rng.normal(0, 0.5, (length, 2)), axis=0))
        # duplicate a track sometimes, so ties are exercised
        if n > 2 and rng.random() < 0.5:
            out[1] = out[0].copy()
        return out

    a, b = tracks(int(rng.integers(1, 12))), tracks(int(rng.integers(1, 12)))
    m = min_pairwise_dtw(a, b)
    u = min_pairwise_dtw(a, b, prune=False)
    rmin, rarg, cmin, carg = _brute_min(a, b)
    np.testing.assert_array_equal(m.a_to_b, u.a_to_b)
    np.testing.assert_array_equal(m.b_to_a, u.b_to_a)
    np.testing.assert_array_equal(m.a_to_b_arg, rarg)
    np.testing.assert_array_equal(m.b_to_a_arg, carg)
    np.testing.assert_allclose(m.a_to_b, rmin, rtol=1e-12)
    np.testing.assert_allclose(m.b_to_a, cmin, rtol=1e-12)
    # a pair abandoned in one direction may be re-run in the other
    assert m.n_evaluated <= 2 * len(a) * len(b)


def test_pruning_skips_far_pairs() -> None:
    rng = np.random.default_rng(5)
    tracks = [np.array([10.0 * k, 0.0]) + np.cumsum(rng.normal(0, 0.1, (40, 2)), axis=0) for k in range(20)]
    other = [t + rng.normal(0, 0.05, t.shape) for t in tracks]
    m = min_pairwise_dtw(tracks, other)
    assert m.a_to_b_arg.tolist() == list(range(20)) and m.b_to_a_arg.tolist() == list(range(20))
    assert m.n_evaluated < 60  # of 400 pairs


def test_dtw_matches_dtaidistance() -> None:
    dtw_ndim = pytest.importorskip("dtaidistance.dtw_ndim")
    rng = np.random.default_rng(3)
    for _ in range(20):
        a = rng.normal(size=(int(rng.integers(1, 40)), 2))
        b = rng.normal(size=(int(rng.integers(1, 40)), 2))
        assert dtw(a, b) == pytest.approx(dtw_ndim.distance(a, b), rel=1e-12)


def test_emd_1d_matches_pot_exact() -> None:
    ot = pytest.importorskip("ot")
    rng = np.random.default_rng(0)
    for n, m in ((5, 7), (50, 30), (200, 200)):
        a, b = rng.normal(size=n), rng.normal(1, 2, size=m)
        cost = np.abs(a[:, None] - b[None, :])
        want = ot.emd2(np.full(n, 1 / n), np.full(m, 1 / m), cost, numItermax=10_000_000)
        assert emd_1d(a, b) == pytest.approx(want, rel=1e-9)


def test_short_agents_handling() -> None:
    # one-sample agents have no speed, two-sample agents no acceleration
    from crowdes.metrics import agent_kinematics

    s = CrowdScenario.from_arrays([0, 1, 1, 2, 2, 2], [0, 0, 1, 0, 1, 2],
                                  [0.0, 0.0, 1.0, 0.0, 1.0, 3.0], np.zeros(6), fps=1)
    k = agent_kinematics(s.x, s.y, s.frame, *s.agent_bounds, s.fps)
    assert k.distance.tolist() == [0.0, 1.0, 3.0]
    assert k.time.tolist() == [0.0, 1.0, 2.0]
    assert k.velocity.tolist() == [1.0, 1.5]
    assert k.acceleration.tolist() == [1.0]


def test_empty_and_mismatched_inputs_raise_clear_errors() -> None:
    s = random_scenario(0)
    empty = s.slice_frames(10_000, 10_001)
    with pytest.raises(MetricError, match="generated scenario is empty"):
        evaluate(empty, s, extent=EXTENT)
    with pytest.raises(MetricError, match="reference scenario is empty"):
        evaluate(s, empty, extent=EXTENT, length=80)
    with pytest.raises(MetricError, match="share a frame rate"):
        evaluate(s.resample(10), s, extent=EXTENT)
    with pytest.raises(MetricError, match="need a scene"):
        evaluate(s, s)
    pix = CrowdScenario.from_arrays([0, 0], [0, 1], [1.0, 2.0], [1.0, 1.0], fps=5, coords="pixel")
    with pytest.raises(MetricError, match="pixel coordinates"):
        kinematics(pix, pix)
    with pytest.raises(MetricError, match="empty"):
        emd_1d([], [1.0])


def test_resample_option_compares_at_5_fps() -> None:
    a = random_scenario(1, fps=25.0)
    r = evaluate(a, a, extent=EXTENT, resample_fps=5.0)
    assert r.dtw == 0.0 and r.diversity == 1.0
