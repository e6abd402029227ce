"""User code type-checks as the documentation writes it: plain ``mypy --strict``, no pydantic plugin.

One mypy run (a fresh cache under tmp) checks examples/*.py, a snippet with every documented
constructor form of ``Controls``, ``AgentParams``, ``Region`` and ``Scene`` (lists, tuples, dicts,
nested-list homographies, numpy arrays and scalars), and a snippet of wrong calls that must be
refused, so that the check is not vacuous (a constructor typed ``**Any`` would accept them).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((REPO / "examples").glob("*.py"))

GOOD = '''\
from __future__ import annotations

from pathlib import Path

import numpy as np

from crowdes import AgentParams, AgentType, Controls, Region, Scene, scenes

a = AgentParams(pace=1.3, start_time=2, start=(0.0, 1.0), end=[10, 1])
b = AgentParams(agent_type="rider", pace=np.float32(4.0), start_time=np.int64(0),
                start=np.array([1.0, 2.0]), end=(3, 4), agent_id=np.int64(7), group_id=None)
c = AgentParams(agent_type=AgentType.VEHICLE, pace=8, start_time=0.5, start=[0, 0], end=[5, 5])
d = AgentParams(agent_type=1, pace=2, start_time=0, start=(0, 0), end=(1, 1))

mix: dict[str, float] = {"pedestrian": 0.9, "rider": 0.1}
paces: dict[AgentType, float] = {AgentType.RIDER: 4.0}
by_number: dict[int, float] = {0: 1.2}
polygon = [(0.0, 0.0), (4.0, 0.0), (4.0, 3.0)]
controls = [
    Controls(population=20, pace_scale=1.2, type_mix={"pedestrian": 0.9, "rider": 0.1}),
    Controls(population=np.int64(3), population_multiplier=2, seed=0, emitter_seed=np.uint64(1)),
    Controls(population_schedule=[(0, 5), (600, 30)]),
    Controls(population_schedule=[[0, 5], [600.0, 30]]),
    Controls(population_schedule=np.array([[0, 5], [600, 30]])),
    Controls(type_mix=mix, pace_by_type=paces),
    Controls(type_mix=(0.8, 0.2, 0.0), pace_by_type={"rider": 3.0, "vehicle": 9}),
    Controls(type_mix={AgentType.PEDESTRIAN: 1.0}, pace_by_type={0: 1.1}),
    Controls(type_mix=[1, 0, 0], pace_by_type=by_number),
    Controls(type_mix=np.array([0.5, 0.5, 0.0]), group_size_probs=np.array([0.5, 0.5])),
    Controls(group_size_probs=(0.5, 0.4, 0.1)),
    Controls(group_size_probs=[1.0]),
    Controls(spawn_region=polygon, destination_region=[polygon, polygon]),
    Controls(spawn_region=scenes.regions("campus")["entrances"]),
    Controls(spawn_region=np.ones((4, 4), dtype=bool), destination_region=Region.of(polygon)),
    Controls(spawn_region=Path("mask.png"), destination_region="mask.png"),
    Controls(agents=[a, b]),
    Controls(agents=(a,)),
    Controls(agents=[{"pace": 1.0, "start_time": 0.0, "start": (0, 0), "end": (1, 1)}]),
    Controls(on_emit=lambda agents: [p for p in agents if p.agent_type != AgentType.VEHICLE]),
    Controls(homography=[[0.1, 0, 0], [0, 0.1, 0], [0, 0, 1]]),
    Controls(homography=np.eye(3)),
    Controls(meters_per_pixel=0.05),
    # literals mixing ints and floats (mypy infers list[object] for them without a precise context)
    Controls(spawn_region=[(0, 0), (4.5, 0), (4, 3)], destination_region=[[0, 0], [4.5, 0], [4, 3]]),
    Controls(spawn_region=[[(0, 0), (4.5, 0), (4, 3)], [(1, 1), (2, 2.5), (3, 1)]]),
    Controls(population_schedule=[[0, 5], [10.5, 30]], type_mix=[1, 0.5, 0]),
]
regions = [
    Region(polygons=[polygon]),
    Region(polygons=[[[0, 0], [4, 0], [4, 3]]]),
    Region(polygons=[np.array(polygon)]),
    Region(mask=[[0, 1], [1, 1]]),
    Region(mask=np.ones((3, 3), dtype=bool)),
    Region(polygons=(tuple(polygon),), mask="mask.png"),
    Region(polygons=[[[0, 0], [4.5, 0], [4, 3]]], mask=[[0, 1], [1, True]]),
]
scene_list = [
    Scene(height=480, width=640, homography=[[0.02, 0, 0], [0, 0.02, 0], [0, 0, 1]], fps=25),
    Scene(480, 640),
    Scene(height=np.int64(400), width=np.int32(300), homography=np.eye(3), fps=np.float64(5),
          length=np.int64(100), name="plaza"),
    Scene(height=2, width=2, semantic=[[1, 1], [1, 1]], walkable=[[True, False], [True, True]],
          walkable_classes=[1, 2]),
]

# the attributes stay the precise, normalised types
shares: tuple[float, float, float] | None = controls[0].type_mix
knots: tuple[tuple[float, float], ...] | None = controls[2].population_schedule
start: tuple[float, float] = a.start
kind: AgentType = b.agent_type
explicit: tuple[AgentParams, ...] = controls[16].agents
spawn: Region | None = controls[12].spawn_region
side: int = scene_list[0].height
'''

# (line of code, what mypy must say about it)
BAD = [
    ('Controls(population="5")', "population"),
    ("Controls(popluation=5)", 'Unexpected keyword argument "popluation"'),
    ("Controls(type_mix=0.5)", "type_mix"),
    ('Controls(agents=["agent"])', 'List item 0 has incompatible type "str"'),
    ("AgentParams(pace=1.0, start_time=0.0, start=(0, 0))", 'Missing named argument "end"'),
    ('AgentParams(pace="fast", start_time=0, start=(0, 0), end=(1, 1))', "pace"),
    ("Region(polygons=3)", "polygons"),
    ('Scene(height="480", width=640)', "height"),
    ("Scene(height=480)", 'Missing positional argument "width"'),
]


@pytest.fixture(scope="module")
def mypy_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[str]]:
    pytest.importorskip("mypy", reason="mypy is in the dev extra")
    tmp = tmp_path_factory.mktemp("typing")
    (tmp / "documented_forms.py").write_text(GOOD, encoding="utf-8")
    bad_lines = ["from crowdes import AgentParams, Controls, Region, Scene", ""]
    bad_lines += [f"{code}  # expect: {what}" for code, what in BAD]
    (tmp / "wrong_forms.py").write_text("\n".join(bad_lines) + "\n", encoding="utf-8")
    # an explicit config file without the pydantic plugin (the repository's pyproject names it)
    (tmp / "mypy.ini").write_text("[mypy]\n", encoding="utf-8")
    files = [str(p) for p in EXAMPLES] + [str(tmp / "documented_forms.py"), str(tmp / "wrong_forms.py")]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO / "src"), os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run(
        [sys.executable, "-m", "mypy", "--strict", "--config-file", str(tmp / "mypy.ini"),
         "--cache-dir", str(tmp / "cache"), "--no-error-summary", "--hide-error-context",
         "--show-error-codes", *files],
        capture_output=True, text=True, cwd=tmp, env=env, timeout=300,
    )
    assert out.returncode in (0, 1), out.stdout + out.stderr  # 1 = type errors (the wrong forms)
    errors: dict[str, list[str]] = {}
    for line in out.stdout.splitlines():
        m = re.match(r"(.+?\.py):(\d+): (error|note): (.*)", line)
        if m and m.group(3) == "error":
            errors.setdefault(Path(m.group(1)).name, []).append(f"{m.group(2)}: {m.group(4)}")
    return errors


@pytest.mark.parametrize("example", [p.name for p in EXAMPLES])
def test_example_type_checks_strict_without_plugin(mypy_run: dict[str, list[str]], example: str) -> None:
    assert mypy_run.get(example, []) == []


def test_documented_forms_type_check(mypy_run: dict[str, list[str]]) -> None:
    assert mypy_run.get("documented_forms.py", []) == []


@pytest.mark.parametrize(("index", "case"), list(enumerate(BAD)), ids=[c for c, _ in BAD])
def test_wrong_forms_are_refused(mypy_run: dict[str, list[str]], index: int, case: tuple[str, str]) -> None:
    line = index + 3  # after the import and a blank line
    found = [e for e in mypy_run.get("wrong_forms.py", []) if e.startswith(f"{line}: ")]
    assert found, f"mypy accepted {case[0]!r}"
    assert any(case[1] in e for e in found), found


def test_documented_forms_run(tmp_path: Path) -> None:
    """The snippet's forms are accepted at run time too (the mask PNG is written first)."""
    from PIL import Image

    Image.new("L", (4, 4), 255).save(tmp_path / "mask.png")
    out = subprocess.run([sys.executable, "-c", GOOD], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr


def _stub_init(path: Path, cls_name: str) -> tuple[list[str], set[str]]:
    """(parameter names, those with a default) of the type-checking ``__init__`` of ``cls_name``."""
    import ast

    tree = ast.parse(path.read_text(encoding="utf-8"))
    cls = next(n for n in ast.walk(tree) if isinstance(n, ast.ClassDef) and n.name == cls_name)
    init = next(n for block in cls.body if isinstance(block, ast.If)
                for n in block.body if isinstance(n, ast.FunctionDef) and n.name == "__init__")
    a = init.args
    pos = [x.arg for x in a.args[1:]]
    names = pos + [x.arg for x in a.kwonlyargs]
    with_default = set(pos[len(pos) - len(a.defaults):]) if a.defaults else set()
    with_default |= {x.arg for x, d in zip(a.kwonlyargs, a.kw_defaults, strict=True) if d is not None}
    return names, with_default


@pytest.mark.parametrize("name", ["AgentParams", "Controls", "Region", "Scene"])
def test_typed_constructor_matches_the_fields(name: str) -> None:
    """The ``__init__`` declared for type checkers lists exactly the fields, with the same defaults."""
    import dataclasses

    import crowdes

    cls = getattr(crowdes, name)
    if dataclasses.is_dataclass(cls):
        fields = {f.name: f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
                  for f in dataclasses.fields(cls) if f.init}
        src = REPO / "src" / "crowdes" / "scene.py"
    else:
        fields = {k: f.is_required() for k, f in cls.model_fields.items()}
        src = REPO / "src" / "crowdes" / "params" / ("_region.py" if name == "Region" else "__init__.py")
    names, with_default = _stub_init(src, name)
    assert names == list(fields), "the typed __init__ lists the fields in order"
    assert {k for k, required in fields.items() if not required} == with_default
