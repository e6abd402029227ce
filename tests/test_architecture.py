"""The layer graph of ../shared/DESIGN.md, enforced from the import statements of every module.

Each module of ``src/crowdes`` belongs to one layer (table below, as in DESIGN.md "The pieces").
A module may import its own package, and the modules that its row lists; never upward, never
sideways into another package's private (``_``-prefixed) modules, and nothing imports the CLI.
Imports inside functions count too (they are still dependencies), except the root package's
lazy ``__getattr__`` and the CLI's sub-command table, which name modules as strings.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "crowdes"

# unit -> layer; a unit is a top-level module or package of crowdes
LAYER: dict[str, int] = {
    "errors": 0, "_types": 0, "_version": 0, "_model": 0, "_image": 0, "_limits": 0,
    "params": 1, "scene": 1, "scenario": 1, "navmesh": 1, "datasets": 1,
    "scenes": 2, "io": 2, "metrics": 2, "models": 2,
    "emitter": 3, "simulator": 3, "baselines": 3, "render": 3,
    "pipeline": 4,
    "training": 5, "benchmark": 5, "batch": 5,
    "cli": 6,
}
# what each unit may import besides its own package and layer 0 (DESIGN.md's "may import" column)
MAY_IMPORT: dict[str, set[str]] = {
    "params": set(), "scene": set(), "navmesh": set(),
    "scenario": {"params", "scene", "navmesh"},
    "datasets": {"params", "scene", "scenario", "navmesh"},
    "scenes": {"params", "scene", "scenario", "navmesh", "datasets"},
    "io": {"params", "scene", "scenario", "navmesh", "datasets"},
    "metrics": {"params", "scene", "scenario", "navmesh", "datasets"},
    "models": set(),
    "emitter": {u for u, k in LAYER.items() if 1 <= k <= 2},
    "simulator": {u for u, k in LAYER.items() if 1 <= k <= 2},
    "baselines": {u for u, k in LAYER.items() if 1 <= k <= 2} - {"models"},
    "render": {u for u, k in LAYER.items() if 1 <= k <= 2},
    "pipeline": {u for u, k in LAYER.items() if 1 <= k <= 3},
    "training": {u for u, k in LAYER.items() if 1 <= k <= 4},
    "benchmark": {u for u, k in LAYER.items() if 1 <= k <= 5} - {"batch"},
    "batch": {u for u, k in LAYER.items() if 1 <= k <= 4} | {"io"},
    "cli": set(LAYER),
}
# the sub-command modules of the CLI layer that sit beside the library modules they serve
CLI_MODULES = {"crowdes.__main__", "crowdes._ablate_cli", "crowdes._benchmark_cli", "crowdes._generate_cli", "crowdes._scenes_cli", "crowdes._cli_io",
               "crowdes.metrics._cli", "crowdes.datasets._cli", "crowdes.training._cli",
               "crowdes.io._cli", "crowdes._batch_cli"}
# compatibility modules at old import paths: they belong to the unit they re-export
ALIAS = {"_benchmark_learned": "benchmark", "_separation": "scenario", "_semantics": "scene", "_openings": "scene",
         "_overlay": "render"}
TORCH_FREE = ("crowdes", "crowdes.navmesh", "crowdes.metrics", "crowdes.datasets", "crowdes.scenes",
              "crowdes.baselines", "crowdes.scenario", "crowdes.params", "crowdes.scene", "crowdes.errors")


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(SRC.rglob("*.py")):
        rel = p.relative_to(SRC.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _unit(mod: str) -> str | None:
    parts = mod.split(".")
    return ALIAS.get(parts[1], parts[1]) if len(parts) > 1 else None


def _type_only(tree: ast.AST) -> set[int]:
    """Ids of the import nodes under ``if TYPE_CHECKING:``."""
    out: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            out |= {id(n) for b in node.body for n in ast.walk(b)}
    return out


def _imports(path: Path, mod: str) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    skip = _type_only(tree) if mod == "crowdes" else set()  # the root's type-only names are lazy
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.append((node.lineno, target))
            # ``from crowdes.x import _private_module`` is a private module import too
            out += [(node.lineno, f"{target}.{a.name}") for a in node.names
                    if a.name.startswith("_") and f"{target}.{a.name}" in MODULES]
    return [(n, t) for n, t in out if t == "crowdes" or t.startswith("crowdes.")]


MODULES = _modules()


def _violations() -> list[str]:
    bad = []
    for mod, path in MODULES.items():
        src_unit = _unit(mod)
        if src_unit is None:  # the root package: eager imports of layers 0-1 only (the rest lazily)
            allowed_root = {u for u, k in LAYER.items() if k <= 1}
            for line, target in _imports(path, mod):
                if _unit(target) not in allowed_root:
                    bad.append(f"{mod}:{line} imports {target} (the root imports layers 0-1 eagerly only)")
            continue
        is_cli = mod in CLI_MODULES or src_unit == "cli"
        layer_unit = "cli" if is_cli else src_unit
        if layer_unit not in LAYER:
            bad.append(f"{mod}: module {src_unit!r} is in no layer of the table")
            continue
        for line, target in _imports(path, mod):
            tu = _unit(target)
            if tu is None:
                if not is_cli:
                    bad.append(f"{mod}:{line} imports the root package (use the defining module)")
                continue
            if target in CLI_MODULES or tu == "cli":
                if not is_cli:
                    bad.append(f"{mod}:{line} imports the CLI ({target})")
                continue
            if tu == src_unit:
                continue
            if tu not in LAYER:
                bad.append(f"{mod}:{line} imports {target}, which is in no layer")
                continue
            if LAYER[tu] != 0 and tu not in MAY_IMPORT[layer_unit]:
                bad.append(f"{mod}:{line} ({layer_unit}, layer {LAYER[layer_unit]}) imports {target} "
                           f"({tu}, layer {LAYER[tu]})")
            private = [p for p in target.split(".")[2:] if p.startswith("_")]
            if private and not is_cli:
                bad.append(f"{mod}:{line} imports {target}: a private module of another package")
    return bad


def test_every_module_is_in_a_layer_and_imports_downwards_only() -> None:
    bad = _violations()
    assert not bad, "layer violations:\n" + "\n".join(bad)


def test_the_checker_catches_an_upward_and_a_private_import(tmp_path: Path) -> None:
    # the checker itself: a metrics module importing the pipeline, and one importing a private module
    p = tmp_path / "m.py"
    p.write_text("from crowdes.pipeline import CrowdES\nfrom crowdes.simulator._state import X\n")
    got = _imports(p, "crowdes.metrics._x")
    assert ("crowdes.pipeline" in [t for _, t in got]) and ("crowdes.simulator._state" in [t for _, t in got])


_STATE_USERS = ("pipeline", "benchmark")


@pytest.mark.parametrize("unit", _STATE_USERS)
def test_facade_stream_and_benchmark_touch_no_private_attribute(unit: str) -> None:
    """``x._name`` is allowed on ``self`` / ``cls`` only: no reaching into another object's state."""
    bad = []
    for mod, path in MODULES.items():
        if _unit(mod) != unit:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
                    and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))):
                bad.append(f"{mod}:{node.lineno} .{node.attr}")
    assert not bad, "private attribute access:\n" + "\n".join(bad)


def test_light_packages_import_no_torch() -> None:
    code = ("import sys\nimport " + ", ".join(TORCH_FREE) + "\n"
            "import crowdes\nfrom crowdes import NavMesh, Scene, CrowdScenario, AgentParams, Controls\n"
            "assert 'torch' not in sys.modules, sorted(m for m in sys.modules if m.startswith('torch'))[:3]\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr


def _is_kernel(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    """A numba-compiled function (``@nb.njit(...)``, ``@njit``...): kernels are exempt from the size rule."""
    for d in fn.decorator_list:
        f = d.func if isinstance(d, ast.Call) else d
        name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
        if name in ("njit", "jit", "vectorize", "guvectorize", "stencil"):
            return True
    return False


def test_module_sizes() -> None:
    """No module over ~500 lines (numba kernel modules excepted), no function over ~80 lines."""
    big = []
    for mod, path in MODULES.items():
        text = path.read_text(encoding="utf-8")
        n = text.count("\n")
        if n > 530 and "@nb.njit" not in text and "@njit" not in text:
            big.append(f"{mod}: {n} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not _is_kernel(node):
                length = (node.end_lineno or node.lineno) - node.lineno + 1
                if length > 90:
                    big.append(f"{mod}.{node.name}: {length} lines")
    assert not big, "too large:\n" + "\n".join(big)
