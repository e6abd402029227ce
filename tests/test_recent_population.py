"""A trained camera's recent crowd level (``EmitterConfig.seen_population``, ``fit_recent_population``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from crowdes import CrowdES
from crowdes.datasets import benchmark_split
from crowdes.emitter import EmitterConfig, count_series, fit_recent_population
from crowdes.errors import ValidationError
from crowdes.scenario import CrowdScenario
from crowdes.training import fit_appearance_power


def _tracks(level: np.ndarray) -> CrowdScenario:
    """One-second frames with ``level[t]`` agents present at second t (agent ids per slot)."""
    rows = [(a, t) for t, n in enumerate(level.tolist()) for a in range(n)]
    return CrowdScenario.from_arrays([a for a, _ in rows], [t for _, t in rows], [0.0] * len(rows),
                                     [0.0] * len(rows), fps=1.0)


def test_a_drifting_level_keeps_its_recent_stretch_a_steady_one_does_not() -> None:
    rng = np.random.default_rng(0)
    falling = np.repeat([9, 9, 8, 9, 9, 8, 4, 4], 450) + rng.integers(0, 2, 3600)
    p, rec = fit_recent_population(_tracks(falling), k=32)
    assert p is not None and rec["fraction"] == 0.125 and p.sum() == pytest.approx(1.0)
    assert float(np.dot(np.arange(32), p)) == pytest.approx(falling[-450:].mean(), abs=1e-9)
    assert rec["scores"]["0.125"][0] < rec["scores"]["0.125"][1]
    steady = 6 + rng.integers(0, 3, 3600)
    p2, rec2 = fit_recent_population(_tracks(steady), k=32)
    assert p2 is None and rec2["fraction"] is None and set(rec2["scores"]) == {"0.25", "0.125"}
    short, rec3 = fit_recent_population(_tracks(falling[:1100]), k=32)  # stretches under 5 min: not scored
    assert short is None and rec3["scores"] == {}
    assert count_series(_tracks(np.array([2, 0, 3]))).tolist() == [2, 0, 3]
    for kw, match in (({"k": 1}, "k must be"), ({"k": 8, "fractions": (0.7,)}, "fractions")):
        with pytest.raises(ValidationError, match=match):
            fit_recent_population(_tracks(falling), **kw)  # type: ignore[arg-type]


def test_config_and_layout_use_the_camera_level(data_dir: Path) -> None:
    rec = benchmark_split("edin", data_dir).test[0]
    model = CrowdES.from_pretrained()
    em = model.emitter
    base = em.layout(rec.scene)
    sig = base.fingerprint
    k = base.population_probs.size
    want = np.zeros(k)
    want[2] = 1.0
    em.config = em.config.model_copy(update={"seen_population": ((sig, tuple(want)),)})
    lay = em.layout(rec.scene)
    np.testing.assert_allclose(lay.population_probs, want)
    assert lay.expected_population == 2.0
    np.testing.assert_array_equal(lay.appearance, base.appearance)  # nothing else moves
    with pytest.raises(ValueError, match="seen_population"):
        EmitterConfig(seen_population=(("cam", (0.0, 0.0)),))
    with pytest.raises(ValueError, match="seen_population"):
        EmitterConfig(seen_population=(("cam", (1.0, float("nan"))),))


def test_the_fit_stores_edinburghs_recent_level(data_dir: Path) -> None:
    """The Edinburgh day (one training recording of 8 h) empties towards the evening: its last eighth
    forecast the eighth after it better than the day did, so it is kept; P's mean falls."""
    train = benchmark_split("edin", data_dir).train[0]
    model = CrowdES.from_pretrained()
    out = fit_appearance_power(model, [train], grid=(1.0,), seeds=(0,), max_duration_s=30.0)
    rec = out["fit"]["population_scores"][train.name]
    assert rec["fraction"] == 0.125 and len(out["seen_population"]) == 1
    em = model.emitter
    lay = em.layout(em.walking_scene(train.scene))
    tail = count_series(train.tracks)
    tail = tail[len(tail) - int(len(tail) * 0.125):]
    assert lay.expected_population == pytest.approx(min(tail.mean(), lay.population_probs.size - 1), rel=1e-3)
    assert lay.expected_population < 0.8 * count_series(train.tracks).mean()
