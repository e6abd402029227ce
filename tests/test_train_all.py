"""``crowdes train all`` on one real recording with a tiny budget: the checkpoint it writes loads
and generates."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import crowdes.training
from crowdes.errors import ValidationError
from crowdes.pipeline import CrowdES
from crowdes.training import train_all, train_simulator_checkpoint


def test_train_all_writes_a_loadable_model(data_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "model"
    info = train_all(data_dir, out, recordings=["crowds_zara01"], seed=0,
                     emitter_settings={"layout_steps": 2, "diffusion_steps": 2}, simulator_steps=2,
                     progress=False)
    assert info["training_data"] == ["crowds_zara01"]
    assert info["simulator"]["steps"] == 2
    assert json.loads((out / "config.json").read_text())["format"] == "crowdes-pipeline"
    # then the M_A power: one recording has no sibling on its camera, so the first power, without a rollout
    ecfg = json.loads((out / "emitter" / "config.json").read_text())
    assert ecfg["training"]["appearance_fit"]["recordings"] == [] and ecfg["emitter"]["appearance_power_seen"] == 1.0
    assert ecfg["emitter"]["seen_scenes"] == []
    # the last step fitted the output smoothing on the model's own crowds on its recordings
    fit = json.loads((out / "simulator" / "config.json").read_text())["crowd_smoothing"]
    assert fit["fit"]["recordings"] == ["crowds_zara01"]
    # one recording: the spline sigma is the default's, unless its annotation emulation won (sigma 0 then)
    assert fit["spline"] == (0.0 if "spline" in fit.get("annotation", {}) else fit["default"])
    assert CrowdES.from_pretrained(out).simulator.rules.smoothing_s == fit["default"]
    sc = CrowdES.from_pretrained(out).generate("campus", 20, seed=0, progress=False)
    assert sc.n_agents > 0 and sc.fps == 5
    assert sc.frame.min() >= 0 and sc.frame.max() < 100


def test_population_correlation_is_fitted_from_the_recordings() -> None:
    """Persistent populations give a high rho, independent window counts a low one."""
    import numpy as np

    from crowdes.training._emit_data import fit_population_correlation

    rng = np.random.default_rng(0)
    level = np.repeat(np.cumsum(rng.normal(size=60)).round() + 20, 50)  # a random walk of the level
    noise = np.repeat(rng.poisson(5, size=60), 50)
    hi, n_hi = fit_population_correlation([level], 50)
    lo, n_lo = fit_population_correlation([noise], 50)
    assert n_hi == n_lo == 59
    assert hi > 0.8 and lo < 0.3
    assert fit_population_correlation([np.full(500, 3)], 50) == (0.0, 0)  # constant: no information


def test_checkpoint_entry_points_are_public_and_check_their_arguments(tmp_path: Path) -> None:
    from crowdes.training.simulator import SimulatorTrainConfig

    assert set(crowdes.training.__all__) >= {"train_all", "train_emitter_checkpoint", "train_simulator_checkpoint"}
    with pytest.raises(ValidationError, match="inside train_config"):
        train_simulator_checkpoint("zara1", tmp_path, train_config=SimulatorTrainConfig(), max_steps=3)
    with pytest.raises(ValidationError, match="inside train_config"):
        train_simulator_checkpoint("zara1", tmp_path, train_config=SimulatorTrainConfig(), seed=1)


def test_the_shipped_emitter_options_come_from_the_training_command(data_dir: Path) -> None:
    """``crowdes train all --opening-snap 1 --class-ratio-split sdd`` (docs/model_card.md) gives the shipped
    emitter's ``opening_snap`` and its class preference, fitted on the SDD training videos with known
    semantics (the same numbers as in ``crowdes/assets/default``)."""
    from crowdes.training.all import _shipped_fields

    shipped = CrowdES.from_pretrained()
    em = CrowdES.from_pretrained().emitter
    em.config = em.config.model_copy(update={"opening_snap": 0.0, "class_walk_ratio": None})
    em = _shipped_fields(em, 1.0, "sdd", data_dir)
    assert em.config.opening_snap == 1.0
    assert em.config.class_walk_ratio == pytest.approx(shipped.emitter.config.class_walk_ratio, rel=1e-9)
    fit = em.training_info["class_walk_ratio_fit"]
    assert fit["recordings"] == shipped.emitter.training_info["class_walk_ratio_fit"]["recordings"]


def test_train_all_rejects_a_split_without_semantics(data_dir: Path, tmp_path: Path) -> None:
    from crowdes.errors import DatasetError
    from crowdes.training.all import _shipped_fields

    em = CrowdES.from_pretrained().emitter
    with pytest.raises(DatasetError, match="class-ratio-split zara1: no training recording with known semantics"):
        _shipped_fields(em, None, "zara1", data_dir)
