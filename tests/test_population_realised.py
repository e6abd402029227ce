"""The realised crowd follows P: mean per-second count / P's mean within 10 % (issue 16, target 2).

The paper's ``max(N_P - N_current, 0)`` and the 0.5.0 ``"chain"`` rule cannot
remove agents when the target falls, so where agents outlive the target's
changes (the built-in campus: trips of several windows) the crowd ratchets up
(campus: 1.27-1.29 x P's mean with "chain"). The default ``"feedback"`` rule
subtracts the integral of (window mean crowd - target).
"""

from __future__ import annotations

import numpy as np
import pytest

from crowdes import Controls, CrowdES, scenes


@pytest.fixture(scope="module")
def model() -> CrowdES:
    return CrowdES.from_pretrained()


def _ratio(model: CrowdES, duration: float, seed: int, controls: Controls | None = None) -> float:
    ro = model.rollout("campus", duration, controls, seed=seed, fps=5)
    sc = ro.to_scenario(smoothing_s=0.0, min_distance=0.0)
    per_second = np.bincount(sc.frame, minlength=ro.n_frames)[: ro.n_frames][::5]
    if controls is not None and controls.population is not None:
        target = float(controls.population)  # type: ignore[arg-type]
    else:
        s = scenes.load("campus")
        p = model.emitter.layout(s, navmesh=model.navmesh(s)).population_probs
        target = float(np.sum(np.arange(p.size) * p) / p.sum())
    return float(per_second.mean()) / target


def test_campus_crowd_follows_p(model: CrowdES) -> None:
    assert model.emitter.config.population_rule == "feedback"
    r = [_ratio(model, 600.0, seed) for seed in range(3)]
    assert abs(np.mean(r) - 1.0) < 0.1, r


def test_chain_rule_ratchets_on_campus(model: CrowdES) -> None:
    """The reason for the default: the 0.5.0 rule, still reachable, runs above P on campus."""
    em = model.emitter
    cfg = em.config
    try:
        em.config = cfg.model_copy(update={"population_rule": "chain"})
        r = [_ratio(model, 600.0, seed) for seed in range(2)]
    finally:
        em.config = cfg
    assert np.mean(r) > 1.15, r


@pytest.mark.parametrize("n", [5, 30])
def test_fixed_population_is_realised(model: CrowdES, n: int) -> None:
    for seed in range(2):
        assert abs(_ratio(model, 200.0, seed, Controls(population=n)) - 1.0) < 0.1
