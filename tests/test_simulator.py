"""Learned simulator: geometry, behaviour states, samples, training, rollout rules."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from crowdes import AgentParams, CrowdScenario
from crowdes.errors import CheckpointError
from crowdes.models.simulator_net import SimulatorNetConfig
from crowdes.navmesh import NavMesh
from crowdes.scene import Scene
from crowdes.simulator import (
    RolloutRules,
    Simulator,
    agent_frames,
    agent_params_from_tracks,
    assign_states,
    fit_states,
    gather_neighbours,
    scene_maps,
    to_local,
    to_world,
)
from crowdes.training._sim_data import build_samples, fit_state_model
from crowdes.training.simulator import SimulatorTrainConfig, train_simulator


def _tracks(seed: int, n: int = 24, frames: int = 160) -> CrowdScenario:
    """Agents crossing left <-> right in two lanes (above / below the block), 5 fps."""
    rng = np.random.default_rng(seed)
    ids, fr, xs, ys = [], [], [], []
    for a in range(n):
        lane = 2.0 if a % 2 else 8.0
        y0 = lane + rng.uniform(-1, 1)
        speed = rng.uniform(0.9, 1.5)
        t0 = int(rng.integers(0, frames - 40))
        length = int(18.0 / speed * 5)
        t = np.arange(length)
        x = 1.0 + t * speed / 5
        if a % 4 >= 2:
            x = 19.0 - t * speed / 5
        y = y0 + 0.3 * np.sin(t / 7.0 + a)
        keep = t0 + t < frames
        ids += [a] * int(keep.sum())
        fr += (t0 + t)[keep].tolist()
        xs += x[keep].tolist()
        ys += y[keep].tolist()
    return CrowdScenario.from_arrays(ids, fr, xs, ys, fps=5.0)


TINY = SimulatorNetConfig(history=4, future=5, n_states=4, hidden=16, state_embed=4, map_grid=8, map_extent=8.0)


@pytest.fixture(scope="module")
def trained(block_scene: Scene, block_nav: NavMesh):
    recs = [(_tracks(0), scene_maps(block_scene), block_nav), (_tracks(1), scene_maps(block_scene), block_nav)]
    tc = SimulatorTrainConfig(epochs=100, max_steps=40, batch_size=64, lr=3e-3, seed=3, val_fraction=0.2)
    return train_simulator(recs, net_config=TINY, train_config=tc, progress=False, log=lambda s: None)


# ----------------------------------------------------------------- geometry
def test_agent_frame_round_trip_and_axis() -> None:
    rng = np.random.default_rng(0)
    pos = rng.normal(size=(7, 2))
    cnav = pos + rng.normal(size=(7, 2))
    fr = agent_frames(pos, cnav)
    loc = to_local(cnav[:, None, :], fr)[:, 0]
    np.testing.assert_allclose(loc[:, 1], 0.0, atol=1e-12)  # c_nav on the +x axis
    np.testing.assert_allclose(loc[:, 0], np.linalg.norm(cnav - pos, axis=1))
    pts = rng.normal(size=(7, 5, 2))
    np.testing.assert_allclose(to_world(to_local(pts, fr), fr), pts, atol=1e-12)
    np.testing.assert_allclose(fr.scale, np.maximum(np.linalg.norm(cnav - pos, axis=1), 0.1))
    # a control point on the agent falls back to the given direction
    f2 = agent_frames(np.zeros((1, 2)), np.zeros((1, 2)), np.array([[0.0, 3.0]]))
    np.testing.assert_allclose(f2.rot[0, :, 0], [0.0, 1.0])


def test_kmeans_recovers_clusters_sorted_by_size_and_is_seeded() -> None:
    rng = np.random.default_rng(1)
    true = np.array([[0.0, 0.0], [5.0, 5.0], [-5.0, 5.0]])
    sizes = [300, 200, 100]
    x = np.concatenate([c + 0.1 * rng.normal(size=(s, 2)) for c, s in zip(true, sizes, strict=True)])
    c1 = fit_states(x, 3, seed=7)
    np.testing.assert_allclose(c1, true, atol=0.05)  # largest cluster first
    np.testing.assert_array_equal(c1, fit_states(x, 3, seed=7))
    lab = assign_states(x, c1)
    assert np.bincount(lab).tolist() == sizes


def test_gather_neighbours_radius_and_self() -> None:
    ego = np.array([[0.0, 0.0]])
    cand = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [10.0, 0.0]])
    idx = gather_neighbours(ego, np.array([0]), cand, np.array([0, 1, 2, 3]), k=3, radius=4.0)
    assert idx.tolist() == [[1, 2, -1]]


def test_gather_neighbours_matches_a_stable_sort() -> None:
    rng = np.random.default_rng(0)
    for trial in range(300):
        n, m, k = int(rng.integers(0, 12)), int(rng.integers(0, 15)), int(rng.integers(0, 6))
        cand = np.round(rng.random((m, 2)) * 6, 0 if trial % 2 else 3)  # on a grid: equal distances
        ids = rng.permutation(50)[:m]
        sel = rng.integers(0, max(m, 1), n)
        ego, ego_ids = (cand[sel], ids[sel]) if m and trial % 3 else (rng.random((n, 2)) * 6, np.arange(50, 50 + n))
        d = np.linalg.norm(ego[:, None] - cand[None], axis=-1)
        d[(ego_ids[:, None] == ids[None]) | (d > 2.5)] = np.inf
        order = np.argsort(d, axis=1, kind="stable")[:, :k]
        want = np.full((n, k), -1)
        want[:, : order.shape[1]] = np.where(np.take_along_axis(d, order, axis=1) < np.inf, order, -1)
        np.testing.assert_array_equal(gather_neighbours(ego, ego_ids, cand, ids, k=k, radius=2.5), want)


# ----------------------------------------------------------------- samples
def test_samples_use_only_the_neighbours_past(block_scene: Scene, block_nav: NavMesh) -> None:
    """Changing where a neighbour goes AFTER frame t must not change sample t (no leakage)."""
    cfg = SimulatorNetConfig(history=4, future=5, n_states=4, map_grid=8)
    t_cut = 30
    # two agents walking side by side (1 m apart) for 60 frames
    sc = CrowdScenario.from_arrays(
        np.r_[np.zeros(60), np.ones(60)], np.r_[np.arange(60), np.arange(60)],
        np.r_[np.linspace(1, 13, 60), np.linspace(1, 13, 60)], np.r_[np.full(60, 2.0), np.full(60, 3.0)],
        fps=5.0,
    )
    y2 = sc.y.copy()
    later = (sc.agent_id == 1) & (sc.frame > t_cut)
    y2[later] += np.linspace(0, 2, int(later.sum()))
    sc2 = CrowdScenario.from_arrays(sc.agent_id, sc.frame, sc.x, y2, fps=5.0)
    s1 = build_samples([(sc, scene_maps(block_scene), block_nav)], cfg, time_reversal=False)
    s2 = build_samples([(sc2, scene_maps(block_scene), block_nav)], cfg, time_reversal=False)
    # agent 0's samples come first, one per frame t = 0, 1, ...: those with t <= t_cut are unchanged
    first_t = np.flatnonzero(s1.group == 0)[: t_cut + 1]
    np.testing.assert_array_equal(s1.nbr[first_t], s2.nbr[first_t])
    np.testing.assert_array_equal(s1.nbr_mask[first_t], s2.nbr_mask[first_t])
    assert s1.nbr_mask[first_t][:, 0, -1].all()  # they are neighbours indeed
    # ... and a later sample does see the changed past
    later_t = np.flatnonzero(s1.group == 0)[t_cut + 5]
    assert not np.array_equal(s1.nbr[later_t], s2.nbr[later_t])


def test_samples_shapes_history_mask_and_prev_state(block_scene: Scene, block_nav: NavMesh) -> None:
    cfg = SimulatorNetConfig(history=4, future=5, n_states=4, map_grid=8)
    ss = build_samples([(_tracks(2), scene_maps(block_scene), block_nav)], cfg, time_reversal=True)
    n = len(ss)
    assert ss.hist.shape == (n, 4, 2) and ss.future.shape == (n, 5, 2) and ss.nbr.shape == (n, 4, 4, 2)
    np.testing.assert_allclose(ss.hist[:, -1], 0.0, atol=1e-5)  # agent frame origin = current position
    assert (ss.hist_mask[:, -1] == 1).all()
    assert (ss.hist_mask[:, 0] == 0).any() and (ss.hist_mask[:, 0] == 1).any()  # new and old agents
    c, a = fit_state_model(ss, cfg, seed=0)
    assert c.shape == (4, 10) and a.shape == (4, 5, 2)
    assert ss.prev is not None and set(np.unique(ss.prev)) <= set(range(5))
    has = ss.prev_key >= 0
    assert has.any() and (~has).any()
    np.testing.assert_array_equal(ss.prev[has], ss.state[ss.prev_key[has]])
    # the previous segment ends where the current one starts: its last future point is the origin
    prev_fut_world = to_world(ss.future[ss.prev_key[has]].astype(float),
                              type("F", (), {"origin": ss.origin[ss.prev_key[has]], "rot": ss.rot[ss.prev_key[has]]})())
    np.testing.assert_allclose(prev_fut_world[:, -1], ss.origin[has], atol=1e-4)


# ----------------------------------------------------------------- training
def test_training_reduces_loss_and_is_deterministic(trained, block_scene: Scene, block_nav: NavMesh) -> None:
    h = trained.history
    first = np.mean([r["loss"] for r in h[:5]])
    last = np.mean([r["loss"] for r in h[-5:]])
    assert last < 0.9 * first
    assert "val_l1" in h[-1] and "val_state_acc" in h[-1]
    recs = [(_tracks(0), scene_maps(block_scene), block_nav), (_tracks(1), scene_maps(block_scene), block_nav)]
    tc = SimulatorTrainConfig(epochs=100, max_steps=40, batch_size=64, lr=3e-3, seed=3, val_fraction=0.2)
    again = train_simulator(recs, net_config=TINY, train_config=tc, progress=False, log=lambda s: None)
    for (k, v), (_, w) in zip(trained.simulator.net.state_dict().items(), again.simulator.net.state_dict().items(), strict=True):
        assert torch.equal(v, w), k


def test_save_load_identical_rollout(trained, block_scene: Scene, block_nav: NavMesh, tmp_path) -> None:
    sim = trained.simulator
    agents = list(agent_params_from_tracks(_tracks(9, n=10, frames=100)).values())
    out1 = sim.simulate(agents, block_scene, block_nav, n_frames=100, generator=torch.Generator().manual_seed(1))
    sim.save_pretrained(tmp_path / "ck")
    cfg = json.loads((tmp_path / "ck" / "config.json").read_text())
    assert cfg["kind"] == "crowdes.simulator" and cfg["config"]["version"] == 1
    sim2 = Simulator.from_pretrained(tmp_path / "ck")
    torch.testing.assert_close(sim2.net.anchors, sim.net.anchors, rtol=0, atol=0)
    out2 = sim2.simulate(agents, block_scene, block_nav, n_frames=100, generator=torch.Generator().manual_seed(1))
    np.testing.assert_array_equal(out1.x, out2.x)
    np.testing.assert_array_equal(out1.agent_id, out2.agent_id)
    out3 = sim2.simulate(agents, block_scene, block_nav, n_frames=100, generator=torch.Generator().manual_seed(2))
    assert out3.n_rows != out1.n_rows or not np.array_equal(out3.x, out1.x)  # the seed matters


def test_checkpoint_errors(tmp_path, trained) -> None:
    with pytest.raises(CheckpointError, match="config"):
        Simulator.from_pretrained(tmp_path / "nope")
    trained.simulator.save_pretrained(tmp_path / "ck")
    meta = json.loads((tmp_path / "ck" / "config.json").read_text())
    meta["config"]["version"] = 99
    (tmp_path / "ck" / "config.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="version 99"):
        Simulator.from_pretrained(tmp_path / "ck")


def test_default_checkpoint_size_under_limit(tmp_path) -> None:
    from crowdes.models.simulator_net import SimulatorNet

    SimulatorNet(SimulatorNetConfig()).save_pretrained(tmp_path / "ck")
    size = sum(p.stat().st_size for p in (tmp_path / "ck").iterdir())
    assert size <= 2.5e6


# ----------------------------------------------------------------- rollout
def test_rollout_rules(trained, block_scene: Scene, block_nav: NavMesh) -> None:
    sim = Simulator(trained.simulator.net, rules=RolloutRules(stall_s=4.0, min_lifetime_s=10.0))
    agents = [
        # a normal crossing
        AgentParams(pace=1.2, start_time=0.0, start=(1.0, 2.0), end=(19.0, 2.0), agent_id=0),
        # enters later, mid-segment phase of the others
        AgentParams(pace=1.0, start_time=1.4, start=(19.0, 8.0), end=(1.0, 8.0), agent_id=1),
        # starts inside the block: projected onto the walkable area
        AgentParams(pace=1.0, start_time=0.0, start=(10.0, 5.0), end=(1.0, 1.0), agent_id=2),
        # goal = start
        AgentParams(pace=0.5, start_time=0.0, start=(5.0, 5.0), end=(5.0, 5.0), agent_id=3),
        # goal in the other lane, behind the block: must still leave (arrival, stall or lifetime)
        AgentParams(pace=1.0, start_time=0.0, start=(9.0, 1.0), end=(10.0, 9.5), agent_id=4),
    ]
    out = sim.simulate(agents, block_scene, block_nav, n_frames=400, generator=torch.Generator().manual_seed(0))
    assert block_nav.contains(out.xy).all()
    frames = {t.agent_id: t.frames for t in out.agents()}
    assert frames[1][0] == 7  # 1.4 s x 5 fps: enters at its own frame
    assert frames[0][0] == 0
    assert set(frames) == {0, 1, 2, 3, 4}
    for aid, fr in frames.items():
        assert fr[-1] < 399, f"agent {aid} never left"  # nobody lives forever
        np.testing.assert_array_equal(np.diff(fr), 1)
    assert frames[3].size <= 2  # goal = start: expected travel time 0, it leaves at once
    # resampling to another rate keeps the time span
    r = sim.simulate(agents[:1], block_scene, block_nav, n_frames=50, generator=torch.Generator().manual_seed(0), fps=25.0)
    assert r.fps == 25.0


def test_step_api_streams(trained, block_scene: Scene, block_nav: NavMesh) -> None:
    sim = trained.simulator
    st = sim.init_state(block_scene)
    sim.add_agents(st, [AgentParams(pace=1.0, start_time=0.0, start=(1.0, 2.0), end=(19.0, 2.0))], block_nav)
    g = torch.Generator().manual_seed(0)
    sim.step(st, block_nav, generator=g)
    assert st.frame == TINY.future and st.n_active == 1
    sim.add_agents(st, [AgentParams(pace=1.0, start_time=0.0, start=(19.0, 8.0), end=(1.0, 8.0))], block_nav)
    sim.step(st, block_nav, generator=g)
    sc = st.to_scenario()
    assert sc.n_agents == 2
    late = next(t for t in sc.agents() if t.agent_id == 1)
    assert late.frames[0] == TINY.future  # a past start time enters at the current frame


def test_min_separation_and_smoothing(trained, block_scene: Scene, block_nav: NavMesh) -> None:
    agents = [  # two agents entering at the same spot, walking the same way
        AgentParams(pace=1.2, start_time=0.0, start=(1.0, 2.0), end=(19.0, 2.0), agent_id=0),
        AgentParams(pace=1.2, start_time=0.0, start=(1.0, 2.0), end=(19.0, 2.1), agent_id=1),
    ]
    g = torch.Generator().manual_seed(0)
    sim = Simulator(trained.simulator.net, rules=RolloutRules(min_separation=0.4, smoothing_s=0.0))
    out = sim.simulate(agents, block_scene, block_nav, n_frames=60, generator=g)
    a, b = out.agents()
    common = np.intersect1d(a.frames, b.frames)
    d = np.linalg.norm(a.xy[np.isin(a.frames, common)] - b.xy[np.isin(b.frames, common)], axis=1)
    assert d.min() > 0.3
    off = Simulator(trained.simulator.net, rules=RolloutRules(min_separation=0.0, smoothing_s=0.0))
    out0 = off.simulate(agents, block_scene, block_nav, n_frames=60, generator=torch.Generator().manual_seed(0))
    a0, b0 = out0.agents()
    assert np.linalg.norm(a0.xy[0] - b0.xy[0]) == 0.0  # without the rule they overlap
    # smoothing keeps rows and reduces the second differences
    st = sim.init_state(block_scene)
    sim.add_agents(st, agents[:1], block_nav)
    sim.step(st, block_nav, generator=torch.Generator().manual_seed(0), n_frames=60)
    raw, smooth = st.to_scenario(), st.to_scenario(smoothing_s=0.4)
    assert raw.n_rows == smooth.n_rows
    acc = lambda s: np.abs(np.diff(s.xy, 2, axis=0)).mean()  # noqa: E731
    assert acc(smooth) < acc(raw)


def test_arrival_rules_without_network(trained, block_scene: Scene, block_nav: NavMesh) -> None:
    """Step over the goal / walk past it / stand: the leave rules on hand-made segments."""
    sim = trained.simulator
    st = sim.init_state(block_scene)
    agents = [
        AgentParams(pace=7.5, start_time=0.0, start=(2.0, 2.0), end=(6.0, 2.0), agent_id=0),
        AgentParams(pace=5.0, start_time=0.0, start=(2.0, 8.0), end=(6.0, 9.0), agent_id=1),
    ]
    sim.add_agents(st, agents, block_nav)
    tf = sim.config.future

    class Scripted:
        """Replaces the network: walk +x at 1.5 m/frame (agent 0 steps over its goal) or 1 m/frame."""

        def __call__(self, s, idx, nav_, gen, **kw):
            for i in idx.tolist():
                step = 1.5 if s._ids[i] == 0 else 1.0
                s._plan[i] = s._hist[i, -1] + np.outer(np.arange(1, tf + 1), [step, 0.0])
                s._plan_out[i] = False
                s._plan_pos[i] = 0

    sim._plan = Scripted()  # type: ignore[method-assign]
    sim.step(st, block_nav, n_frames=12)
    sc = st.to_scenario()
    tr = {t.agent_id: t for t in sc.agents()}
    # agent 0: 2.0 -> 3.5 -> 5.0 -> 6.5 steps over x = 6 (closest approach 0) and leaves there
    assert tr[0].frames.size == 4
    # agent 1 passes 1 m beside its goal: leaves when the distance grows again (pass radius)
    assert 4 <= tr[1].frames.size <= 6
    assert np.linalg.norm(tr[1].xy[-1] - np.array([6.0, 9.0])) < 2.0


def test_benchmark_cli_ground_truth(trained, data_dir, tmp_path) -> None:
    """``crowdes benchmark --emitter ground-truth`` end to end on HOTEL (ORCA, 1 trial) + error path.

    (The learned method runs the same code path with a checkpoint; a tiny model on a
    whole real test block_scene is too slow for the unit tests.)
    """
    from crowdes.baselines import orca_available
    from crowdes.cli import main

    trained.simulator.save_pretrained(tmp_path / "sim")
    out = tmp_path / "res.json"
    if orca_available():
        rc = main(["benchmark", "--split", "hotel", "--emitter", "ground-truth", "--trials", "2",
                   "--data-dir", str(data_dir), "--methods", "se_orca", "--json", str(out)])
        assert rc == 0
        res = json.loads(out.read_text())
        assert set(res) == {"se_orca"}
        keys = {"density", "frequency", "coverage", "population", "kinematics", "dtw", "diversity", "collision",
                "travel_velocity", "travel_acceleration", "travel_distance", "travel_time"}
        assert set(res["se_orca"]) == keys
        assert all(np.isfinite(v) for v in res["se_orca"].values())
        assert res["se_orca"]["kinematics"] > 0 and res["se_orca"]["dtw"] > 0
    assert main(["benchmark", "--split", "hotel", "--trials", "0", "--data-dir", str(data_dir),
                 "--simulator", str(tmp_path / "sim")]) == 2  # one-line error, exit code 2
    assert main(["benchmark", "--split", "hotel", "--methods", "nope", "--data-dir", str(data_dir)]) == 2
