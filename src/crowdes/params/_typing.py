"""The forms users pass to the public constructors, as static types.

``AgentParams``, ``Controls`` and ``Region`` store normalised tuples (what
their attributes are typed as), but their constructors accept what the
documentation shows: lists or tuples, dicts by type name, nested-list or
numpy homographies, numpy arrays and scalars. These aliases are the
parameter types of the constructors' ``__init__`` signatures (declared for
type checkers only, so plain ``mypy --strict`` accepts user code without the
pydantic plugin); the validators do the normalising and the checking at run
time, so a form that type-checks can still be refused for its value.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, TypeAlias

if TYPE_CHECKING:  # pragma: no cover
    import os
    from collections.abc import Mapping, Sequence
    from typing import Any

    import numpy as np
    import numpy.typing as npt

    from crowdes.params import AgentParams, AgentType
    from crowdes.params._region import Region

__all__ = [
    "AgentLike",
    "AgentTypeLike",
    "FloatLike",
    "IntLike",
    "MatrixLike",
    "PerTypeLike",
    "PointLike",
    "PolygonLike",
    "RegionLike",
    "SharesLike",
]

FloatLike: TypeAlias = "float | np.floating[Any] | np.integer[Any]"
"""A number: a Python int or float, or a numpy scalar (bool and strings are refused at run time)."""
IntLike: TypeAlias = "int | np.integer[Any]"
"""An integer: a Python int or a numpy integer."""
AgentTypeLike: TypeAlias = "AgentType | int | str"
"""An agent type: an ``AgentType``, its number (0, 1, 2) or its name ('pedestrian', ...)."""
PointLike: TypeAlias = "Sequence[FloatLike] | npt.NDArray[Any]"
"""An (x, y) point: a tuple, a list or a numpy array of 2 numbers."""
PolygonLike: TypeAlias = "Sequence[PointLike] | npt.NDArray[Any]"
"""A polygon: a sequence of (x, y) points or an (N, 2) array."""
MatrixLike: TypeAlias = "Sequence[Sequence[FloatLike]] | npt.NDArray[Any]"
"""Rows of numbers (a 3x3 homography, (time, agents) knots): nested lists/tuples or a 2-D array."""
SharesLike: TypeAlias = "Sequence[FloatLike] | npt.NDArray[Any]"
"""Shares or values in order: a list, a tuple or a 1-D array."""
# Mapping is invariant in its key: one member per key type a user's dict may have
PerTypeLike: TypeAlias = (
    "Mapping[AgentTypeLike, FloatLike] | Mapping[str, FloatLike] | Mapping[int, FloatLike]"
    " | Mapping[AgentType, FloatLike] | Mapping[str | int, FloatLike]"
)
"""A value per agent type: a dict keyed by type name, number or ``AgentType``."""
# one Sequence member with a union element (a point, a polygon or a mask row), not npt.ArrayLike or
# several Sequence members: with those, mypy infers a mixed int/float literal as list[object]
RegionLike: TypeAlias = (
    "Region | Sequence[Sequence[FloatLike] | Sequence[PointLike] | npt.NDArray[Any]] | npt.NDArray[Any]"
    " | str | os.PathLike[str]"
)
"""A region: a ``Region``, a polygon ``[(x, y), ...]``, a list of polygons, an (H, W) mask array or a
mask PNG path."""
AgentLike: TypeAlias = "AgentParams | Mapping[str, Any]"
"""An explicit agent: an ``AgentParams`` or a dict of its fields."""
