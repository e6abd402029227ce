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


# ------------------------------------------------------------------ install profile (no torch)
_NO_TORCH = "import sys\nsys.modules['torch'] = None  # as if torch were not installed\n"
_MODEL_HINT = 'pip install torch==2.13.0 && pip install "crowdes[model]"'


def _run_without_torch(code: str, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", _NO_TORCH + code], capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.parametrize("argv", [
    ["generate", "--out", "never.csv"],
    ["generate", "--duration", "5", "--seed", "1", "--out", "never.csv"],
    ["train", "all", "--data-dir", "nowhere", "--out", "never"],
    ["benchmark", "--split", "zara1"],
])
def test_torch_commands_without_torch_say_the_extra_in_one_line(argv: list[str], tmp_path: Path) -> None:
    code = (f"from crowdes.cli import main\nrc = main({argv!r})\n"
            "print(rc, sys.modules.get('torch') is None)")
    out = subprocess.run([sys.executable, "-c", _NO_TORCH + code], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path)
    assert out.stdout.split() == ["2", "True"], out.stderr
    assert out.stderr == f"crowdes: error: 'crowdes {argv[0]}' needs the model extra: {_MODEL_HINT}\n"
    assert not (tmp_path / "never.csv").exists()


def test_torch_command_help_works_without_torch() -> None:
    out = _run_without_torch(
        "from crowdes.cli import main\ntry:\n    main(['generate', '--help'])\nexcept SystemExit as e:\n"
        "    print('rc', e.code)\n")
    assert out.returncode == 0, out.stderr
    assert "--duration" in out.stdout and out.stdout.split()[-2:] == ["rc", "0"]


def test_evaluate_render_convert_work_without_torch(golden_dir: Path, tmp_path: Path) -> None:
    case = golden_dir / "synthetic_types_5fps"
    res = tmp_path / "m.json"
    csv = tmp_path / "t.csv"
    code = (
        "from crowdes.cli import main\n"
        f"rc = main(['evaluate', {str(case / 'generated.csv.gz')!r}, {str(case / 'reference.csv.gz')!r}, "
        f"'--scene', {str(case / 'scene.json')!r}, '--json', {str(res)!r}])\n"
        "import numpy as np\nfrom crowdes import CrowdScenario\n"
        "CrowdScenario.from_columns({'agent_id': [0] * 5 + [1] * 5, 'frame': list(range(5)) * 2,\n"
        "    'x': np.linspace(10, 20, 10), 'y': np.full(10, 20.0)}, fps=5).to_csv("
        f"{str(csv)!r})\n"
        f"rc2 = main(['render', {str(csv)!r}, '--scene', 'campus', '--heatmap', "
        f"{str(tmp_path / 'h.png')!r}, '--quiet'])\n"
        f"rc3 = main(['convert', {str(csv)!r}, {str(tmp_path / 't.sqlite')!r}, '--fps', '5'])\n"
        "print(rc, rc2, rc3, sys.modules.get('torch') is None)"
    )
    out = _run_without_torch(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-4:] == ["0", "0", "0", "True"], out.stdout + out.stderr
    assert (tmp_path / "t.sqlite").stat().st_size > 0
    want = json.loads((case / "expected.json").read_text())["metrics"]
    assert json.loads(res.read_text())["dtw"] == pytest.approx(want["DTW"], rel=1e-9)
    assert (tmp_path / "h.png").stat().st_size > 0


def test_torch_backed_names_raise_an_import_error_naming_the_extra() -> None:
    code = (
        "import crowdes\nfrom crowdes import Controls, CrowdScenario, NavMesh, Scene  # no torch needed\n"
        "for name in ('CrowdES', 'Emitter', 'Simulator'):\n"
        "    try:\n        getattr(crowdes, name)\n    except ImportError as exc:\n"
        "        print(type(exc).__name__, exc.name, str(exc).count(chr(10)), '[model]' in str(exc))\n"
        "try:\n    from crowdes import CrowdES\nexcept ImportError as exc:\n    print('from-import', exc.name)\n"
    )
    out = _run_without_torch(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines() == [
        "ImportError CrowdES 0 True", "ImportError Emitter 0 True", "ImportError Simulator 0 True",
        "from-import CrowdES",
    ]


def test_version_is_fast_and_imports_nothing_heavy() -> None:
    import time

    code = ("import sys\nfrom crowdes.cli import main\ntry:\n    main(['--version'])\nexcept SystemExit:\n"
            "    pass\nprint(sorted(m for m in ('numpy', 'pydantic', 'torch', 'scipy') if m in sys.modules))")
    assert _run_python(code) == "[]"
    best = float("inf")
    for _ in range(3):  # best of 3: about 0.1 s here; the bound leaves room for a loaded machine
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "crowdes", "--version"], capture_output=True, check=True)
        best = min(best, time.perf_counter() - t0)
    assert best < 0.5, f"crowdes --version took {best:.2f} s"


def _requirements() -> tuple[list[str], dict[str, list[str]]]:
    import tomllib

    project = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    return project["dependencies"], project["optional-dependencies"]


def test_core_install_has_no_torch_and_the_model_extra_keeps_the_cpu_build() -> None:
    from packaging.requirements import Requirement

    core, extras = _requirements()
    names = {Requirement(r).name.lower() for r in core}
    assert not names & {"torch", "pot"}, "the core install must not pull torch or POT"
    assert {Requirement(r).name.lower() for r in extras["model"]} >= {"torch", "pot"}
    assert {Requirement(r).name.lower() for r in extras["io"]} >= {"pyarrow", "pandas"}
    for group in [core, *extras.values()]:
        for r in map(Requirement, group):
            if r.name.lower() == "torch":  # never make pip replace the CPU build of the README
                assert r.specifier.contains("2.13.0"), r


def _readme_command(title: str) -> str:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    block = text.split(f"**{title}**", 1)[1].split("```bash\n", 1)[1].split("\n```", 1)[0]
    assert "\n" not in block.strip(), f"README {title!r}: one command line"
    return block.strip()


def test_readme_commands_and_ci_run() -> None:
    run_job = _readme_command("Run the main job")
    assert run_job.startswith("python3 -m venv .venv && . .venv/bin/activate && pip install torch==2.13.0 && ")
    assert 'pip install -e ".[model]"' in run_job and "crowdes generate" in run_job
    tests = _readme_command("Run the tests")
    assert tests.startswith("python3 -m venv .venv && . .venv/bin/activate && pip install torch==2.13.0 && ")
    _, extras = _requirements()
    listed = tests.split('pip install -e ".[', 1)[1].split("]", 1)[0].split(",")
    # every extra but jupedsim (~1.2 GB of PySide6 + VTK for one round-trip test, skipped without it)
    assert set(listed) == set(extras) - {"jupedsim"}, "the test command installs every extra the tests need"
    ci = (REPO / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    marker = next(i for i, line in enumerate(ci) if "README test command" in line)
    assert ci[marker + 1] == tests, ".ci/run must run exactly the README's test command"
