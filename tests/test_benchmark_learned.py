"""``crowdes benchmark --emitter learned`` (:mod:`crowdes.benchmark`): protocol keys, the
annotation-smoothing rows, errors, the split checkpoints trained through :mod:`crowdes.training`
with the settings of the documented commands."""

from __future__ import annotations

import ast
import copy
import inspect
from pathlib import Path
from typing import Any

import pytest
import torch

import crowdes.benchmark
import crowdes.emitter
import crowdes.simulator
import crowdes.training
import crowdes.training.appearance
import crowdes.training.smoothing
from crowdes import CrowdES
from crowdes.benchmark import (
    EMITTER_STEPS,
    SIMULATOR_STEPS,
    learned_benchmark,
    load_split_model,
    training_commands,
)
from crowdes.errors import ValidationError
from crowdes.training.emitter import TrainSettings


@pytest.fixture(scope="module")
def ckpt_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Per-split checkpoints for zara1 made from the shipped default model, with a fitted
    spline smoothing far from the default so that the annotation row must differ."""
    root = tmp_path_factory.mktemp("ckpt")
    m = CrowdES.from_pretrained()
    m.emitter.save_pretrained(root / "zara1" / "emitter")
    m.simulator.save_pretrained(root / "zara1" / "simulator", extra={"output_smoothing": {"spline": 0.8},
                                                                     "crowd_smoothing": {"default": 0.2}})
    return root


def _one_zara1_trial(root: Path, data_dir: Path) -> dict:  # type: ignore[type-arg]
    """One seeded trial of the zara1 benchmark, CrowdES only, both annotation rows, one torch thread."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return learned_benchmark("zara1", data_dir=data_dir, checkpoints=root, trials=1, fps=5.0,
                                 methods=("crowdes",), train_missing=False, annotation="both", log=lambda s: None)
    finally:
        torch.set_num_threads(n)


def test_annotation_both_smooths_one_rollout_two_ways(ckpt_root: Path, data_dir: Path) -> None:
    res = _one_zara1_trial(ckpt_root, data_dir)
    a, b = res["crowdes"], res["crowdes_annotation"]
    assert res["protocol"]["annotation"] == "both"
    assert res["protocol"]["smoothing_s"] == {"default": 0.2, "crowds_zara01": 0.8}
    # the same rollout: who is where (counted per cell) hardly changes with the smoothing ...
    assert a["population"] == pytest.approx(b["population"], abs=0.05)
    # ... the motion does (0.8 s sigma flattens the accelerations)
    assert a["kinematics"] != b["kinematics"]
    assert set(res["std"]) == {"crowdes", "crowdes_annotation"}
    assert all(v == 0.0 for v in res["std"]["crowdes"].values())  # one seed: no spread over seeds


def test_annotation_row_uses_the_fitted_annotation_process(data_dir: Path, tmp_path: Path) -> None:
    """A split model whose crowd fit kept an annotation emulation for the test's kind: the
    annotation row passes the rollout through it (and says so in the protocol), still no collisions."""
    m = CrowdES.from_pretrained()
    m.emitter.save_pretrained(tmp_path / "zara1" / "emitter")
    m.simulator.save_pretrained(tmp_path / "zara1" / "simulator", extra={"crowd_smoothing": {
        "default": 0.2, "spline": 0.0, "annotation": {"spline": {"interval_s": 1.0, "noise_px": 2.0}}}})
    res = _one_zara1_trial(tmp_path, data_dir)
    assert res["protocol"]["annotation_emulation"] == {
        "crowds_zara01": {"interval_s": 1.0, "noise_m": 0.0, "noise_px": 2.0}}
    assert res["protocol"]["smoothing_s"] == {"default": 0.2, "crowds_zara01": 0.0}
    a, b = res["crowdes"], res["crowdes_annotation"]
    assert a["kinematics"] != b["kinematics"] and b["collision"] == 0.0


def test_bad_annotation_and_missing_checkpoint(ckpt_root: Path, data_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match="--annotation must be one of"):
        learned_benchmark("zara1", data_dir=data_dir, checkpoints=ckpt_root, trials=1, annotation="kalman")
    with pytest.raises(ValidationError, match="no emitter checkpoint"):
        learned_benchmark("zara1", data_dir=data_dir, checkpoints=tmp_path, trials=1, train_missing=False)


def test_a_checkpoint_without_crowd_fit_loads_with_its_rules_when_training_is_off(tmp_path: Path) -> None:
    """train_missing=False never trains: a pre-0.8.0 split model keeps the rules' smoothing, and the log
    names the command that fits it."""
    m = CrowdES.from_pretrained()
    m.emitter.save_pretrained(tmp_path / "zara1" / "emitter")
    crowdes.simulator.Simulator(m.simulator.net).save_pretrained(tmp_path / "zara1" / "simulator")
    lines: list[str] = []
    model = load_split_model("zara1", tmp_path, data_dir="data", train_missing=False, log=lines.append)
    assert model.simulator.rules.smoothing_s == crowdes.simulator.RolloutRules().smoothing_s
    assert any("no crowd smoothing fit (crowdes train smoothing --split zara1" in ln for ln in lines)
    assert "crowd_smoothing" not in model.simulator.meta


def test_cli_bad_threads_and_json_path_fail_at_once(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from crowdes.cli import main

    assert main(["benchmark", "--split", "eth", "--threads", "-1", "--data-dir", str(tmp_path)]) == 2
    assert "--threads must be >= 0, got -1" in capsys.readouterr().err
    bad = tmp_path / "missing" / "out.json"
    assert main(["benchmark", "--split", "eth", "--json", str(bad), "--data-dir", str(tmp_path)]) == 2
    assert f"--json {bad}: the folder" in capsys.readouterr().err


def test_old_import_paths_still_work() -> None:
    from crowdes._benchmark_cli import EMITTERS, format_table, ground_truth_benchmark, register
    from crowdes._benchmark_learned import learned_benchmark as old

    assert old is learned_benchmark and EMITTERS == crowdes.benchmark.EMITTERS
    assert ground_truth_benchmark is crowdes.benchmark.ground_truth_benchmark
    assert format_table is crowdes.benchmark.format_table and callable(register)


def test_an_appearance_fit_from_before_the_start_densities_is_refitted(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A split emitter fitted by 0.10.0 (no ``starts_scores``) gets the 0.11.0 fit, then its smoothing, when
    training is allowed; without, it is used as it is and a log line says so."""
    import shutil

    shutil.copytree(CrowdES.default_path(), tmp_path / "zara1")
    em = crowdes.emitter.Emitter.from_pretrained(tmp_path / "zara1" / "emitter")
    em.training_info["appearance_fit"].pop("starts_scores")
    em.training_info["appearance_fit"].pop("population_scores", None)
    em.save_pretrained(tmp_path / "zara1" / "emitter")
    calls: list[str] = []

    def fake_appearance(model_dir: Path, **kw: Any) -> dict[str, Any]:
        calls.append("appearance")
        e = crowdes.emitter.Emitter.from_pretrained(Path(model_dir) / "emitter")
        e.training_info["appearance_fit"].update(starts_scores={}, population_scores={})
        e.save_pretrained(Path(model_dir) / "emitter")
        return {}

    monkeypatch.setattr(crowdes.training, "fit_model_appearance", fake_appearance)
    monkeypatch.setattr(crowdes.training, "fit_model_smoothing", lambda *a, **k: calls.append("smoothing") or {})
    lines: list[str] = []
    load_split_model("zara1", tmp_path, data_dir="data", train_missing=False, log=lines.append)
    assert calls == [] and any("without the start densities" in ln for ln in lines)
    load_split_model("zara1", tmp_path, data_dir="data")
    assert calls == ["appearance", "smoothing"]
    load_split_model("zara1", tmp_path, data_dir="data")  # fitted now: nothing more
    assert calls == ["appearance", "smoothing"]


def test_missing_checkpoints_are_trained_with_the_documented_commands_settings(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """load_split_model trains through crowdes.training with exactly the settings that the argv of
    training_commands gives the CLI (parsed by the real ``crowdes`` parser), and restores the torch
    thread count that the simulator trainer changes."""
    from crowdes.cli import build_parser
    from crowdes.models.simulator_net import SimulatorNetConfig
    from crowdes.training.simulator import SimulatorTrainConfig

    default = CrowdES.from_pretrained()
    calls: dict[str, dict[str, Any]] = {}

    def fake_emitter(split: str, out: Path, **kw: Any) -> dict[str, Any]:
        calls["emitter"] = {"split": split, "out": out, **kw}
        em = copy.deepcopy(default.emitter)
        em.training_info.pop("appearance_fit", None)  # as trained: no M_A power fit yet
        em.save_pretrained(out)
        return {}

    def fake_appearance(model_dir: Path, **kw: Any) -> dict[str, Any]:
        calls["appearance"] = {"model": model_dir, **kw}
        em = crowdes.emitter.Emitter.from_pretrained(Path(model_dir) / "emitter")
        em.training_info["appearance_fit"] = {"starts_scores": {}, "population_scores": {}}
        em.config = em.config.model_copy(update={"appearance_power_seen": 3.0})
        em.save_pretrained(Path(model_dir) / "emitter")
        return {}

    def fake_simulator(split: str, out: Path, **kw: Any) -> dict[str, Any]:
        calls["simulator"] = {"split": split, "out": out, **kw}
        torch.set_num_threads(1)  # as the real trainer does
        crowdes.simulator.Simulator(default.simulator.net).save_pretrained(out)  # no crowd fit yet
        return {}

    def fake_smoothing(model_dir: Path, **kw: Any) -> dict[str, Any]:
        calls["smoothing"] = {"model": model_dir, **kw}
        sim = crowdes.simulator.Simulator.from_pretrained(Path(model_dir) / "simulator")
        sim.meta["crowd_smoothing"] = {"default": 0.35}
        sim.save_pretrained(Path(model_dir) / "simulator")
        return {}

    monkeypatch.setattr(crowdes.training, "train_emitter_checkpoint", fake_emitter)
    monkeypatch.setattr(crowdes.training, "train_simulator_checkpoint", fake_simulator)
    monkeypatch.setattr(crowdes.training, "fit_model_smoothing", fake_smoothing)
    monkeypatch.setattr(crowdes.training, "fit_model_appearance", fake_appearance)
    n = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        model = load_split_model("zara1", tmp_path, data_dir="data", device="cpu")
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(n)
    assert isinstance(model, CrowdES)
    assert model.simulator.rules.smoothing_s == 0.35  # the fitted smoothing is the model's
    assert model.emitter.config.appearance_power_seen == 3.0  # the fitted power is the model's
    em_argv, sim_argv, ap_argv, sm_argv = training_commands("zara1", tmp_path, "data", "cpu")
    parser = build_parser()
    ea, sa, ma = parser.parse_args(em_argv), parser.parse_args(sim_argv), parser.parse_args(sm_argv)
    # the third command: crowdes train appearance --split zara1 --model ROOT/zara1, before the smoothing
    aa, a = parser.parse_args(ap_argv), calls["appearance"]
    assert (str(a["model"]), a["split"], a["data_dir"], a["device"]) == (aa.model, aa.split, aa.data_dir, aa.device)
    assert aa.seeds == 2 and aa.fps is None and aa.recordings is None and list(calls).index("appearance") < list(
        calls).index("smoothing")
    defaults = inspect.signature(crowdes.training.appearance.fit_model_appearance).parameters
    assert defaults["seeds"].default == (0, 1) and defaults["eval_fps"].default is None
    # the fourth command: crowdes train smoothing --split zara1 --model ROOT/zara1 (seeds, rate: its defaults)
    m = calls["smoothing"]
    assert (str(m["model"]), m["split"], m["data_dir"], m["device"]) == (ma.model, ma.split, ma.data_dir, ma.device)
    assert ma.seeds == 2 and ma.fps is None and ma.recordings is None
    defaults = inspect.signature(crowdes.training.smoothing.fit_model_smoothing).parameters
    assert defaults["seeds"].default == (0, 1) and defaults["eval_fps"].default is None
    e, s = calls["emitter"], calls["simulator"]
    for args, call in ((ea, e), (sa, s)):
        assert (call["split"], str(call["out"]), call["data_dir"], call["seed"], call["device"]) == (
            args.split, args.out, args.data_dir, args.seed, args.device)
    # emitter: --quiet, --diffusion-steps EMITTER_STEPS, nothing else -> TrainSettings(diffusion_steps=...)
    assert e["progress"] is (not ea.quiet) and vars(e["settings"]) == vars(TrainSettings(diffusion_steps=EMITTER_STEPS))
    assert (ea.layout_steps, ea.diffusion_steps, ea.batch_size, ea.crops) == (None, EMITTER_STEPS, None, None)
    # simulator: --max-steps, --no-progress; every other flag at the CLI's default = the function's defaults
    assert s["max_steps"] == sa.max_steps == SIMULATOR_STEPS and s["progress"] is (not sa.no_progress)
    assert s.get("train_config") is None and s.get("net_config") is None
    defaults = inspect.signature(crowdes.training.all.train_simulator_checkpoint).parameters
    assert sa.threads == defaults["threads"].default and not sa.no_fit_smoothing
    assert SimulatorTrainConfig(
        epochs=sa.epochs, max_steps=sa.max_steps, batch_size=sa.batch_size, lr=sa.lr, seed=sa.seed,
        stride=sa.stride, time_reversal=not sa.no_time_reversal,
    ) == SimulatorTrainConfig(seed=0, max_steps=SIMULATOR_STEPS)
    assert SimulatorNetConfig(
        future=sa.future, history=sa.history, n_states=sa.states, state_mode=sa.state_mode,
        nav_horizon_s=sa.nav_horizon, hidden=sa.hidden,
    ) == SimulatorNetConfig()


def _src(mod: Any) -> list[Path]:
    p = Path(mod.__file__)
    return sorted(p.parent.glob("*.py")) if p.name == "__init__.py" else [p]


def test_benchmark_imports_no_cli_and_touches_no_private_attribute() -> None:
    import crowdes._benchmark_cli
    import crowdes._benchmark_learned

    files = _src(crowdes.benchmark) + _src(crowdes.training) + _src(crowdes._benchmark_learned)
    for f in files:
        tree = ast.parse(f.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                assert node.module != "crowdes.cli" and not (
                    node.module == "crowdes" and any(a.name == "cli" for a in node.names)), f
            elif isinstance(node, ast.Import):
                assert all(a.name != "crowdes.cli" for a in node.names), f
    for f in _src(crowdes.benchmark) + _src(crowdes._benchmark_cli) + _src(crowdes._benchmark_learned):
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Attribute):
                assert not (node.attr.startswith("_") and not node.attr.startswith("__")), (f, node.attr)
