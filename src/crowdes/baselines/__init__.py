"""Classic reference crowd generators (no learning): SE-ORCA.

SE-ORCA = a *surface emitter* (origins and goals uniform over the walkable
area, start times uniform in each window, paces and population sizes from
training statistics) + ORCA collision avoidance (the RVO2 library through the
optional ``pyrvo`` package: ``pip install 'crowdes[orca]'``) steering towards
navmesh control points. Torch is not needed here.
"""

from crowdes.baselines.orca import (
    OptionalDependencyError,
    OrcaParams,
    OrcaSimulator,
    SEOrca,
    SurfaceEmitter,
    orca_available,
)

__all__ = [
    "OptionalDependencyError",
    "OrcaParams",
    "OrcaSimulator",
    "SEOrca",
    "SurfaceEmitter",
    "orca_available",
]
