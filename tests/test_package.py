"""Package-level contracts: torch-free imports, CLI basics, examples."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import crowdes
from crowdes.cli import main

REPO = Path(__file__).resolve().parents[1]


def test_light_modules_import_without_torch() -> None:
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "import crowdes, crowdes.metrics, crowdes.scenario, crowdes.scene, crowdes.params\n"
        "import importlib.util\n"
        "for m in ('crowdes.navmesh', 'crowdes.datasets'):\n"
        "    if importlib.util.find_spec(m) is not None: importlib.import_module(m)\n"
        "import importlib\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", "import importlib\n" + code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_version_and_exports() -> None:
    assert crowdes.__version__.count(".") == 2
    for name in ("CrowdScenario", "Scene", "AgentParams", "AgentType", "CrowdESError"):
        assert name in crowdes.__all__ and hasattr(crowdes, name)


def test_cli_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert crowdes.__version__ in capsys.readouterr().out


def test_cli_evaluate_golden(golden_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    case = golden_dir / "synthetic_types_5fps"
    out = tmp_path / "m.json"
    rc = main([
        "evaluate", str(case / "generated.csv.gz"), str(case / "reference.csv.gz"),
        "--scene", str(case / "scene.json"), "--json", str(out),
    ])
    assert rc == 0
    assert "Kinem." in capsys.readouterr().out
    got = json.loads(out.read_text())
    want = json.loads((case / "expected.json").read_text())["metrics"]
    assert got["dtw"] == pytest.approx(want["DTW"], rel=1e-9)
    assert got["collision"] == pytest.approx(100 * want["Collision"], rel=1e-9)


def test_cli_evaluate_generated_fps_resamples(golden_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from crowdes import CrowdScenario

    case = golden_dir / "synthetic_types_5fps"
    gen = CrowdScenario.from_csv(case / "generated.csv.gz", fps=5, coords="pixel")
    gen.resample(10).to_csv(tmp_path / "g10.csv")
    out = tmp_path / "m.json"
    rc = main(["evaluate", str(tmp_path / "g10.csv"), str(case / "reference.csv.gz"),
               "--scene", str(case / "scene.json"), "--generated-fps", "10", "--json", str(out)])
    assert rc == 0
    want = json.loads((case / "expected.json").read_text())["metrics"]
    # resampling 5 -> 10 -> 5 fps is lossless for linear tracks at the original frames
    assert json.loads(out.read_text())["dtw"] == pytest.approx(want["DTW"], rel=1e-9)


def test_cli_bad_input_exit_code_2(tmp_path: Path, golden_dir: Path) -> None:
    case = golden_dir / "synthetic_types_5fps"
    bad = tmp_path / "bad.csv"
    bad.write_text("scene,agent_id,agent_type,frame,x,y\ns,0,0,0,oops,1\n")
    out = subprocess.run(
        [sys.executable, "-m", "crowdes.cli", "evaluate", str(bad), str(case / "reference.csv.gz"),
         "--scene", str(case / "scene.json")],
        capture_output=True, text=True,
    )
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "line 2" in lines[0] and "'oops'" in lines[0]
