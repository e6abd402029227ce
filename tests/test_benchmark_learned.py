"""``crowdes benchmark --emitter learned``: protocol keys, the annotation-smoothing rows, errors."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from crowdes import CrowdES
from crowdes._benchmark_learned import learned_benchmark
from crowdes.errors import ValidationError


@pytest.fixture(scope="module")
def ckpt_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Per-split checkpoints for zara1 made from the shipped default model, with a fitted
    spline smoothing far from the default so that the annotation row must differ."""
    root = tmp_path_factory.mktemp("ckpt")
    m = CrowdES.from_pretrained()
    m.emitter.save_pretrained(root / "zara1" / "emitter")
    m.simulator.save_pretrained(root / "zara1" / "simulator", extra={"output_smoothing": {"spline": 0.8}})
    return root


def test_annotation_both_smooths_one_rollout_two_ways(ckpt_root: Path, data_dir: Path) -> None:
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        res = learned_benchmark("zara1", data_dir=data_dir, checkpoints=ckpt_root, trials=1, fps=5.0,
                                methods=("crowdes",), train_missing=False, annotation="both", log=lambda s: None)
    finally:
        torch.set_num_threads(n)
    a, b = res["crowdes"], res["crowdes_annotation"]
    assert res["protocol"]["annotation"] == "both"
    assert res["protocol"]["smoothing_s"] == {"default": 0.2, "crowds_zara01": 0.8}
    # the same rollout: who is where (counted per cell) hardly changes with the smoothing ...
    assert a["population"] == pytest.approx(b["population"], abs=0.05)
    # ... the motion does (0.8 s sigma flattens the accelerations)
    assert a["kinematics"] != b["kinematics"]
    assert set(res["std"]) == {"crowdes", "crowdes_annotation"}
    assert all(v == 0.0 for v in res["std"]["crowdes"].values())  # one seed: no spread over seeds


def test_bad_annotation_and_missing_checkpoint(ckpt_root: Path, data_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match="--annotation must be one of"):
        learned_benchmark("zara1", data_dir=data_dir, checkpoints=ckpt_root, trials=1, annotation="kalman")
    with pytest.raises(ValidationError, match="no emitter checkpoint"):
        learned_benchmark("zara1", data_dir=data_dir, checkpoints=tmp_path, trials=1, train_missing=False)


def test_cli_bad_threads_and_json_path_fail_at_once(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from crowdes.cli import main

    assert main(["benchmark", "--split", "eth", "--threads", "-1", "--data-dir", str(tmp_path)]) == 2
    assert "--threads must be >= 0, got -1" in capsys.readouterr().err
    bad = tmp_path / "missing" / "out.json"
    assert main(["benchmark", "--split", "eth", "--json", str(bad), "--data-dir", str(tmp_path)]) == 2
    assert f"--json {bad}: the folder" in capsys.readouterr().err
