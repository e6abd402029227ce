"""The pipeline's output smoothing fitted on generated crowds (``crowdes train smoothing``)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from crowdes.cli import main
from crowdes.datasets import load
from crowdes.errors import CheckpointError, ValidationError
from crowdes.pipeline import CrowdES
from crowdes.simulator import RolloutRules, Simulator
from crowdes.training import fit_crowd_smoothing, fit_model_smoothing


@pytest.fixture(scope="module")
def shipped() -> CrowdES:
    return CrowdES.from_pretrained()


def test_the_shipped_smoothing_is_the_fit_of_the_training_command(shipped: CrowdES, data_dir: Path) -> None:
    """The shipped simulator's ``crowd_smoothing`` (``crowdes train all`` fits it last) is reproduced on
    one of its recordings: the same Kinem. per sigma; the rules take its default."""
    table = shipped.simulator.meta["crowd_smoothing"]
    fit = table["fit"]
    assert fit["seeds"] == [0, 1] and fit["eval_fps"] == "native" and len(fit["recordings"]) == 8
    assert shipped.simulator.rules.smoothing_s == table["default"] in fit["grid"]
    rec = load("crowds_zara01", data_dir)
    got = fit_crowd_smoothing(shipped, [rec], seeds=fit["seeds"], grid=fit["grid"],
                              max_duration_s=fit["max_duration_s"])
    assert got["fit"]["per_recording"]["crowds_zara01"] == fit["per_recording"]["crowds_zara01"]
    # the chosen sigma is the argmin of the mean score
    row = got["fit"]["per_recording"]["crowds_zara01"]
    assert got["spline"] == got["default"] == fit["grid"][int(np.argmin(row))]
    # the smoothing matters: unsmoothed generated crowds are far rougher than the annotations
    assert row[0] > 2 * min(row)


def test_fit_checks_its_arguments(shipped: CrowdES, data_dir: Path) -> None:
    rec = load("crowds_zara01", data_dir)
    with pytest.raises(ValidationError, match="at least one training recording"):
        fit_crowd_smoothing(shipped, [])
    with pytest.raises(ValidationError, match="grid must be non-empty sigmas >= 0"):
        fit_crowd_smoothing(shipped, [rec], grid=[0.1, -0.2])
    with pytest.raises(ValidationError, match="at least one seed"):
        fit_crowd_smoothing(shipped, [rec], seeds=())
    with pytest.raises(ValidationError, match="max_duration_s"):
        fit_crowd_smoothing(shipped, [rec], max_duration_s=0)


def test_rules_follow_the_checkpoint_and_explicit_rules_win(shipped: CrowdES, tmp_path: Path) -> None:
    sim = shipped.simulator
    sim.save_pretrained(tmp_path / "a", extra={"crowd_smoothing": {"default": 0.45, "spline": 0.35, "fit": {}},
                                                "output_smoothing": {"spline": 0.1, "obsmat": 0.12},
                                                "train_seconds": 12.5})
    got = Simulator.from_pretrained(tmp_path / "a")
    assert got.rules.smoothing_s == 0.45 and got.smoothing_for(None) == 0.45
    assert got.smoothing_for("spline") == 0.35  # the crowd fit first
    assert got.smoothing_for("obsmat") == 0.12  # else the real-agent fit
    assert got.crowd_smoothing == {"default": 0.45, "spline": 0.35}
    assert Simulator.from_pretrained(tmp_path / "a", rules=RolloutRules(smoothing_s=0.0)).rules.smoothing_s == 0.0
    # a re-save keeps the whole summary
    got.save_pretrained(tmp_path / "b")
    meta = json.loads((tmp_path / "b" / "config.json").read_text())
    assert meta["train_seconds"] == 12.5 and meta["crowd_smoothing"]["default"] == 0.45
    # a checkpoint without a crowd fit keeps the rules' default
    sim.save_pretrained(tmp_path / "c", extra={"crowd_smoothing": None})
    assert Simulator.from_pretrained(tmp_path / "c").rules.smoothing_s == RolloutRules().smoothing_s


def test_cli_fits_and_stores_without_touching_the_weights(data_dir: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    d = tmp_path / "model"
    shutil.copytree(CrowdES.default_path(), d)
    cfg = json.loads((d / "simulator" / "config.json").read_text())
    cfg.pop("crowd_smoothing")
    (d / "simulator" / "config.json").write_text(json.dumps(cfg))
    weights = (d / "simulator" / "weights.pt").read_bytes()
    rc = main(["train", "smoothing", "--model", str(d), "--recordings", "crowds_zara01", "--seeds", "1",
               "--data-dir", str(data_dir), "--quiet", "--threads", "1"])
    assert rc == 0
    assert "crowd smoothing of" in capsys.readouterr().out
    meta = json.loads((d / "simulator" / "config.json").read_text())
    t = meta["crowd_smoothing"]
    assert t["fit"]["recordings"] == ["crowds_zara01"] and t["fit"]["seeds"] == [0]
    assert set(t) == {"spline", "default", "fit"} and t["spline"] == t["default"]
    assert (d / "simulator" / "weights.pt").read_bytes() == weights
    assert CrowdES.from_pretrained(d).simulator.rules.smoothing_s == t["default"]


def test_cli_errors_name_the_problem(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "smoothing", "--model", str(tmp_path)]) == 2
    assert "not a CrowdES checkpoint" in capsys.readouterr().err
    assert main(["train", "smoothing", "--model", str(CrowdES.default_path()), "--seeds", "0"]) == 2
    assert "--seeds must be >= 1" in capsys.readouterr().err
    with pytest.raises(ValidationError, match="a split or recordings, not both"):
        fit_model_smoothing(CrowdES.default_path(), split="zara1", recordings=["crowds_zara01"])
    with pytest.raises(CheckpointError):
        fit_model_smoothing(tmp_path)
