"""crowdes: continuous, realistic, controllable crowds from one scene map.

The public object model: ``from crowdes import CrowdES, Emitter, Simulator,
NavMesh, CrowdScenario, AgentParams, Controls, Scene``. The light-weight parts
(data model, controls, metrics, navmesh, datasets, built-in scenes) import
without torch; the learned emitter and simulator need it (the ``model`` extra:
``pip install "crowdes[model]"``). Every public name is imported lazily on
first access, so ``import crowdes`` imports neither torch nor numpy; without
torch, ``crowdes.CrowdES``, ``crowdes.Emitter`` and ``crowdes.Simulator`` raise
an ``ImportError`` naming the extra.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from crowdes._version import __version__

if TYPE_CHECKING:  # pragma: no cover
    from crowdes.emitter import Emitter
    from crowdes.errors import CrowdESError
    from crowdes.navmesh import NavMesh
    from crowdes.params import AgentParams, AgentType, Controls, Region
    from crowdes.pipeline import CrowdES
    from crowdes.scenario import CrowdScenario
    from crowdes.scene import Scene, SemanticClass
    from crowdes.simulator import Simulator

__all__ = [
    "AgentParams",
    "AgentType",
    "Controls",
    "CrowdES",
    "CrowdESError",
    "CrowdScenario",
    "Emitter",
    "NavMesh",
    "Region",
    "Scene",
    "SemanticClass",
    "Simulator",
    "__version__",
]

# name -> module imported on first access: nothing is imported by ``import crowdes`` itself (so
# ``crowdes --version`` starts fast), and the facade, emitter and simulator need torch
_LAZY = {
    "AgentParams": "crowdes.params",
    "AgentType": "crowdes.params",
    "Controls": "crowdes.params",
    "Region": "crowdes.params",
    "CrowdESError": "crowdes.errors",
    "CrowdScenario": "crowdes.scenario",
    "Scene": "crowdes.scene",
    "SemanticClass": "crowdes.scene",
    "CrowdES": "crowdes.pipeline",
    "Emitter": "crowdes.emitter",
    "Simulator": "crowdes.simulator",
    "NavMesh": "crowdes.navmesh",
}
# the names that run the learned networks: torch, from the ``model`` extra
_NEEDS_TORCH = frozenset({"CrowdES", "Emitter", "Simulator"})
_MODEL_EXTRA_HINT = 'pip install torch==2.13.0 && pip install "crowdes[model]"'
_SUBMODULES = frozenset({"scenes", "metrics", "navmesh", "datasets", "render", "pipeline", "io"})


def _torch_missing() -> bool:
    import importlib.util

    try:
        return importlib.util.find_spec("torch") is None
    except (ImportError, ValueError):  # a broken or blocked torch
        return True


def __getattr__(name: str) -> Any:
    # PEP 562: every public name is imported on first use only
    import importlib

    if name in _LAZY:
        if name in _NEEDS_TORCH and _torch_missing():
            raise ImportError(
                f"crowdes.{name} needs torch, from the model extra: {_MODEL_EXTRA_HINT} "
                "(crowdes.metrics, .navmesh, .datasets, .scenes and .io work without it)",
                name=name,
            )
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    if name in _SUBMODULES:  # ``crowdes.scenes`` etc. without an explicit import
        return importlib.import_module(f"crowdes.{name}")
    raise AttributeError(f"module 'crowdes' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
