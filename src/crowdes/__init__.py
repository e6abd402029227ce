"""crowdes: continuous, realistic, controllable crowds from one scene map.

The light-weight parts (data model, metrics, navmesh, datasets) import without
torch; the learned emitter and simulator need it.
"""

from crowdes._version import __version__
from crowdes.errors import CrowdESError
from crowdes.params import AgentParams, AgentType
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene, SemanticClass

__all__ = [
    "AgentParams",
    "AgentType",
    "CrowdESError",
    "CrowdScenario",
    "Scene",
    "SemanticClass",
    "__version__",
]
