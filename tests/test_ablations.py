"""The VAE baseline (``--backbone vae``, ``--baselines vae``) and the ablation variants
(``crowdes ablate``): each flag changes the real code path, checkpoints record it, the CLI
resumes and rejects bad names."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from crowdes import CrowdES, Emitter
from crowdes.benchmark import (
    ABLATION_TABLES,
    ablation_variants,
    benchmark_models,
    format_ablation,
    learned_benchmark,
)
from crowdes.errors import CheckpointError, ValidationError
from crowdes.models.cvae import AgentCVAE, CVAEPipeline
from crowdes.models.denoiser import AgentDenoiser, DenoiserConfig
from crowdes.models.layout import LayoutNet, LayoutNetConfig
from crowdes.models.simulator_net import SimBatch, SimulatorNet, SimulatorNetConfig
from crowdes.navmesh import NavMesh
from crowdes.scene import Scene
from crowdes.simulator import Simulator, scene_maps, straight_control_points
from crowdes.training import train_emitter_checkpoint
from crowdes.training._sim_data import build_samples
from crowdes.training.emitter import TrainSettings
from crowdes.training.simulator import SimulatorTrainConfig, train_simulator

SMALL = DenoiserConfig(d_model=16, n_heads=2, n_layers=1)


def _cond(seed: int, b: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return torch.rand((b, 12, 32, 32), generator=g), torch.rand((b, 4), generator=g)


@pytest.fixture(scope="module")
def ckpt_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """zara1 split checkpoints made from the shipped default model."""
    root = tmp_path_factory.mktemp("ckpt")
    m = CrowdES.from_pretrained()
    m.emitter.save_pretrained(root / "zara1" / "emitter")
    m.simulator.save_pretrained(root / "zara1" / "simulator")
    return root


@pytest.fixture(scope="module")
def vae_dir(ckpt_root: Path, data_dir: Path) -> Path:
    """A VAE emitter trained for 3 steps on zara1's training recordings (the full emitter's layout net)."""
    out = ckpt_root / "zara1" / "emitter_vae"
    train_emitter_checkpoint("zara1", out, data_dir=data_dir, seed=0, progress=False,
                             settings=TrainSettings(backbone="vae", diffusion_steps=3, diffusion_batch=4),
                             layout_from=ckpt_root / "zara1" / "emitter")
    return out


# ------------------------------------------------------------------ the VAE backbone
def test_cvae_shapes_padding_and_seeded_sampling() -> None:
    vae = AgentCVAE(SMALL)
    cond, g = _cond(0, 2)
    x = torch.randn(2, 5, 7)
    mask = torch.tensor([[True] * 5, [True, True, False, False, False]])
    recon, mu, logvar = vae(x, mask, cond, g, generator=torch.Generator().manual_seed(0))
    assert recon.shape == mu.shape == logvar.shape == (2, 5, 7)
    assert torch.all(recon[1, 2:] == 0)  # padded slots stay zero
    pipe = CVAEPipeline(vae.eval())
    a = pipe(cond[:1], g[:1], torch.ones(1, 4, dtype=torch.bool), generator=torch.Generator().manual_seed(3),
             num_samples=3)
    b = pipe(cond[:1], g[:1], torch.ones(1, 4, dtype=torch.bool), generator=torch.Generator().manual_seed(3),
             num_samples=3)
    assert a.shape == (3, 4, 7) and torch.equal(a, b)
    with pytest.raises(ValidationError, match="num_samples"):
        pipe(cond[:1], g[:1], torch.ones(1, 4, dtype=torch.bool), num_samples=0)


def test_vae_checkpoint_records_backbone_and_generates(vae_dir: Path, ckpt_root: Path, data_dir: Path) -> None:
    cfg = json.loads((vae_dir / "config.json").read_text())
    assert cfg["backbone"] == "vae" and cfg["training"]["backbone"] == "vae"
    assert cfg["training"]["layout_from"].endswith("emitter")
    em = Emitter.from_pretrained(vae_dir)
    assert em.backbone == "vae" and isinstance(em.denoiser, AgentCVAE) and isinstance(em.pipeline, CVAEPipeline)
    # the same layout net as the full emitter (reused, not retrained)
    full = Emitter.from_pretrained(ckpt_root / "zara1" / "emitter")
    assert full.backbone == "diffusion"
    for (k, v), w in zip(full.layout_net.state_dict().items(), em.layout_net.state_dict().values(), strict=True):
        assert torch.equal(v, w), k
    from crowdes.datasets import benchmark_split

    scene = benchmark_split("zara1", data_dir=data_dir).test[0].scene
    model = CrowdES(em, Simulator.from_pretrained(ckpt_root / "zara1" / "simulator"))
    sc = model.generate(scene, 12.0, None, seed=0, progress=False)
    assert sc.n_agents > 0 and np.isfinite(sc.x).all()
    walk = NavMesh.from_mask(scene.walkable, homography=scene.homography)
    assert walk.contains(np.column_stack([sc.x, sc.y])).mean() > 0.9


def test_old_checkpoint_without_backbone_loads_as_diffusion(ckpt_root: Path, tmp_path: Path) -> None:
    d = tmp_path / "old"
    shutil.copytree(ckpt_root / "zara1" / "emitter", d)
    cfg = json.loads((d / "config.json").read_text())
    cfg.pop("backbone", None)
    for k in ("out_dim", "layout_condition", "layout_channels", "collective"):
        cfg["denoiser"].pop(k, None)
    cfg["layout_net"].pop("population_sampling", None)
    (d / "config.json").write_text(json.dumps(cfg))
    em = Emitter.from_pretrained(d)
    assert em.backbone == "diffusion" and isinstance(em.denoiser, AgentDenoiser)
    cfg["backbone"] = "gan"
    (d / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match="unknown backbone 'gan'"):
        Emitter.from_pretrained(d)


def test_vae_emitter_takes_no_diffusion_sampler(vae_dir: Path) -> None:
    from crowdes.models.scheduler import DDIMScheduler, SchedulerConfig

    with pytest.raises(ValidationError, match="takes no diffusion sampler"):
        Emitter.from_pretrained(vae_dir, sampler=DDIMScheduler(SchedulerConfig()))


def test_benchmark_vae_row_has_the_metric_keys(vae_dir: Path, ckpt_root: Path, data_dir: Path) -> None:
    res = learned_benchmark("zara1", data_dir=data_dir, checkpoints=ckpt_root, trials=1, fps=5.0,
                            methods=("crowdes", "vae"), train_missing=False, log=lambda s: None)
    assert set(res["vae"]) == set(res["crowdes"]) and "vae" in res["std"]
    assert res["vae"] != res["crowdes"]


# ------------------------------------------------------------------ emitter flags
def test_layout_condition_flag_ignores_the_layout_channels() -> None:
    x = torch.randn(1, 4, 7)
    t = torch.tensor([5])
    mask = torch.ones(1, 4, dtype=torch.bool)
    cond, g = _cond(1)
    cond2 = cond.clone()
    cond2[:, 9:11] = torch.rand(1, 2, 32, 32)  # other M_A, M_P
    for flag, same in ((False, True), (True, False)):
        torch.manual_seed(0)
        net = AgentDenoiser(SMALL.model_copy(update={"layout_condition": flag})).eval()
        torch.nn.init.normal_(net.out.weight)
        a = net(x, t, mask, net.encode_condition(cond), g)
        b = net(x, t, mask, net.encode_condition(cond2), g)
        assert torch.allclose(a, b) is same


def test_collective_flag_makes_agents_independent() -> None:
    x = torch.randn(1, 4, 7)
    x2 = x.clone()
    x2[0, 3] += 1.0  # move agent 3 only
    t = torch.tensor([5])
    mask = torch.ones(1, 4, dtype=torch.bool)
    cond, g = _cond(2)
    for flag in (False, True):
        torch.manual_seed(0)
        net = AgentDenoiser(SMALL.model_copy(update={"collective": flag})).eval()
        torch.nn.init.normal_(net.out.weight)
        c = net.encode_condition(cond)
        a, b = net(x, t, mask, c, g), net(x2, t, mask, c, g)
        assert torch.allclose(a[0, :3], b[0, :3], atol=1e-6) is (not flag)


def test_population_regression_is_a_point_mass_at_the_mean() -> None:
    torch.manual_seed(0)
    net = LayoutNet(LayoutNetConfig(resolution=32, base_channels=8, max_population=16)).eval()
    x, s = torch.rand(2, 9, 32, 32), torch.rand(2, 2)
    _, lp = net(x, s)
    mean = (lp.exp() * torch.arange(16)).sum(-1)
    net.config = net.config.model_copy(update={"population_sampling": False})
    _, lp2 = net(x, s)
    p = lp2.exp()
    assert torch.allclose(p.max(-1).values, torch.ones(2))
    assert torch.equal(p.argmax(-1), mean.round().long())


# ---------------------------------------------------------------- simulator flags
def _sim_batch(n: int = 6, seed: int = 0) -> SimBatch:
    rng = np.random.default_rng(seed)
    cfg = SimulatorNetConfig()
    return SimBatch.from_numpy({
        "hist": rng.normal(size=(n, cfg.history, 2)), "hist_mask": np.ones((n, cfg.history)),
        "nbr": rng.normal(size=(n, cfg.n_neighbours, cfg.history, 2)),
        "nbr_mask": np.ones((n, cfg.n_neighbours, cfg.history)), "agent": rng.normal(size=(n, 8)),
        "maps": rng.random((n, 11, cfg.map_grid, cfg.map_grid)), "prev_state": np.full(n, cfg.n_states),
        "scale": np.ones(n),
    })


@pytest.mark.parametrize(("flag", "field"), [("social", "nbr"), ("layout_condition", "maps")])
def test_simulator_flags_drop_their_input(flag: str, field: str) -> None:
    x = _sim_batch()
    other = SimBatch(**{**x.__dict__, field: torch.rand_like(getattr(x, field)) * 3.0})
    for on in (True, False):
        torch.manual_seed(0)
        net = SimulatorNet(SimulatorNetConfig(**{flag: on})).eval()
        with torch.no_grad():
            a, b = net.encode(x), net.encode(other)
        assert torch.allclose(a, b) is (not on), (flag, on)


def test_no_state_switching_keeps_the_first_state() -> None:
    sim = Simulator(SimulatorNet(SimulatorNetConfig(hidden=16, state_switching=False)))
    logits = torch.randn(5, 8)
    prev = torch.tensor([8, 0, 3, 7, 8])  # 8 = no state yet
    prob = sim._state_probs(logits, prev, None, sim.rules)
    assert torch.equal(prob[1:4].argmax(-1), prev[1:4]) and torch.allclose(prob[1:4].max(-1).values,
                                                                         torch.ones(3, dtype=prob.dtype))
    assert (prob[0] > 0).sum() > 1  # a new agent still draws its state
    free = Simulator(SimulatorNet(SimulatorNetConfig(hidden=16)))
    assert (free._state_probs(logits, prev, None, free.rules)[1] > 0).sum() > 1


def test_no_navmesh_frames_point_at_the_goal(block_scene: Scene, block_nav: NavMesh) -> None:
    from crowdes import CrowdScenario

    # two agents whose straight line to the goal crosses the block (x 8..12 m, y 4..6 m)
    t = np.arange(70)
    xs = np.concatenate([2.0 + t * 0.23, 18.0 - t * 0.23])
    ys = np.concatenate([5.0 + t * 0.03, 7.0 - t * 0.03])
    tracks = CrowdScenario.from_arrays(np.repeat([0, 1], 70), np.concatenate([t, t]), xs, ys, fps=5.0)
    tiny = SimulatorNetConfig(history=4, future=5, n_states=2, map_grid=8)
    recs = [(tracks, scene_maps(block_scene), block_nav)]
    with_nav = build_samples(recs, tiny, time_reversal=False)
    straight = build_samples(recs, tiny.model_copy(update={"navmesh_guidance": False}), time_reversal=False)
    goal_dir = straight.agent[:, 5:7]  # goal direction in the agent frame
    assert np.allclose(goal_dir[:, 1], 0.0, atol=1e-4)  # the frame's x axis points at the goal
    assert np.abs(with_nav.agent[:, 6]).max() > 0.1  # around the block it does not
    p = straight_control_points(np.zeros((2, 2)), np.array([[0.5, 0.0], [10.0, 0.0]]), np.array([1.0, 1.0]))
    np.testing.assert_allclose(p, [[0.5, 0.0], [1.0, 0.0]])


def test_one_state_simulator_trains_and_rolls_out(block_scene: Scene, block_nav: NavMesh) -> None:
    from tests.test_simulator import _tracks

    from crowdes.simulator import agent_params_from_tracks

    cfg = SimulatorNetConfig(history=4, future=5, n_states=1, hidden=16, state_embed=4, map_grid=8, map_extent=8.0)
    recs = [(_tracks(0), scene_maps(block_scene), block_nav)]
    tc = SimulatorTrainConfig(epochs=1, max_steps=3, batch_size=64, seed=0, val_fraction=0.2)
    res = train_simulator(recs, net_config=cfg, train_config=tc, progress=False, log=lambda s: None)
    assert res.simulator.net.anchors.shape == (1, 5, 2)
    agents = list(agent_params_from_tracks(_tracks(9, n=6, frames=60)).values())
    out = res.simulator.simulate(agents, block_scene, block_nav, n_frames=40, generator=torch.Generator().manual_seed(0))
    assert out.n_rows > 0


# ------------------------------------------------------------------ the ablation runner
def test_variants_are_flags_of_the_documented_commands(tmp_path: Path) -> None:
    assert [v.key for t in ABLATION_TABLES for v in ablation_variants(t)] == [
        k for t in ABLATION_TABLES.values() for k in t]
    cmds = {v.key: v.command(tmp_path, "sdd", "data") for v in ablation_variants("states")}
    assert "--states 1" in cmds["B1"] and "--max-steps 1500" in cmds["B32"]
    em = {v.key: v.command(tmp_path, "sdd", "data") for v in ablation_variants("emitter")}
    assert "--backbone vae" in em["no_diffusion"] and "--no-collectivity" in em["no_collectivity"]
    assert "population_sampling = False" in em["no_population_sampling"]
    with pytest.raises(ValidationError, match="unknown ablation table"):
        ablation_variants("render")
    txt = format_ablation("states", "sdd", {"B1": dict.fromkeys(
        ("density", "frequency", "coverage", "population", "kinematics", "dtw", "diversity", "collision"), 1.0)})
    assert "| B = 1 | B1 | 1.000 (0.041) |" in txt


def test_ablate_cli_writes_json_and_resumes(ckpt_root: Path, data_dir: Path, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    from crowdes.cli import main

    root = tmp_path / "ck"
    shutil.copytree(ckpt_root / "zara1" / "emitter", root / "zara1" / "emitter")
    shutil.copytree(ckpt_root / "zara1" / "simulator", root / "zara1" / "simulator")
    argv = ["ablate", "emitter", "--split", "zara1", "--trials", "1", "--fps", "5", "--data-dir", str(data_dir),
            "--checkpoints", str(root), "--variants", "no_population_sampling,no_collectivity",
            "--diffusion-steps", "2", "--json", str(tmp_path / "a.json")]
    assert main(argv) == 0
    first = capsys.readouterr()
    assert "trained now: no_population_sampling, no_collectivity" in first.out
    assert "[ablate emitter zara1] 1/3 no_population_sampling" in first.err
    res = json.loads((tmp_path / "a.json").read_text())
    assert {"no_population_sampling", "no_collectivity", "full", "std", "protocol"} <= set(res)
    assert set(res["full"]) == set(res["no_collectivity"])
    shipped = CrowdES.from_pretrained().emitter.training_info["settings"]["diffusion_steps"]
    assert res["protocol"]["emitter_steps"] == shipped  # what the full emitter (the shipped one) was trained with
    cfg = json.loads((root / "zara1/ablations/emitter/no_collectivity/config.json").read_text())
    assert cfg["denoiser"]["collective"] is False
    cfg = json.loads((root / "zara1/ablations/emitter/no_population_sampling/config.json").read_text())
    assert cfg["layout_net"]["population_sampling"] is False
    assert main(argv) == 0  # resumed: nothing trained or evaluated again
    second = capsys.readouterr()
    assert "trained now: nothing" in second.out and "cached result" in second.err
    assert json.loads((tmp_path / "a.json").read_text())["no_collectivity"] == res["no_collectivity"]


def test_benchmark_models_needs_models(data_dir: Path) -> None:
    with pytest.raises(ValidationError, match="no model"):
        benchmark_models("zara1", {}, data_dir=data_dir, trials=1)


@pytest.mark.parametrize(("argv", "msg"), [
    (["benchmark", "--split", "zara1", "--baselines", "se_orca,gan"], "--baselines must be a comma list"),
    (["benchmark", "--split", "zara1", "--baselines", "vae", "--emitter", "ground-truth"], "needs --emitter learned"),
    (["ablate", "emitter", "--split", "sdd", "--checkpoints", "x", "--variants", "no_social"],
     "unknown emitter variant(s) no_social"),
    (["ablate", "states", "--split", "sdd", "--checkpoints", "x", "--trials", "0"], "--trials must be >= 1"),
])
def test_bad_names_exit_2(argv: list[str], msg: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from crowdes.cli import main

    assert main([*argv, "--data-dir", str(tmp_path)]) == 2
    assert msg in capsys.readouterr().err


def test_ablate_unknown_table_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    from crowdes.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["ablate", "layout", "--split", "sdd", "--checkpoints", "x"])
    assert exc.value.code == 2 and "invalid choice: 'layout'" in capsys.readouterr().err


def test_baselines_choose_the_methods() -> None:
    from crowdes._benchmark_cli import _methods

    assert _methods("crowdes,se_orca") == ("crowdes", "se_orca")
    assert _methods("crowdes,se_orca", "se_orca,vae") == ("crowdes", "se_orca", "vae")
    assert _methods("crowdes", "vae") == ("crowdes", "vae")
    # nothing listed is dropped (0.8.0 silently ran no VAE for --methods crowdes,se_orca,vae)
    assert _methods("crowdes,se_orca,vae") == ("crowdes", "se_orca", "vae")
    assert _methods("crowdes,se_orca", "vae") == ("crowdes", "se_orca", "vae")
    assert _methods("crowdes") == ("crowdes",)
    assert _methods(None) == ("crowdes", "se_orca") and _methods(None, "vae") == ("crowdes", "vae")
    assert _methods(None, "se_orca,vae") == ("crowdes", "se_orca", "vae")
