"""Simulator rollout rules added in session 2: finishing at the goal, end-preserving smoothing,
annotation-kind output smoothing, the unstick rule, state draining/compaction and external agents."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from crowdes import AgentParams, CrowdScenario
from crowdes.errors import ValidationError
from crowdes.models.simulator_net import SimulatorNetConfig
from crowdes.navmesh import NavMesh
from crowdes.scene import Scene
from crowdes.simulator import RolloutRules, Simulator, annotation_kind, scene_maps
from crowdes.training.simulator import SimulatorTrainConfig, fit_output_smoothing, train_simulator


def _tracks(seed: int, n: int = 16, frames: int = 120, noise: float = 0.0) -> CrowdScenario:
    rng = np.random.default_rng(seed)
    ids, fr, xs, ys = [], [], [], []
    for a in range(n):
        y0 = (2.0 if a % 2 else 8.0) + rng.uniform(-1, 1)
        speed = rng.uniform(0.9, 1.5)
        t0 = int(rng.integers(0, frames - 40))
        t = np.arange(int(18.0 / speed * 5))
        x = 1.0 + t * speed / 5 if a % 4 < 2 else 19.0 - t * speed / 5
        y = y0 + 0.3 * np.sin(t / 7.0 + a)
        keep = t0 + t < frames
        ids += [a] * int(keep.sum())
        fr += (t0 + t)[keep].tolist()
        xs += (x[keep] + noise * rng.standard_normal(int(keep.sum()))).tolist()
        ys += (y[keep] + noise * rng.standard_normal(int(keep.sum()))).tolist()
    return CrowdScenario.from_arrays(ids, fr, xs, ys, fps=5.0)


TINY = SimulatorNetConfig(history=4, future=5, n_states=4, hidden=16, state_embed=4, map_grid=8, map_extent=8.0)


@pytest.fixture(scope="module")
def sim(block_scene: Scene, block_nav: NavMesh) -> Simulator:
    recs = [(_tracks(0, n=10, frames=80), scene_maps(block_scene), block_nav)]
    tc = SimulatorTrainConfig(epochs=100, max_steps=10, batch_size=64, lr=3e-3, seed=3, val_fraction=0.2)
    return train_simulator(recs, net_config=TINY, train_config=tc, progress=False, log=lambda s: None).simulator


class _Scripted:
    """Replaces the network: every agent walks +x at ``step`` m per frame."""

    def __init__(self, tf: int, step: float) -> None:
        self.tf, self.step = tf, step

    def __call__(self, s, idx, nav_, gen, **kw):
        for i in idx.tolist():
            s._plan[i] = s._hist[i, -1] + np.outer(np.arange(1, self.tf + 1), [self.step, 0.0])
            s._plan_out[i] = False
            s._plan_pos[i] = 0


def _scripted(sim: Simulator, rules: RolloutRules, step: float) -> Simulator:
    s = Simulator(sim.net, rules=rules)
    s._plan = _Scripted(sim.config.future, step)  # type: ignore[method-assign]
    return s


def test_finish_at_goal_ends_on_the_goal(sim: Simulator, block_scene: Scene, block_nav: NavMesh) -> None:
    agent = [AgentParams(pace=1.5, start_time=0.0, start=(2.0, 2.0), end=(6.05, 2.0), agent_id=0)]
    on = _scripted(sim, RolloutRules(smoothing_s=0.0, warm_start=False), 0.3)
    off = _scripted(sim, RolloutRules(smoothing_s=0.0, warm_start=False, finish_at_goal=False), 0.3)
    tr_on = next(iter(on.simulate(agent, block_scene, block_nav, n_frames=40).agents()))
    tr_off = next(iter(off.simulate(agent, block_scene, block_nav, n_frames=40).agents()))
    # without the rule the track stops 0.5 m short (x = 5.6); with it, it walks on to the goal
    assert abs(tr_off.xy[-1, 0] - 5.6) < 1e-9
    np.testing.assert_allclose(tr_on.xy[-1], [6.05, 2.0], atol=1e-9)
    steps = np.linalg.norm(np.diff(tr_on.xy, axis=0), axis=1)
    assert steps.max() <= 1.5 / 5 + 1e-9  # the final walk is at the pace (0.3 m per frame)
    np.testing.assert_array_equal(np.diff(tr_on.frames), 1)


def test_annotation_kind_and_smoothing_table(sim: Simulator, tmp_path) -> None:
    class Rec:
        def __init__(self, *src: str) -> None:
            self.sources = src

    assert annotation_kind(Rec("a/ETH/seq_hotel/obsmat.txt", "a/H.txt")) == "obsmat"
    assert annotation_kind(Rec("a/UCY/zara01/annotation.vsp")) == "spline"
    assert annotation_kind(Rec("sdd/annotations.txt")) is None
    s = Simulator(sim.net, rules=RolloutRules(smoothing_s=0.2))
    assert s.smoothing_for("obsmat") == 0.2  # no table: the rule
    s.meta["output_smoothing"] = {"obsmat": 0.0, "spline": 0.15, "default": 0.15, "scores": {"obsmat": [1.0]}}
    assert s.smoothing_for("obsmat") == 0.0 and s.smoothing_for("spline") == 0.15
    assert s.smoothing_for(None) == 0.2
    with pytest.raises(ValidationError):
        s.smoothing_for("nope")
    s.save_pretrained(tmp_path / "ck")
    back = Simulator.from_pretrained(tmp_path / "ck")
    assert back.output_smoothing == {"obsmat": 0.0, "spline": 0.15, "default": 0.15}


def test_fit_output_smoothing_prefers_less_smoothing_for_noisy_annotations(
    sim: Simulator, block_scene: Scene, block_nav: NavMesh
) -> None:
    class Rec:
        def __init__(self, name: str, tracks: CrowdScenario, src: str) -> None:
            self.name, self.tracks, self.sources = name, tracks, (src,)
            self.scene, self.native_fps = block_scene, 5.0

        def at_fps(self, fps: float) -> Rec:
            assert fps == 5.0
            return self

    noisy = Rec("noisy", _tracks(5, n=8, frames=80, noise=0.08), "x/obsmat.txt")
    smooth = Rec("smooth", _tracks(5, n=8, frames=80), "x/annotation.vsp")
    grid = (0.0, 0.1, 0.2, 0.4)
    out = fit_output_smoothing(sim, [noisy, smooth], grid=grid)
    assert set(out) >= {"obsmat", "spline", "default", "scores"}
    assert out["obsmat"] in grid and out["spline"] in grid
    assert out["obsmat"] <= out["spline"]
    assert len(out["scores"]["obsmat"]) == len(grid)


def test_unstick_samples_walking_states(sim: Simulator, block_scene: Scene, block_nav: NavMesh) -> None:
    s = Simulator(sim.net, rules=RolloutRules(temperature=5.0, stickiness=0.0))
    walk = s._walking_states().numpy()
    st = s.init_state(block_scene)
    agents = [AgentParams(pace=1.0, start_time=0.0, start=(1.0 + 0.5 * i, 2.0), end=(19.0, 2.0)) for i in range(12)]
    s.add_agents(st, agents, block_nav)
    s.step(st, block_nav, generator=torch.Generator().manual_seed(0), n_frames=1)
    idx = np.flatnonzero(np.isin(st.slot_ids(), st.active().ids))
    act = st.active()
    cnav = block_nav.control_points(act.positions, act.goals, act.paces * s.config.nav_horizon_s)
    s._plan(st, idx, cnav, torch.Generator().manual_seed(1), stuck=np.ones(idx.size, bool))
    assert walk[st._prev_state[idx]].all()  # _plan's private output


def test_drain_rows_and_compact(sim: Simulator, block_scene: Scene, block_nav: NavMesh) -> None:
    st = sim.init_state(block_scene)
    agents = [
        AgentParams(pace=1.2, start_time=0.0, start=(1.0, 2.0), end=(3.0, 2.0), agent_id=0),  # arrives soon
        AgentParams(pace=1.2, start_time=0.0, start=(1.0, 8.0), end=(19.0, 8.0), agent_id=1),
    ]
    sim.add_agents(st, agents, block_nav)
    g = torch.Generator().manual_seed(0)
    rows = []
    for _ in range(8):
        sim.step(st, block_nav, generator=g, n_frames=5)
        rows += st.drain_rows()
        assert st.drain_rows() == []
        st.compact()
        held = st.slot_ids()
        assert held.size == st.n_active + st.n_pending  # nobody gone is left
        assert all(st.agent_params(i) is not None for i in held.tolist())
    ids = np.concatenate([r[0] for r in rows])
    assert 0 in ids and 0 not in st.slot_ids()  # agent 0 left and was compacted away
    assert st.agent_params(0) is None
    # the same seed without draining gives the same rows
    st2 = sim.init_state(block_scene)
    sim.add_agents(st2, agents, block_nav)
    sim.step(st2, block_nav, generator=torch.Generator().manual_seed(0), n_frames=40)
    a = np.concatenate([r[3] for r in rows])
    b = np.concatenate([r[3] for r in st2.drain_rows()])
    np.testing.assert_array_equal(a, b)


def test_set_external_agents(sim: Simulator, block_scene: Scene, block_nav: NavMesh) -> None:
    s = Simulator(sim.net, rules=RolloutRules(min_separation=0.5, smoothing_s=0.0))
    st = s.init_state(block_scene)
    s.add_agents(st, [AgentParams(pace=1.0, start_time=0.0, start=(1.0, 2.0), end=(19.0, 2.0), agent_id=0)], block_nav)
    # ids < 0 stay allowed for explicit agents
    s.add_agents(st, [AgentParams(pace=1.0, start_time=0.0, start=(1.0, 8.0), end=(19.0, 8.0), agent_id=-7)], block_nav)
    ids = s.set_external(st, [[5.0, 2.0], [30.0, 30.0]], [[-1.0, 0.0], [0.0, 0.0]])  # one far outside the image
    assert ids.tolist() == [-1, -2]
    g = torch.Generator().manual_seed(0)
    for _ in range(15):
        s.step(st, block_nav, generator=g, n_frames=1)
    assert np.isin([-1, -2], st.slot_ids()).all()  # never retired, even outside the image
    e1 = np.flatnonzero(st.slot_ids() == -1)[0]
    np.testing.assert_allclose(st._hist[e1, -1], [5.0 - 14 / 5.0, 2.0])  # exactly on its line, never pushed
    np.testing.assert_allclose(np.diff(st._hist[e1, :, 0]), -0.2)  # with a consistent history
    sc = st.to_scenario()
    assert set(sc.agent_ids.tolist()) <= {0, -7}  # external agents are not emitted
    assert st.n_active == 2
    # crowd agents keep the separation from external agents
    crowd = {t.agent_id: t for t in sc.agents()}[0]
    ext_x = 5.0 - crowd.frames / 5.0
    d = np.hypot(crowd.xy[:, 0] - ext_x, crowd.xy[:, 1] - 2.0)
    assert d.min() > 0.45
    # same count: moved in place (history kept); other count: replaced; empty: removed
    held = st.slot_ids().size
    assert s.set_external(st, [[6.0, 2.0], [30.0, 30.0]]).tolist() == [-1, -2]
    assert st.slot_ids().size == held  # moved in place
    assert s.set_external(st, [[6.0, 2.0]]).tolist() == [-1]
    assert np.isin(st.slot_ids(), [-1, -2]).sum() == 1
    assert s.set_external(st, np.zeros((0, 2))).tolist() == []
    assert not np.isin(st.slot_ids(), [-1, -2]).any()
    with pytest.raises(ValidationError):
        s.set_external(st, [[1.0, np.nan]])
    with pytest.raises(ValidationError):
        s.set_external(st, [[1.0, 2.0]], [[1.0, 2.0], [0.0, 0.0]])


def test_phase_align_replans_everyone_together(sim: Simulator, block_scene: Scene, block_nav: NavMesh) -> None:
    tf = sim.config.future
    agents = [AgentParams(pace=1.0, start_time=0.2 * k, start=(1.0, 1.0 + 0.9 * k), end=(19.0, 1.0 + 0.9 * k))
              for k in range(7)]  # entering at frames 0..6: every phase of T_f = 5
    calls: dict[bool, list[int]] = {}
    for align in (False, True):
        s = Simulator(sim.net, rules=RolloutRules(phase_align=align))
        frames: list[int] = []
        orig = s._plan

        def spy(st, idx, nav_, gen, _o=orig, _f=frames, **kw):  # type: ignore[no-untyped-def]
            _f.append(st.frame)
            return _o(st, idx, nav_, gen, **kw)

        s._plan = spy  # type: ignore[method-assign]
        st = s.init_state(block_scene)
        s.add_agents(st, agents, block_nav)
        s.step(st, block_nav, generator=torch.Generator().manual_seed(0), n_frames=40)
        calls[align] = frames
        assert st.to_scenario().n_agents == 7
    # entering agents are planned ahead with everyone: network calls only at multiples of T_f
    assert all(f % tf == 0 for f in calls[True])
    assert len(calls[True]) < len(calls[False])


def test_tracks_ahead_follow_plans_and_entry_lines(sim: Simulator, block_scene: Scene, block_nav: NavMesh) -> None:
    """An agent planned ahead sees its neighbours where they will be at its entry frame."""
    s = Simulator(sim.net, rules=RolloutRules(phase_align=True, min_separation=0.0, smoothing_s=0.0))
    th = s.config.history
    g = torch.Generator().manual_seed(0)
    st = s.init_state(block_scene)
    s.add_agents(st, [AgentParams(pace=1.0, start_time=0.0, start=(1.0, y), end=(19.0, y)) for y in (2.0, 8.0)], block_nav)
    s.step(st, block_nav, generator=g, n_frames=2)  # frames 0, 1
    s.add_agents(st, [AgentParams(pace=1.2, start_time=0.8, start=(2.0, 5.0), end=(6.0, 5.0))], block_nav)  # enters at 4
    seen = []
    orig = s._tracks_ahead

    def spy(st_, n):  # type: ignore[no-untyped-def]
        seen.append((st_.frame, n, orig(st_, n + 2)))
        return orig(st_, n)

    s._tracks_ahead = spy  # type: ignore[method-assign]
    s.step(st, block_nav, generator=g, n_frames=3)  # frames 2, 3, 4; planned ahead at frame 2
    assert [(f, n) for f, n, _ in seen] == [(2, 2)]
    slots, xy, _, alive = seen[0][2]
    for k, slot in enumerate(slots.tolist()):  # no pushes here: the tracks are exact
        np.testing.assert_allclose(st._hist[slot], xy[k, 2 : 2 + th], atol=1e-9)
    pend = int(np.flatnonzero(slots == slots[-1])[0])  # the entrant is the last slot
    assert alive[pend].tolist() == [False, False, True, True, True]
    steps = np.linalg.norm(np.diff(xy[pend, th + 1 :], axis=0), axis=1)  # after entering: on at its pace
    np.testing.assert_allclose(steps, 1.2 / s.config.fps, rtol=1e-9)


def test_separation_kernel_matches_pairwise_reference() -> None:
    from crowdes.simulator._kernels import separate_kernel as _separate_kernel

    rng = np.random.default_rng(0)
    sep = 0.3
    for n in (2, 7, 40):
        p = rng.uniform(0, 1.5, (n, 2))
        fixed = rng.uniform(0, 1.5, (3, 2))
        ref = p.copy()
        for _ in range(3):  # all pairs, the previous vectorised rule
            d = ref[:, None] - ref[None]
            dist = np.sqrt((d**2).sum(-1))
            close = np.triu(dist <= sep, 1)
            df = ref[:, None] - fixed[None]
            distf = np.sqrt((df**2).sum(-1))
            if not close.any() and not (distf < sep).any():
                break
            i, j = np.nonzero(close)
            w = (0.5 * (sep - dist[i, j]))[:, None] * d[i, j] / dist[i, j, None]
            push = np.zeros_like(ref)
            np.add.at(push, i, w)
            np.add.at(push, j, -w)
            ii, jj = np.nonzero(distf < sep)
            np.add.at(push, ii, (sep - distf[ii, jj])[:, None] * df[ii, jj] / distf[ii, jj, None])
            ref = ref + push
        np.testing.assert_allclose(_separate_kernel(p, fixed, sep), ref, atol=1e-12)
    np.testing.assert_array_equal(_separate_kernel(p, np.zeros((0, 2)), 0.0), p)  # off


# ----------------------------------------------------------------- the state API
def test_state_add_active_remove_and_slot_ids(sim: Simulator, block_scene: Scene, block_nav: NavMesh) -> None:
    st = sim.init_state(block_scene)
    assert st.frame == 0 and st.slot_ids().tolist() == [] and st.active().ids.size == 0
    agents = [AgentParams(pace=1.2, start_time=0.0, start=(1.0, 2.0), end=(19.0, 2.0)),
              AgentParams(pace=0.9, start_time=1.0, start=(1.0, 8.0), end=(19.0, 8.0), agent_id=5, agent_type=1)]
    assert st.add_agents(agents, block_nav) == [0, 5]
    assert sim.add_agents(st, [AgentParams(pace=1.0, start_time=9.0, start=(2.0, 8.0), end=(9.0, 8.0))],
                          block_nav) == [6]
    with pytest.raises(ValidationError, match="already"):
        st.add_agents([agents[1]], block_nav)
    assert st.slot_ids().tolist() == [0, 5, 6] and st.n_pending == 3
    assert st.agent_params(5) == agents[1] and st.agent_params(0).agent_id == 0 and st.agent_params(99) is None
    res = sim.step(st, block_nav, generator=torch.Generator().manual_seed(0), n_frames=1)
    assert st.frame == 1
    assert res.arrived.tolist() == [0] and res.arrival_frames.tolist() == [0] and res.departed.tolist() == []
    assert res.rows is not None and res.rows[0].tolist() == [0]
    act = st.active()
    assert act.ids.tolist() == [0] and act.types.tolist() == [0]
    np.testing.assert_array_equal(act.positions, [[res.rows[3][-1], res.rows[4][-1]]])
    np.testing.assert_array_equal(act.goals, [[19.0, 2.0]])
    np.testing.assert_array_equal(act.paces, [1.2])
    act.positions[:] = 99.0  # a copy
    assert st.active().positions[0, 0] != 99.0
    with pytest.raises(AttributeError):
        act.ids = np.zeros(0)  # type: ignore[misc]
    # agent 5 enters at frame 5: it arrives in the step that simulates frame 5
    res = sim.step(st, block_nav, generator=torch.Generator().manual_seed(1), n_frames=5)
    assert res.arrived.tolist() == [5] and res.arrival_frames.tolist() == [5]
    assert st.drain_rows()[-1][0].tolist() == res.rows[0].tolist()
    # remove: only crowd agents still there, in slot order; a second call finds nothing
    assert st.remove_agents([6, 77, 5]) == [5, 6]
    assert st.remove_agents([5]) == [] and st.remove_agents(0) == [0]
    assert st.slot_ids().tolist() == [0, 5, 6]  # gone, not compacted yet
    assert st.n_active == 0 and st.n_pending == 0
    res = sim.step(st, block_nav, n_frames=2)
    assert res.rows is None and res.departed.tolist() == []  # removed before the step
    assert st.compact() == 3 and st.slot_ids().tolist() == []
    for bad in ([True], [-1], ["3"], [1.5], [2, None]):
        with pytest.raises(ValidationError, match="integers >= 0"):
            st.remove_agents(bad)  # type: ignore[arg-type]


def test_step_result_departures(sim: Simulator, block_scene: Scene, block_nav: NavMesh) -> None:
    s = _scripted(sim, RolloutRules(smoothing_s=0.0, warm_start=False), 0.3)
    st = s.init_state(block_scene)
    st.add_agents([AgentParams(pace=1.5, start_time=0.0, start=(2.0, 2.0), end=(4.0, 2.0), agent_id=3),
                   AgentParams(pace=1.5, start_time=0.0, start=(2.0, 8.0), end=(12.0, 8.0), agent_id=4)], block_nav)
    assert st.set_external([[10.0, 9.5]]).tolist() == [-1]
    departed = []
    for _ in range(6):
        departed += s.step(st, block_nav, n_frames=3).departed.tolist()
    assert departed == [3]  # externals never depart; agent 4 is still walking
    assert st.active().ids.tolist() == [4]
    assert st.to_scenario().agent_ids.tolist() == [3, 4]


def test_rules_are_passed_per_call(sim: Simulator, block_scene: Scene, block_nav: NavMesh) -> None:
    agents = [AgentParams(pace=1.0, start_time=0.2 * k, start=(1.0, 1.0 + 0.9 * k), end=(19.0, 1.0 + 0.9 * k))
              for k in range(5)]
    other = RolloutRules(phase_align=True, min_separation=0.6, temperature=0.8)
    shared = Simulator(sim.net)
    before = shared.rules
    own = Simulator(sim.net, rules=other)
    out = []
    for s, rules in ((shared, other), (own, None), (shared, None)):
        st = s.init_state(block_scene)
        st.add_agents(agents, block_nav)
        res = s.step(st, block_nav, generator=torch.Generator().manual_seed(0), n_frames=30, rules=rules)
        assert res.rows is not None
        out.append(res.rows)
    assert shared.rules is before  # never assigned
    for a, b in zip(out[0], out[1], strict=True):
        np.testing.assert_array_equal(a, b)  # the call's rules = a simulator built with them
    assert not all(np.array_equal(a, b) for a, b in zip(out[0], out[2], strict=True))


def test_to_scenario_smoothing_is_smooth_tracks(sim: Simulator, block_scene: Scene, block_nav: NavMesh) -> None:
    from crowdes.scenario import smooth_tracks

    st = sim.init_state(block_scene)
    st.add_agents([AgentParams(pace=1.2, start_time=0.0, start=(1.0, y), end=(19.0, y)) for y in (2.0, 8.0)],
                  block_nav)
    sim.step(st, block_nav, generator=torch.Generator().manual_seed(0), n_frames=30)
    raw = st.to_scenario()
    for nav in (None, block_nav):
        a = st.to_scenario(smoothing_s=0.3, navmesh=nav)
        b = smooth_tracks(raw, 0.3, navmesh=nav)
        for col in ("agent_id", "agent_type", "frame", "x", "y"):
            assert getattr(a, col).tobytes() == getattr(b, col).tobytes()
        assert dict(a.params) == dict(b.params) and len(a.params) == 2
