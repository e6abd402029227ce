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
