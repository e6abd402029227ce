"""Validation and conversion of :class:`NavMesh` inputs (private).

Scalars, point arrays, the pixel -> world transform of a mask, and polygon
inputs (shapely geometry or vertex rings). Every bad input raises
:class:`crowdes.errors.NavMeshError` naming the argument.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from crowdes._types import FloatArray
from crowdes.errors import NavMeshError
from crowdes.navmesh import _build

__all__: list[str] = []


def finite_float(v: Any, name: str) -> float:
    """``v`` as a finite float.

    Raises:
        NavMeshError: not a number, or NaN / inf.
    """
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise NavMeshError(f"{name} must be a number, got {v!r}") from None
    if not math.isfinite(f):
        raise NavMeshError(f"{name} must be finite, got {v!r}")
    return f


def clearances(agent_radius: Any, simplify_tolerance: Any, message: str | None = None) -> tuple[float, float]:
    """``(agent_radius, simplify_tolerance)`` as finite floats >= 0.

    Args:
        agent_radius: Erosion radius (world units).
        simplify_tolerance: Simplification tolerance.
        message: The error message for a negative value (default: one naming both values).

    Raises:
        NavMeshError: not a finite number, or negative.
    """
    r = finite_float(agent_radius, "agent_radius")
    tol = finite_float(simplify_tolerance, "simplify_tolerance")
    if r < 0 or tol < 0:
        raise NavMeshError(
            message
            or f"agent_radius and simplify_tolerance must be >= 0, got {agent_radius!r}, {simplify_tolerance!r}"
        )
    return r, tol


def points(points: Any, name: str) -> FloatArray:
    """``points`` as a C-contiguous (N, 2) float64 array; one (2,) point becomes (1, 2).

    Raises:
        NavMeshError: not numbers, wrong shape, or a NaN / inf coordinate (its row named).
    """
    try:
        P = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise NavMeshError(f"{name} must be an (N, 2) array of numbers") from None
    if P.ndim == 1 and P.shape[0] == 2:
        P = P[None, :]
    if P.ndim != 2 or P.shape[1] != 2:
        raise NavMeshError(f"{name} must have shape (N, 2) or (2,), got {P.shape}")
    if not np.isfinite(P).all():  # the method: np.all's dispatch costs more than the check here
        i = int(np.flatnonzero(~np.isfinite(P).all(axis=1))[0])
        raise NavMeshError(f"{name}[{i}] = {P[i].tolist()} is not finite (NaN or inf)")
    return np.ascontiguousarray(P)


def distances(distance: Any, n: int) -> FloatArray:
    """A scalar or (n,) arc length as an (n,) float64 array.

    Raises:
        NavMeshError: wrong shape, NaN / inf, or negative.
    """
    d = np.asarray(distance, dtype=np.float64)
    if d.ndim == 0:
        d = np.full(n, float(d))
    if d.shape != (n,):
        raise NavMeshError(f"distance must be a scalar or shape ({n},), got {d.shape}")
    if not np.all(np.isfinite(d)) or np.any(d < 0):
        raise NavMeshError("distance must be finite and >= 0")
    return d


def pixel_to_world(meters_per_pixel: float | None, homography: FloatArray | None) -> np.ndarray:
    """(3, 3) pixel ``(col, row, 1)`` -> world map of a mask.

    ``diag(s, s, 1)`` for ``meters_per_pixel = s``, the checked
    ``homography``, or the identity when neither is given.

    Raises:
        NavMeshError: both given, a non-positive or non-finite scale, or a bad homography.
    """
    if meters_per_pixel is not None and homography is not None:
        raise NavMeshError("give meters_per_pixel or homography, not both")
    if meters_per_pixel is not None:
        mpp = finite_float(meters_per_pixel, "meters_per_pixel")
        if mpp <= 0:
            raise NavMeshError(f"meters_per_pixel must be positive, got {meters_per_pixel!r}")
        return np.diag([mpp, mpp, 1.0])
    if homography is not None:
        return _build.check_homography(homography)
    return np.eye(3)


def check_horizon(shape: tuple[int, int], h: np.ndarray) -> None:
    """Check that ``h`` sends no part of an (H, W) image (pixel borders included) through the horizon.

    Raises:
        NavMeshError: the image's corners map to both sides of the horizon line.
    """
    H_, W_ = shape
    corners = np.array([[-1, -1, 1], [W_, -1, 1], [W_, H_, 1], [-1, H_, 1]], float)
    w = corners @ h[2]
    if not (np.all(w > 0) or np.all(w < 0)):
        raise NavMeshError("homography maps part of the image to infinity (horizon inside the image)")


def as_geometry(polys: Any) -> BaseGeometry:
    """The (Multi)Polygon of :meth:`NavMesh.from_polygons`' ``polys`` argument.

    Args:
        polys: A shapely ``Polygon`` / ``MultiPolygon``, a (K, 2) ring, or an
            iterable of polygons, (K, 2) exterior rings, or ``(exterior, hole, ...)`` ring sequences.

    Raises:
        NavMeshError: another geometry type, malformed rings, NaN / inf, or nothing given.
    """
    if isinstance(polys, BaseGeometry):
        geoms: list[BaseGeometry] = [polys]
    elif isinstance(polys, np.ndarray) and polys.ndim == 2:
        geoms = [_ring_polygon([polys])]
    elif isinstance(polys, Iterable):
        geoms = [_item_geometry(item, i) for i, item in enumerate(polys)]
    else:
        raise NavMeshError(f"polys must be shapely polygons or vertex rings, got {type(polys).__name__}")
    out: list[Polygon] = []
    for g in geoms:
        if not isinstance(g, (Polygon, MultiPolygon)):
            raise NavMeshError(f"expected a Polygon or MultiPolygon, got {g.geom_type}")
        if g.is_empty:
            continue
        c = shapely.get_coordinates(g)
        if not np.all(np.isfinite(c)):
            raise NavMeshError("polygon coordinates contain NaN or inf")
        out.extend(_build.polygons_of(g))
    if not out:
        raise NavMeshError("no polygons given")
    return MultiPolygon(out) if len(out) > 1 else out[0]


def _item_geometry(item: Any, index: int) -> BaseGeometry:
    """Item ``index`` of a ``polys`` iterable: a geometry, a (K, 2) ring, or a ring sequence."""
    if isinstance(item, BaseGeometry):
        return item
    try:
        arr = np.asarray(item, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None
    if arr is not None and arr.ndim == 2:
        return _ring_polygon([arr], index)
    return _ring_polygon(list(item), index)


def _ring_polygon(rings: list[Any], index: int | None = None) -> Polygon:
    """A polygon from ``[exterior, hole, ...]`` (K, 2) rings (``index`` names it in errors)."""
    where = "" if index is None else f"polys[{index}]: "
    arrs = []
    for r in rings:
        try:
            a = np.asarray(r, dtype=np.float64)
        except (TypeError, ValueError):
            raise NavMeshError(f"{where}a ring must be a (K, 2) array of numbers") from None
        if a.ndim != 2 or a.shape[1] != 2 or len(a) < 3:
            raise NavMeshError(f"{where}a ring must have shape (K>=3, 2), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise NavMeshError(f"{where}ring coordinates contain NaN or inf")
        arrs.append(a)
    if not arrs:
        raise NavMeshError(f"{where}empty polygon")
    return Polygon(arrs[0], arrs[1:])
