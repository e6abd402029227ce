"""crowdes: continuous, realistic, controllable crowds from one scene map.

The light-weight parts (data model, controls, metrics, navmesh, datasets,
built-in scenes) import without torch; the learned emitter and simulator need
it. ``crowdes.CrowdES`` (the generation facade) is imported lazily on first
access, so ``import crowdes`` never imports torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from crowdes._version import __version__
from crowdes.errors import CrowdESError
from crowdes.params import AgentParams, AgentType, Controls, Region
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene, SemanticClass

if TYPE_CHECKING:  # pragma: no cover
    from crowdes.pipeline import CrowdES

__all__ = [
    "AgentParams",
    "AgentType",
    "Controls",
    "CrowdES",
    "CrowdESError",
    "CrowdScenario",
    "Region",
    "Scene",
    "SemanticClass",
    "__version__",
]

_LAZY = {"CrowdES": "crowdes.pipeline"}
_SUBMODULES = frozenset({"scenes", "metrics", "navmesh", "datasets", "render", "pipeline"})


def __getattr__(name: str) -> Any:
    # PEP 562: the torch-backed facade is imported on first use only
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
