"""crowdes: continuous, realistic, controllable crowds from one scene map.

The public object model: ``from crowdes import CrowdES, Emitter, Simulator,
NavMesh, CrowdScenario, AgentParams, Controls, Scene``. The light-weight parts
(data model, controls, metrics, navmesh, datasets, built-in scenes) import
without torch; the learned emitter and simulator need it. ``CrowdES`` (the
generation facade), ``Emitter``, ``Simulator`` and ``NavMesh`` are imported
lazily on first access, so ``import crowdes`` never imports torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from crowdes._version import __version__
from crowdes.errors import CrowdESError
from crowdes.params import AgentParams, AgentType, Controls, Region
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene, SemanticClass

if TYPE_CHECKING:  # pragma: no cover
    from crowdes.emitter import Emitter
    from crowdes.navmesh import NavMesh
    from crowdes.pipeline import CrowdES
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

# name -> module imported on first access (the facade, emitter and simulator need torch)
_LAZY = {
    "CrowdES": "crowdes.pipeline",
    "Emitter": "crowdes.emitter",
    "Simulator": "crowdes.simulator",
    "NavMesh": "crowdes.navmesh",
}
_SUBMODULES = frozenset({"scenes", "metrics", "navmesh", "datasets", "render", "pipeline"})


def __getattr__(name: str) -> Any:
    # PEP 562: the torch-backed classes (and the navmesh) are imported on first use only
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    if name in _SUBMODULES:  # ``crowdes.scenes`` etc. without an explicit import
        import importlib

        return importlib.import_module(f"crowdes.{name}")
    raise AttributeError(f"module 'crowdes' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
