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


def _run_python(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip().splitlines()[-1]


@pytest.mark.parametrize("argv", [["--version"], ["scenes", "list"], ["scenes", "list", "--json"]])
def test_light_cli_commands_import_no_torch(argv: list[str]) -> None:
    code = (
        "import sys\nfrom crowdes.cli import main\n"
        f"try:\n    rc = main({argv!r})\nexcept SystemExit as e:\n    rc = e.code\n"
        "print(rc, 'torch' in sys.modules)"
    )
    assert _run_python(code) == "0 False"


def test_cli_command_table_matches_the_full_parser() -> None:
    import argparse

    from crowdes import cli

    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert set(sub.choices) == set(cli._COMMANDS)
    assert set(cli._COMMANDS.values()) == set(cli._SUBCOMMAND_MODULES)
    for name, module in cli._COMMANDS.items():  # each module registers its own commands
        one = cli.build_parser([module])
        sub1 = next(a for a in one._actions if isinstance(a, argparse._SubParsersAction))
        assert name in sub1.choices
    assert cli._modules_for(["scenes", "list"]) == ("crowdes._scenes_cli",)
    assert cli._modules_for(["--version"]) == ()
    assert cli._modules_for([]) is None and cli._modules_for(["-h"]) is None
    assert cli._modules_for(["nope"]) is None


def test_cli_unknown_command_lists_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["nope"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and all(c in err for c in ("evaluate", "train", "generate", "scenes"))


def test_public_object_model_is_lazy() -> None:
    code = (
        "import sys\nimport crowdes\ncrowdes.NavMesh; crowdes.Scene; crowdes.Controls\n"
        "print('torch' in sys.modules)"
    )
    assert _run_python(code) == "False"
    from crowdes import (  # noqa: F401
        AgentParams,
        Controls,
        CrowdES,
        CrowdScenario,
        Emitter,
        NavMesh,
        Scene,
        Simulator,
    )
    from crowdes.emitter import Emitter as E
    from crowdes.navmesh import NavMesh as N
    from crowdes.pipeline import CrowdES as C
    from crowdes.simulator import Simulator as S

    assert (Emitter, Simulator, NavMesh, CrowdES) == (E, S, N, C)
    for name in ("CrowdES", "Emitter", "Simulator", "NavMesh", "CrowdScenario", "AgentParams", "Controls",
                 "Scene"):
        assert name in crowdes.__all__ and name in dir(crowdes)


def test_metric_titles_are_the_report_titles() -> None:
    from crowdes.metrics import METRIC_KEYS, METRIC_TITLES, MetricReport

    assert list(METRIC_TITLES) == list(METRIC_KEYS[:8])
    text = str(MetricReport(**dict.fromkeys(METRIC_KEYS, 0.0)))
    assert all(t in text for t in METRIC_TITLES.values()) and "Col. (%)" in text


def test_python_m_crowdes_runs_the_cli() -> None:
    import subprocess
    import sys

    import crowdes

    r = subprocess.run([sys.executable, "-m", "crowdes", "--version"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == f"crowdes {crowdes.__version__}"
