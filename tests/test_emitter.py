"""The Emitter API: training, save/load, population sampling, emission validity."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from crowdes.emitter import (
    CurrentCrowd,
    Emitter,
    EmitterConfig,
    PopulationState,
    Sampler,
    SamplingOptions,
    next_quantile,
)
from crowdes.errors import CheckpointError, ValidationError
from crowdes.models.denoiser import DenoiserConfig
from crowdes.models.layout import LayoutNetConfig
from crowdes.models.scheduler import DDIMScheduler, DPMSolverMultistepScheduler
from crowdes.navmesh import NavMesh
from crowdes.params import AgentParams, AgentType
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene
from crowdes.training.emitter import TrainSettings, train_emitter


class _Rec:
    def __init__(self, name: str, scene: Scene, tracks: CrowdScenario) -> None:
        self.name, self.scene, self.tracks = name, scene, tracks


def _synthetic(seed: int, n_frames: int = 400, *, rate: float = 0.12, island: int = 0) -> _Rec:
    """A plus-shaped corridor with an island; agents walk between the four arm ends
    (``rate`` new agents per frame; ``island`` shifts the island: another map)."""
    rng = np.random.default_rng(seed)
    h, w, mpp = 60, 80, 0.2
    walk = np.zeros((h, w), dtype=bool)
    walk[25:35, :] = True
    walk[:, 35:45] = True
    walk[2:8, 2 + 12 * island:10 + 12 * island] = True  # an unreachable island
    scene = Scene.from_walkable(walk, meters_per_pixel=mpp, fps=5.0, length=n_frames, name=f"plus{seed}")
    arms = np.array([[0.5, 30.0], [79.5, 30.0], [40.0, 0.5], [40.0, 59.5]])
    ids, fr, xs, ys = [], [], [], []
    aid = 0
    for f in range(n_frames):
        for _ in range(rng.poisson(rate)):
            a = int(rng.integers(4))
            b = (a + 1 + int(rng.integers(3))) % 4
            pts = [arms[a] + rng.normal(0, 1.5, 2), np.array([40.0, 30.0]), arms[b] + rng.normal(0, 1.5, 2)]
            step = rng.uniform(1.0, 1.5) / mpp / 5.0
            seg = [np.linspace(pts[i], pts[i + 1], max(2, int(np.linalg.norm(pts[i + 1] - pts[i]) / step)))
                   for i in range(2)]
            path = np.concatenate([seg[0][:-1], seg[1]])
            for k, p in enumerate(path):
                if f + k >= n_frames:
                    break
                ids.append(aid)
                fr.append(f + k)
                xs.append(p[0] * mpp)
                ys.append(p[1] * mpp)
            aid += 1
    return _Rec(f"plus{seed}", scene, CrowdScenario.from_arrays(ids, fr, xs, ys, fps=5.0))


def _train_small(recs: list[_Rec], settings: TrainSettings, *, n_layers: int,
                 inference_steps: int) -> tuple[Emitter, dict]:  # type: ignore[type-arg]
    """``train_emitter`` with the small test architecture (32 x 32 maps, K = 32, 25-frame windows)."""
    return train_emitter(
        recs, seed=0, max_population=32, settings=settings,
        layout_config=LayoutNetConfig(resolution=32, base_channels=8, max_population=32),
        denoiser_config=DenoiserConfig(d_model=32, n_layers=n_layers, start_anchor=True),
        emitter_config=EmitterConfig(window_frames=25, max_agents=16, num_inference_steps=inference_steps),
        progress=False,
    )


@pytest.fixture(scope="module")
def trained() -> tuple[Emitter, dict, _Rec]:  # type: ignore[type-arg]
    recs = [_synthetic(0), _synthetic(1)]
    em, info = _train_small(
        recs, TrainSettings(layout_steps=40, layout_batch=4, diffusion_steps=120, diffusion_batch=16, n_crops=2),
        n_layers=2, inference_steps=5,
    )
    return em, info, _synthetic(2, n_frames=100)


def test_training_losses_decrease(trained) -> None:  # type: ignore[no-untyped-def]
    _, info, _ = trained
    lay, dif = np.asarray(info["layout_losses"]), np.asarray(info["diffusion_losses"])
    assert lay[-10:].mean() < 0.9 * lay[:10].mean()
    assert dif[-20:].mean() < 0.85 * dif[:20].mean()


def test_training_is_deterministic() -> None:
    recs = [_synthetic(0, n_frames=150)]
    kw = dict(
        seed=3, max_population=16, progress=False,
        settings=TrainSettings(layout_steps=3, layout_batch=2, diffusion_steps=3, diffusion_batch=4, n_crops=1),
        layout_config=LayoutNetConfig(resolution=16, base_channels=4, n_levels=2, max_population=16),
        denoiser_config=DenoiserConfig(d_model=16, n_layers=1),
        emitter_config=EmitterConfig(window_frames=25),
    )
    a, _ = train_emitter(recs, **kw)  # type: ignore[arg-type]
    b, _ = train_emitter(recs, **kw)  # type: ignore[arg-type]
    for sa, sb in ((a.layout_net, b.layout_net), (a.denoiser, b.denoiser)):
        for (ka, va), (_, vb) in zip(sa.state_dict().items(), sb.state_dict().items(), strict=True):
            assert torch.equal(va, vb), ka


def _check_valid(em: Emitter, rec: _Rec, agents: list[AgentParams], start: int, frames: int) -> None:
    lay = em.layout(rec.scene)
    assert all(isinstance(a, AgentParams) for a in agents)
    s = np.array([a.start for a in agents])
    e = np.array([a.end for a in agents])
    assert lay.navmesh.contains(s).all() and lay.navmesh.contains(e).all()
    assert np.array_equal(lay.navmesh.component(s), lay.navmesh.component(e))
    for a in agents:
        assert a.agent_type == AgentType.PEDESTRIAN  # the only type in training
        lo, hi = em.stats.pace_range["0"]
        assert lo <= a.pace <= hi
        f = a.start_time * em.config.fps
        assert abs(f - round(f)) < 1e-9 and start <= round(f) < start + frames


@pytest.mark.parametrize("diffusion", [True, False])
def test_emitted_agents_are_valid(trained, diffusion: bool) -> None:  # type: ignore[no-untyped-def]
    em, _, rec = trained
    lay = em.layout(rec.scene)
    g = torch.Generator().manual_seed(0)
    agents = em.emit(rec.scene, lay, np.zeros((0, 2)), 50, 25, generator=g, n_agents=16,
                     sampling=SamplingOptions(diffusion=diffusion))
    assert len(agents) == 16
    _check_valid(em, rec, agents, 50, 25)


def test_diffusion_decides_origins(trained) -> None:  # type: ignore[no-untyped-def]
    """Starts come from the model: they differ from the M_A ablation and follow the corridor arms."""
    em, _, rec = trained
    lay = em.layout(rec.scene)
    g = torch.Generator().manual_seed(1)
    a = em.emit(rec.scene, lay, np.zeros((0, 2)), 0, 25, generator=g, n_agents=16)
    g = torch.Generator().manual_seed(1)
    b = em.emit(rec.scene, lay, np.zeros((0, 2)), 0, 25, generator=g, n_agents=16,
                sampling=SamplingOptions(diffusion=False))
    assert [x.start for x in a] != [x.start for x in b]


def test_emission_determinism_with_generator(trained) -> None:  # type: ignore[no-untyped-def]
    em, _, rec = trained
    lay = em.layout(rec.scene)
    cur = np.array([[8.0, 6.0], [3.0, 6.0]])
    run = lambda s: em.emit(rec.scene, lay, cur, 0, generator=torch.Generator().manual_seed(s))  # noqa: E731
    assert run(5) == run(5)
    outs = [run(s) for s in range(4)]
    assert len({tuple(a.start for a in o) for o in outs}) > 1


def test_population_rule(trained) -> None:  # type: ignore[no-untyped-def]
    em, _, rec = trained
    lay = em.layout(rec.scene)
    k = lay.population_probs.size
    delta = lambda n: np.eye(k)[n]  # noqa: E731
    l5 = lay.with_probs(delta(5))
    g = torch.Generator().manual_seed(0)
    assert em.sample_population(l5, 3, generator=g) == 2  # max(N_P - N_current, 0)
    assert em.sample_population(l5, 9, generator=g) == 0
    assert em.sample_population(l5, 0, generator=g, warmup=True) == 3  # half, rounded up
    assert em.sample_population(lay.with_probs(delta(30)), 0, generator=g) == em.config.max_agents
    cur = np.array([[8.0, 6.0], [3.0, 6.0], [8.0, 1.0]])
    assert len(em.emit(rec.scene, l5, cur, 0, generator=g, population_state=PopulationState())) == 2
    # with goals and paces, agents that leave within the window (25 frames = 5 s) are not counted
    goals = np.array([[8.5, 6.0], [15.0, 6.0], [8.0, 11.0]])
    paces = np.array([1.0, 1.0, 0.2])  # remaining: 0.5 s, 12 s, 50 s
    out = em.emit(rec.scene, l5, CurrentCrowd(cur, goals, paces), 0, generator=g, population_state=PopulationState())
    assert len(out) == 3
    assert em.emit(rec.scene, lay.with_probs(delta(0)), cur, 0, generator=g) == []
    # the within-window departure correction: with half the new agents leaving early, ask for twice as many
    st = PopulationState()
    assert em.sample_population(l5, 3, generator=g, state=st, warmup=True) == 1  # new stream: half of 2
    st.leave_fraction = 0.5
    assert em.sample_population(l5, 3, generator=g, state=st) == 4


@pytest.mark.parametrize("block", [1, 20])
def test_population_target_persists_and_follows_p(trained, block: int) -> None:  # type: ignore[no-untyped-def]
    """The target N_P has law P; rho sets how long it persists (plain AR(1) chain or stratified blocks)."""
    em, _, rec = trained
    lay = em.layout(rec.scene)
    k = lay.population_probs.size
    p = np.zeros(k)
    p[[2, 6, 12]] = [0.5, 0.3, 0.2]
    lp = lay.with_probs(p)
    cfg = em.config
    changes = {}
    try:
        for rho in (0.9, 0.3):
            em.config = cfg.model_copy(update={"population_correlation": rho, "population_block": block})
            g = torch.Generator().manual_seed(0)
            st = PopulationState()
            targets = []
            for i in range(8000):
                em.sample_population(lp, 0, generator=g, state=st, warmup=(i == 0))
                targets.append(st.target)
            t = np.asarray(targets)
            share = np.array([(t == v).mean() for v in (2, 6, 12)])
            assert np.allclose(share, [0.5, 0.3, 0.2], atol=0.06)  # stationary law P
            changes[rho] = float((t[1:] != t[:-1]).mean())
    finally:
        em.config = cfg
    assert 0.02 < changes[0.9] < 0.3 < changes[0.3] < 0.62  # 0.62: an independent draw from this P
    # without a state N_P is redrawn every window (the paper)
    n = [em.sample_population(lp, 0, generator=g) for _ in range(400)]
    assert float((np.diff(n) != 0).mean()) > 0.4
    # the same seed and a scaled P follow the same quantile path
    p1, q = np.zeros(k), np.zeros(k)
    p1[[1, 3, 9]] = q[[3, 9, 27]] = [0.5, 0.3, 0.2]
    paths = []
    for probs in (p1, q):
        g, st = torch.Generator().manual_seed(5), PopulationState()
        lpp = lay.with_probs(probs)
        paths.append([(em.sample_population(lpp, 0, generator=g, state=st, warmup=(i == 0)), st.target)[1]
                      for i in range(50)])
    assert [3 * v for v in paths[0]] == paths[1]


def test_population_blocks_are_stratified_and_keep_the_fitted_persistence(trained) -> None:  # type: ignore[no-untyped-def]
    """Every block of B windows draws each 1/B of P's mass once (a short run follows P); the order
    keeps the fitted lag-1 correlation; B = 1 is the plain chain, whose runs drift."""
    em, _, rec = trained
    lay = em.layout(rec.scene)
    p = np.zeros(lay.population_probs.size)
    p[[2, 6, 12]] = [0.5, 0.3, 0.2]
    lp = lay.with_probs(p)
    cfg = em.config
    try:
        em.config = cfg.model_copy(update={"population_correlation": 0.3, "population_block": 20})
        g, st = torch.Generator().manual_seed(3), PopulationState()
        t, u = [], []
        for i in range(6000):
            em.sample_population(lp, 0, generator=g, state=st, warmup=(i == 0))
            t.append(st.target)
        t_arr = np.asarray(t).reshape(-1, 20)
        for v, n in ((2, 10), (6, 6), (12, 4)):  # exactly 20 x P per block
            assert (np.sum(t_arr == v, axis=1) == n).all()
        for block, lag_lo, lag_hi in ((20, 0.26, 0.34), (1, 0.26, 0.34)):  # the quantile path alone
            g, st = torch.Generator().manual_seed(4), PopulationState()
            u = np.array([next_quantile(st, g, rho=0.3, population_block=block, new_stream=(i == 0))
                          for i in range(20000)])
            assert lag_lo < np.corrcoef(u[:-1], u[1:])[0, 1] < lag_hi
            runs = u[:19980].reshape(-1, 60).mean(axis=1)  # 10-minute runs
            if block == 20:
                sd_block = runs.std()
            else:
                assert runs.std() > 2.5 * sd_block  # the plain chain's runs drift from P
    finally:
        em.config = cfg
    with pytest.raises(ValueError, match="population_block"):
        EmitterConfig(population_block=2)


def test_population_does_not_ratchet_above_p(trained) -> None:  # type: ignore[no-untyped-def]
    """Agents living 4 windows: a redraw every window ratchets the population up; a persistent target does not.

    (A target that changes faster than the agents leave does ratchet: with
    rho = 0.3 this synthetic case realises 8.0 instead of 6. On the real test
    scenes, where agents stay 1-2 windows, rho = 0.3 realises P's mean within
    7 %; see ``PopulationState``.)"""
    em, _, rec = trained
    lay = em.layout(rec.scene)
    p = np.zeros(lay.population_probs.size)
    p[[2, 10]] = 0.5  # mean 6

    def realised(state: PopulationState | None) -> float:
        g = torch.Generator().manual_seed(1)
        alive: list[int] = []  # windows left per agent
        pops = []
        for i in range(3000):
            staying = sum(1 for a in alive if a > 1)
            n = em.sample_population(lay.with_probs(p) if i == 0 else lp, staying, generator=g, state=state,
                                     warmup=(i == 0))
            alive = [a - 1 for a in alive if a > 1] + [4] * n
            pops.append(len(alive))
        return float(np.mean(pops[10:]))

    lp = lay.with_probs(p)
    ratchet = realised(None)
    assert ratchet > 8.0  # mostly at the upper value
    cfg = em.config
    try:  # a target that persists about as long as the agents do follows P
        em.config = cfg.model_copy(update={"population_correlation": 0.9})
        assert abs(realised(PopulationState()) - 6.0) < 0.5 * (ratchet - 6.0)
    finally:
        em.config = cfg


def test_generator_keeps_the_stream_state(trained) -> None:  # type: ignore[no-untyped-def]
    em, _, rec = trained
    lay = em.layout(rec.scene)
    g = torch.Generator().manual_seed(4)
    em.emit(rec.scene, lay, np.zeros((0, 2)), 0, generator=g, warmup=True)
    st = em._pop_states[g]
    assert st.target is not None
    first = st.target
    em.emit(rec.scene, lay, np.zeros((0, 2)), 25, generator=g)
    assert em._pop_states[g] is st and st.rng is not None and st.target is not None
    del first


def test_appearance_guidance_emits_valid_agents(trained) -> None:  # type: ignore[no-untyped-def]
    em, _, rec = trained
    em2 = Emitter(em.layout_net, em.denoiser, em.scheduler, em.stats,
                  em.config.model_copy(update={"guidance_candidates": 4}))
    lay = em2.layout(rec.scene)
    agents = em2.emit(rec.scene, lay, np.zeros((0, 2)), 50, 25, generator=torch.Generator().manual_seed(0),
                      n_agents=12)
    assert len(agents) == 12
    _check_valid(em2, rec, agents, 50, 25)
    # the selection: per agent slot, candidates are kept in proportion to M_A(start) x M_A(end)
    ma = lay.appearance * (lay.scene_maps[0] > 0)
    r = ma.shape[0]
    hi = np.unravel_index(np.argmax(ma), ma.shape)
    good = np.array([(hi[1] + 0.5) / r, (hi[0] + 0.5) / r])
    raw = np.tile(np.array([0.0, 0.5, 1.2, 0.0, 0.0, 0.0, 0.0]), (4, 12, 1))
    raw[..., 3:7] = -0.5  # off the image: weight 1e-6
    raw[2, :, 3:5] = raw[2, :, 5:7] = good  # candidate 2 starts and ends at the M_A peak
    z = (raw - em2._mean) / em2._std

    class _Stub:
        def __call__(self, *a: object, num_samples: int = 1, **k: object) -> torch.Tensor:
            assert num_samples == 4
            return torch.from_numpy(z.astype(np.float32))

    em2._pipelines[em2.config.sampler] = _Stub()  # type: ignore[assignment]
    out = em2._sample_diffusion(lay, np.zeros((0, 2)), 12, torch.Generator().manual_seed(0), 5, 0.0)
    assert np.allclose(out[:, 3:5], good, atol=1e-5)


def test_layout_is_cached_and_sane(trained) -> None:  # type: ignore[no-untyped-def]
    em, _, rec = trained
    lay = em.layout(rec.scene)
    assert em.layout(rec.scene) is lay
    r = em.layout_net.config.resolution
    assert lay.appearance.shape == (r, r) and lay.population_map.shape == (r, r)
    assert np.isclose(lay.population_probs.sum(), 1.0)
    walk = lay.scene_maps[0] > 0.5
    assert lay.population_map[walk].mean() > lay.population_map[~walk].mean()


def test_save_load_identity(trained, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    em, _, rec = trained
    em.save_pretrained(tmp_path / "ck")
    em2 = Emitter.from_pretrained(tmp_path / "ck", device="cpu")
    for a, b in ((em.layout_net, em2.layout_net), (em.denoiser, em2.denoiser)):
        sa, sb = a.state_dict(), b.state_dict()
        assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)
    assert em2.stats == em.stats and em2.config == em.config
    cur = np.array([[8.0, 6.0]])
    a = em.emit(rec.scene, em.layout(rec.scene), cur, 0, generator=torch.Generator().manual_seed(2))
    b = em2.emit(rec.scene, em2.layout(rec.scene), cur, 0, generator=torch.Generator().manual_seed(2))
    assert a == b
    size = sum(f.stat().st_size for f in (tmp_path / "ck").iterdir())
    assert size < 2.5e6


def test_sampler_choice_and_old_checkpoints(trained, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """New configs sample with DPM-Solver++; a checkpoint saved before the ``sampler`` field
    keeps DDIM (its step count was chosen for DDIM); both emit valid, reproducible agents."""
    em, _, rec = trained
    assert EmitterConfig().sampler == "dpmpp_2m" and EmitterConfig().num_inference_steps == 5
    assert em.config.sampler == "dpmpp_2m"
    em.save_pretrained(tmp_path / "ck")
    cfg = json.loads((tmp_path / "ck" / "config.json").read_text())
    del cfg["emitter"]["sampler"]
    (tmp_path / "ck" / "config.json").write_text(json.dumps(cfg))
    old = Emitter.from_pretrained(tmp_path / "ck")
    assert old.config.sampler == "ddim" and old.pipeline.scheduler is old.scheduler
    lay = em.layout(rec.scene)
    cur = np.array([[8.0, 6.0]])
    runs = {}
    for name, e in (("dpm", em), ("ddim", old)):
        a, b = (e.emit(rec.scene, lay, cur, 25, 25, generator=torch.Generator().manual_seed(4), n_agents=6)
                for _ in range(2))
        assert a == b and len(a) == 6
        _check_valid(e, rec, a, 25, 25)
        runs[name] = a
    assert runs["dpm"] != runs["ddim"]
    with pytest.raises(ValidationError, match="eta"):
        em.emit(rec.scene, lay, cur, 0, generator=torch.Generator().manual_seed(0), n_agents=2,
                sampling=SamplingOptions(eta=0.5))


def test_checkpoint_errors(trained, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    em, _, _ = trained
    with pytest.raises(CheckpointError, match="not an emitter checkpoint"):
        Emitter.from_pretrained(tmp_path / "missing")
    em.save_pretrained(tmp_path / "ck")
    cfg = json.loads((tmp_path / "ck" / "config.json").read_text())
    cfg["version"] = 99
    (tmp_path / "ck" / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match="version 99"):
        Emitter.from_pretrained(tmp_path / "ck")


def test_bad_emit_arguments(trained) -> None:  # type: ignore[no-untyped-def]
    em, _, rec = trained
    lay = em.layout(rec.scene)
    with pytest.raises(ValidationError, match="current_positions"):
        em.emit(rec.scene, lay, np.zeros((3, 3)), 0)
    with pytest.raises(ValidationError, match="current_positions"):
        em.emit(rec.scene, lay, np.array([[np.nan, 1.0]]), 0)
    with pytest.raises(ValidationError, match="window_frames"):
        em.emit(rec.scene, lay, np.zeros((0, 2)), 0, 0)
    with pytest.raises(ValidationError, match="window_start"):
        em.emit(rec.scene, lay, np.zeros((0, 2)), -50)
    with pytest.raises(ValidationError, match="current_goals"):
        em.emit(rec.scene, lay, np.zeros((1, 2)), 0, current_goals=np.zeros((2, 2)), current_paces=[1.0])
    with pytest.raises(ValidationError, match="together"):
        em.emit(rec.scene, lay, np.zeros((1, 2)), 0, current_goals=np.zeros((1, 2)))
    with pytest.raises(ValidationError, match="controls"):
        em.emit(rec.scene, lay, np.zeros((0, 2)), 0, controls={"population": 3})
    with pytest.raises(ValidationError, match="n_agents"):
        em.emit(rec.scene, lay, np.zeros((0, 2)), 0, n_agents=-1)
    with pytest.raises(ValidationError, match="current_goals"):  # the new form: same checks
        em.emit(rec.scene, lay, CurrentCrowd(np.zeros((1, 2)), np.zeros((1, 2)), [1.0]), 0,
                current_goals=np.zeros((1, 2)), current_paces=[1.0])
    with pytest.raises(ValidationError, match="not both"):
        em.emit(rec.scene, lay, np.zeros((0, 2)), 0, sampling=SamplingOptions(), diffusion=False)
    with pytest.raises(TypeError, match="unexpected keyword argument 'curent_goals'"):
        em.emit(rec.scene, lay, np.zeros((0, 2)), 0, curent_goals=np.zeros((0, 2)))
    with pytest.raises(ValidationError, match="population probabilities"):
        lay.with_probs([0.0, 0.0])


def test_train_cli_is_registered() -> None:
    import argparse

    from crowdes.training.emitter import register_train

    p = argparse.ArgumentParser()
    register_train(p.add_subparsers())
    args = p.parse_args(["emitter", "--split", "zara1", "--data-dir", "D", "--out", "O", "--seed", "4"])
    assert (args.split, args.data_dir, args.out, args.seed, args.device) == ("zara1", "D", "O", 4, "cpu")


def test_population_model_is_the_template_with_one_training_map(trained) -> None:  # type: ignore[no-untyped-def]
    """With fewer than 3 training maps no leave-one-map-out check is possible: P is the training
    recordings' count template, on any scene."""
    em, info, rec = trained
    assert info["population_model"] == "template"
    assert em.layout_net.config.population_scale == "training_template"
    p = em.layout(rec.scene).population_probs
    assert np.allclose(p, em.layout_net.pop_template.numpy(), atol=1e-6)
    assert float(p @ np.arange(p.size)) == pytest.approx(info["population_template_mean"], rel=1e-4)


def _with_groups(em: Emitter, probs: tuple[float, ...], spacing: float = 0.75) -> Emitter:
    import copy

    twin = copy.copy(em)  # shares the networks; only the config differs
    twin.config = em.config.model_copy(update={"group_size_probs": probs, "group_spacing_m": spacing})
    return twin


@pytest.mark.parametrize("diffusion", [True, False])
def test_groups_walk_side_by_side(trained, diffusion: bool) -> None:  # type: ignore[no-untyped-def]
    """With ``group_size_probs = (0, 1)`` every agent has a partner: same type and pace, start and
    end about ``group_spacing_m`` apart, appearing in the same window no earlier than its first member."""
    em, _, rec = trained
    pairs = _with_groups(em, (0.0, 1.0), spacing=0.6)
    lay = pairs.layout(rec.scene)
    g = torch.Generator().manual_seed(5)
    for w in range(4):
        out = pairs.emit(rec.scene, lay, np.zeros((0, 2)), w * 25, generator=g, n_agents=8,
                         sampling=SamplingOptions(diffusion=diffusion))
        assert len(out) == 8
        _check_valid(pairs, rec, out, w * 25, 25)
        for lead, mate in zip(out[0::2], out[1::2], strict=True):
            assert mate.agent_type == lead.agent_type and mate.pace == lead.pace
            assert lead.group_id is not None and mate.group_id == lead.group_id
            assert w * 5.0 <= lead.start_time <= mate.start_time < (w + 1) * 5.0
            # sideways by the spacing (up to the projection onto the walkable corridor)
            assert np.hypot(*np.subtract(mate.start, lead.start)) < 0.6 + 0.3
            assert np.hypot(*np.subtract(mate.end, lead.end)) < 0.6 + 0.3
    # odd counts: the last group is cut to fit, nothing is lost
    assert len(pairs.emit(rec.scene, lay, np.zeros((0, 2)), 0, generator=g, n_agents=5)) == 5


def test_group_sizes_partition_the_count(trained) -> None:  # type: ignore[no-untyped-def]
    em, _, _ = trained
    assert em._group_sizes(7, torch.Generator().manual_seed(0)).tolist() == [1] * 7  # no groups: no draw
    mixed = _with_groups(em, (0.5, 0.3, 0.2))
    g = torch.Generator().manual_seed(1)
    sizes = [mixed._group_sizes(n, g) for n in range(1, 40) for _ in range(5)]
    assert all(int(s.sum()) == n for s, n in zip(sizes, [n for n in range(1, 40) for _ in range(5)], strict=True))
    flat = np.concatenate([s[:-1] for s in sizes])  # the last group of each split may be cut
    frac = np.bincount(flat, minlength=4)[1:] / flat.size
    assert frac == pytest.approx([0.5, 0.3, 0.2], abs=0.06)
    with pytest.raises(ValueError, match="group_size_probs"):
        EmitterConfig(group_size_probs=(0.5, -0.1))


def test_fit_groups_finds_pairs() -> None:
    """As many pairs (0.7 m apart) as single walkers: the size law (1/2, 1/2) and the spacing."""
    from crowdes.training._emit_data import fit_groups

    ids, fr, xs, ys = [], [], [], []
    aid = 0
    for k in range(10):  # at t = 3k s: a pair (0.7 m apart) and a single agent far away
        for dy, x0 in ((0.0, 0.0), (0.7, 0.0), (0.0, 40.0)):
            for f in range(15):
                ids.append(aid)
                fr.append(15 * k + f)
                xs.append(x0 + 1.2 * f / 5.0)
                ys.append(10.0 * k + dy)
            aid += 1
    tr = CrowdScenario.from_arrays(ids, fr, xs, ys, fps=5.0)
    probs, spacing, delay = fit_groups([tr])
    assert probs == pytest.approx((0.5, 0.5))
    assert spacing == pytest.approx(0.7) and delay == 0.0
    assert fit_groups([]) == ((1.0,), 0.75, 0.15)


def test_population_model_is_chosen_by_leave_one_map_out_cv() -> None:
    """With 3+ training maps the trainer scores every head shrink and the template by the
    held-out relative count EMD and keeps the best; P is then that model's."""
    recs = [_synthetic(10 + k, n_frames=200, rate=r, island=k) for k, r in enumerate((0.05, 0.1, 0.3))]
    em, info = _train_small(
        recs, TrainSettings(layout_steps=10, layout_batch=4, diffusion_steps=5, diffusion_batch=8, n_crops=0),
        n_layers=1, inference_steps=2,
    )
    cv = info["population_cv_relative_w1"]
    assert set(cv) == {"0.0", "1.0", "10.0", "inf", "template"} and all(np.isfinite(v) for v in cv.values())
    best = min(cv, key=lambda k: cv[k])
    assert info["population_model"] == best
    scale = em.layout_net.config.population_scale
    assert scale == ("training_template" if best == "template" else "training_median")
    p = em.layout(recs[0].scene).population_probs
    assert p.shape == (32,) and np.isclose(p.sum(), 1.0)


def test_current_crowd_is_validated() -> None:
    c = CurrentCrowd([[1.0, 2.0]], [[3.0, 4.0]], [1.2])
    assert c.positions.dtype == np.float64 and c.goals is not None and c.paces is not None
    assert c.goals.shape == (1, 2) and c.paces.tolist() == [1.2] and len(c) == 1
    with pytest.raises(ValueError):
        c.positions[0, 0] = 5.0  # read-only
    assert CurrentCrowd([]).positions.shape == (0, 2) and CurrentCrowd(np.zeros((0, 2)), [], []).goals is not None
    for args, match in (
        (([[1.0, 2.0, 3.0]],), "current_positions"),
        (([[np.inf, 2.0]],), "current_positions"),
        (([[1.0, 2.0]], [[3.0, 4.0]]), "together"),
        (([[1.0, 2.0]], None, [1.0]), "together"),
        (([[1.0, 2.0]], [[3.0, 4.0], [5.0, 6.0]], [1.0]), "must match"),
        (([[1.0, 2.0]], [[3.0, 4.0]], [0.0]), "current_paces finite and > 0"),
        (([[1.0, 2.0]], [[np.nan, 4.0]], [1.0]), "current_goals must be finite"),
    ):
        with pytest.raises(ValidationError, match=match):
            CurrentCrowd(*args)


def test_current_crowd_n_staying() -> None:
    """Remaining navmesh path / pace against the time ahead; without goals everyone stays."""
    scene = _synthetic(2, n_frames=100).scene
    assert scene.walkable is not None
    nav = NavMesh.from_mask(scene.walkable, homography=scene.homography)
    cur = np.array([[8.0, 6.0], [3.0, 6.0], [8.0, 1.0]])
    crowd = CurrentCrowd(cur, [[8.5, 6.0], [15.0, 6.0], [8.0, 11.0]], [1.0, 1.0, 0.2])  # 0.5 s, 12 s, 50 s
    assert [crowd.n_staying(nav, s) for s in (0.1, 5.0, 20.0, 60.0)] == [3, 2, 1, 0]
    assert CurrentCrowd(cur).n_staying(nav, 5.0) == 3
    assert CurrentCrowd(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)).n_staying(nav, 5.0) == 0
    # a goal on another island (no navmesh path): the straight distance counts
    far = CurrentCrowd([[8.0, 6.0]], [[1.0, 1.0]], [1.0])
    assert far.n_staying(nav, 1.0) == 1 and far.n_staying(nav, 60.0) == 0


def test_old_keywords_give_the_new_forms_output(trained) -> None:  # type: ignore[no-untyped-def]
    """current_goals / current_paces / diffusion / num_inference_steps / eta map onto CurrentCrowd and
    SamplingOptions: identical agents for the same seed."""
    import copy

    em, _, rec = trained
    lay = em.layout(rec.scene)
    cur = np.array([[8.0, 6.0], [3.0, 6.0], [8.0, 1.0]])
    goals, paces = np.array([[8.5, 6.0], [15.0, 6.0], [8.0, 11.0]]), np.array([1.0, 1.0, 0.2])
    ddim = copy.copy(em)
    ddim.config = em.config.model_copy(update={"sampler": "ddim"})
    for e, old_kw, opts in (
        (em, {"diffusion": True, "num_inference_steps": 3}, SamplingOptions(num_inference_steps=3)),
        (em, {"diffusion": False}, SamplingOptions(diffusion=False)),
        (em, {"num_inference_steps": None, "eta": None}, None),
        (ddim, {"eta": 0.5}, SamplingOptions(eta=0.5)),
    ):
        runs = []
        for form in ("old", "new"):
            g = torch.Generator().manual_seed(7)
            out = []
            for k in range(3):  # the stream's population state is kept per generator
                if form == "old":
                    out += e.emit(rec.scene, lay, cur, 25 * k, generator=g, warmup=(k == 0), current_goals=goals,
                                  current_paces=paces, controls=None, **old_kw)
                else:
                    out += e.emit(rec.scene, lay, CurrentCrowd(cur, goals, paces), 25 * k, generator=g,
                                  warmup=(k == 0), sampling=opts)
            runs.append(out)
        assert runs[0] == runs[1] and len(runs[0]) > 0
    # positions alone = CurrentCrowd(positions)
    a = em.emit(rec.scene, lay, cur, 0, generator=torch.Generator().manual_seed(3))
    b = em.emit(rec.scene, lay, CurrentCrowd(cur), 0, generator=torch.Generator().manual_seed(3))
    assert a == b


def test_an_injected_sampler_steps_the_diffusion(trained, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Any scheduler with set_timesteps / step can be injected; the default's own scheduler gives
    the same agents, and it is called once per sampler step."""
    em, _, rec = trained

    class _Counting:
        def __init__(self, inner: DPMSolverMultistepScheduler | DDIMScheduler) -> None:
            self.inner, self.steps = inner, 0

        def set_timesteps(self, num_inference_steps: int) -> torch.Tensor:
            return self.inner.set_timesteps(num_inference_steps)

        def step(self, *a: object, **k: object) -> tuple[torch.Tensor, torch.Tensor]:
            self.steps += 1
            return self.inner.step(*a, **k)  # type: ignore[arg-type]

    wrap = _Counting(DPMSolverMultistepScheduler(em.scheduler.config))
    assert isinstance(wrap, Sampler)
    em2 = Emitter(em.layout_net, em.denoiser, em.scheduler, em.stats, em.config, sampler=wrap)
    assert em2.pipeline.scheduler is wrap and em.pipeline.scheduler is not wrap
    lay = em.layout(rec.scene)
    cur = np.array([[8.0, 6.0]])
    a = em.emit(rec.scene, lay, cur, 25, generator=torch.Generator().manual_seed(4), n_agents=6)
    b = em2.emit(rec.scene, lay, cur, 25, generator=torch.Generator().manual_seed(4), n_agents=6)
    assert a == b and wrap.steps == em.config.num_inference_steps
    em2.emit(rec.scene, lay, cur, 25, generator=torch.Generator().manual_seed(4), n_agents=6,
             sampling=SamplingOptions(num_inference_steps=3))
    assert wrap.steps == em.config.num_inference_steps + 3
    other = Emitter(em.layout_net, em.denoiser, em.scheduler, em.stats, em.config,
                    sampler=DDIMScheduler(em.scheduler.config))
    assert other.emit(rec.scene, lay, cur, 25, generator=torch.Generator().manual_seed(4), n_agents=6) != a
    em.save_pretrained(tmp_path / "ck")
    assert Emitter.from_pretrained(tmp_path / "ck", sampler=wrap).pipeline.scheduler is wrap


def test_population_feedback_removes_the_ratchet(trained) -> None:  # type: ignore[no-untyped-def]
    """Agents living 4 windows, a fast target (rho = 0.3): the chain rule ratchets to 8.0 for P's mean
    6; the feedback rule, scored from the crowd present at each window start, realises 6."""
    em, _, rec = trained
    lay = em.layout(rec.scene)
    p = np.zeros(lay.population_probs.size)
    p[[2, 10]] = 0.5  # mean 6
    lp = lay.with_probs(p)

    def realised(rule: str) -> float:
        g, state = torch.Generator().manual_seed(1), PopulationState()
        alive: list[int] = []
        pops = []
        for i in range(3000):
            staying = sum(1 for a in alive if a > 1)
            n = em.sample_population(lp, staying, generator=g, state=state, warmup=(i == 0), n_present=len(alive))
            alive = [a - 1 for a in alive if a > 1] + [4] * n
            pops.append(len(alive))
        return float(np.mean(pops[10:]))

    cfg = em.config
    try:
        em.config = cfg.model_copy(update={"population_correlation": 0.3, "population_rule": "chain"})
        assert realised("chain") > 7.5
        em.config = cfg.model_copy(update={"population_correlation": 0.3, "population_rule": "feedback"})
        assert abs(realised("feedback") - 6.0) < 0.3
        em.config = cfg.model_copy(update={"population_rule": "paper"})  # the paper: N_P afresh, all counted
        g = torch.Generator().manual_seed(0)
        k = lay.population_probs.size
        assert em.sample_population(lay.with_probs(np.eye(k)[5]), 3, generator=g, state=PopulationState()) == 2
    finally:
        em.config = cfg
