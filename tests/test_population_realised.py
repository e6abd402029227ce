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

from crowdes import Controls, CrowdES, Scene, scenes
from crowdes.emitter import PopulationState
from crowdes.emitter._population import feedback_update


@pytest.fixture(scope="module")
def model() -> CrowdES:
    return CrowdES.from_pretrained()


def _ratio(model: CrowdES, duration: float, seed: int, controls: Controls | None = None,
           scene: Scene | None = None) -> float:
    s = scenes.load("campus") if scene is None else scene
    ro = model.rollout(s, duration, controls, seed=seed, fps=5)
    sc = ro.to_scenario(smoothing_s=0.0, min_distance=0.0)
    per_second = np.bincount(sc.frame, minlength=ro.n_frames)[: ro.n_frames][::5]
    if controls is not None and controls.population is not None:
        target = float(controls.population)  # type: ignore[arg-type]
    else:
        p = model.emitter.layout(s, navmesh=model.navmesh(s)).population_probs
        target = float(np.sum(np.arange(p.size) * p) / p.sum())
    return float(per_second.mean()) / target


def _street_grid() -> Scene:
    """200 m x 120 m of 8 m streets (two each way, open at the borders): trips of 2-3 min, many windows."""
    m = np.zeros((240, 400), bool)
    m[:, 50:66] = m[:, 190:206] = True
    m[60:76, :] = m[170:186, :] = True
    return Scene.from_walkable(m, meters_per_pixel=0.5, name="street_grid")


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


def test_long_trips_do_not_ratchet_the_crowd_up(model: CrowdES) -> None:
    """Where agents stay many windows the over-count drains slowly; the integral's upper clip follows their
    stay (measured with the symmetric clip: 1.26-1.33 x P on this grid over an hour)."""
    r = [_ratio(model, 1800.0, seed, scene=_street_grid()) for seed in range(2)]
    assert abs(np.mean(r) - 1.0) < 0.1, r


def test_feedback_clip_grows_with_the_stay() -> None:
    p = np.full(11, 1.0 / 11)  # P's 99th percentile: 10 agents, clip 2 x 10 agent-windows
    st = PopulationState(aimed=0, observed=100.0)
    feedback_update(st, p, 0)
    assert st.excess == pytest.approx(20.0)
    st = PopulationState(aimed=0, observed=100.0, stay_windows=3.0)
    feedback_update(st, p, 0)
    assert st.excess == pytest.approx(60.0)
    st = PopulationState(aimed=100, observed=0.0, stay_windows=3.0)  # an unreachable target: the lower clip
    feedback_update(st, p, 0)
    assert st.excess == pytest.approx(-20.0)
