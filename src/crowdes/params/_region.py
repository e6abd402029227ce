"""``Region``: an area of the scene (polygons in world metres and/or a pixel mask), and share laws."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
import numpy.typing as npt
from pydantic import ConfigDict, Field, field_serializer, field_validator, model_validator

from crowdes._model import Number, Record, finite
from crowdes.errors import DataFormatError

if TYPE_CHECKING:  # pragma: no cover
    import os
    from collections.abc import Sequence

    from crowdes.params._typing import MatrixLike, PolygonLike

__all__ = ["Point2", "Region", "coordinate", "normalised_shares", "region_of"]

Point2 = Annotated[tuple[Number, Number], Field(description="(x, y) in world metres")]


def coordinate(v: float) -> float:
    from crowdes.params import MAX_COORDINATE  # read when validating (users may raise it)

    finite(v)
    if abs(v) > MAX_COORDINATE:
        raise ValueError(f"coordinate {v!r} is beyond +-{MAX_COORDINATE:g} m (crowdes.params.MAX_COORDINATE)")
    return v


def _as_mask(v: Any) -> npt.NDArray[np.bool_]:
    """A (H, W) bool mask from an array, nested lists or a PNG path (non-zero = inside)."""
    if isinstance(v, (str, Path)):
        from crowdes._image import read_image

        try:
            arr = read_image(v, mode="L")
        except DataFormatError as exc:
            raise ValueError(f"cannot read region mask image {str(v)!r}: {exc.reason}") from None
        return np.ascontiguousarray(arr > 0)
    arr = np.asarray(v)
    if arr.ndim != 2 or arr.size == 0:
        raise ValueError(f"a region mask must be a non-empty 2-D (H, W) array, got shape {arr.shape}")
    if arr.dtype != np.bool_:
        if not (np.issubdtype(arr.dtype, np.number) and np.all(np.isfinite(arr))):
            raise ValueError(f"a region mask must be boolean or numeric, got dtype {arr.dtype}")
        arr = arr != 0
    out = np.ascontiguousarray(arr, dtype=np.bool_)
    out.setflags(write=False)
    return out


class Region(Record):
    """An area of the scene: polygons in world metres and/or a pixel mask.

    A point is inside the region when it is inside any polygon or on a
    ``True`` pixel of the mask. Build one from a bare polygon
    (``[(x, y), ...]``), a list of polygons, an (H, W) mask array (the scene's
    pixel grid) or a mask PNG path (non-zero pixels are inside); a
    :class:`Controls` field accepts any of these directly.

    Example:
        >>> r = Region.of([(0, 0), (4, 0), (4, 3)])
        >>> len(r.polygons), r.mask is None
        (1, True)
    """

    model_config = ConfigDict(frozen=True, extra="forbid", arbitrary_types_allowed=True)

    polygons: tuple[tuple[Point2, ...], ...] = Field(
        default=(), description="Polygons, each >= 3 (x, y) vertices in world metres (finite, |x|, |y| <= 1e8 m)."
    )
    mask: Any = Field(
        default=None, description="(H, W) bool mask on the scene's pixel grid (True = inside), or None."
    )

    if TYPE_CHECKING:  # the forms users pass (crowdes.params._typing); the validators normalise them
        def __init__(self, *, polygons: Sequence[PolygonLike] = ...,
                     mask: MatrixLike | str | os.PathLike[str] | None = ...) -> None: ...

    @field_validator("polygons")
    @classmethod
    def _check_polygons(
        cls, v: tuple[tuple[tuple[float, float], ...], ...]
    ) -> tuple[tuple[tuple[float, float], ...], ...]:
        for i, poly in enumerate(v):
            if len(poly) < 3:
                raise ValueError(f"polygon {i} has {len(poly)} vertices; a polygon needs at least 3")
            for x, y in poly:
                coordinate(float(x))
                coordinate(float(y))
        return v

    @field_validator("mask", mode="before")
    @classmethod
    def _check_mask(cls, v: Any) -> Any:
        return None if v is None else _as_mask(v)

    @field_serializer("mask")
    def _dump_mask(self, m: Any) -> Any:
        return None if m is None else np.asarray(m).astype(int).tolist()

    @model_validator(mode="after")
    def _not_empty(self) -> Region:
        if not self.polygons and self.mask is None:
            raise ValueError("a region needs at least one polygon or a mask")
        if self.mask is not None and not bool(np.any(self.mask)):
            raise ValueError("the region mask has no pixel inside")
        return self

    @classmethod
    def of(cls, value: Any) -> Region:
        """Coerce a polygon, a list of polygons, a mask (array or PNG path) or a Region."""
        if isinstance(value, Region):
            return value
        if isinstance(value, dict):
            return cls(**value)
        if isinstance(value, (str, Path, np.ndarray)):
            return cls(mask=value)
        seq = list(value)
        if not seq:
            raise ValueError("a region cannot be empty")
        try:
            arr = np.asarray(seq)
        except ValueError:  # ragged: several polygons of different sizes
            return cls(polygons=tuple(tuple(tuple(pt) for pt in p) for p in seq))
        if arr.dtype == np.bool_ or (arr.ndim == 2 and arr.shape[1] != 2):
            return cls(mask=arr)
        if arr.ndim == 2:  # [(x, y), ...]: one polygon
            return cls(polygons=(tuple(tuple(pt) for pt in arr.tolist()),))
        if arr.ndim == 3 and arr.shape[2] == 2:
            return cls(polygons=tuple(tuple(tuple(pt) for pt in p) for p in arr.tolist()))
        if arr.dtype == object:
            return cls(polygons=tuple(tuple(tuple(pt) for pt in p) for p in seq))
        raise ValueError(f"cannot read a region from an array of shape {arr.shape}")

    def contains(self, points: Any, *, world_to_pixel: Any = None) -> npt.NDArray[np.bool_]:
        """(N,) whether each (N, 2) world point is inside.

        Args:
            points: (N, 2) world metres.
            world_to_pixel: Callable mapping (N, 2) world -> pixel ``(col, row)``;
                needed when the region has a mask.
        """
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        inside = np.zeros(pts.shape[0], dtype=np.bool_)
        for poly in self.polygons:
            inside |= _in_polygon(pts, np.asarray(poly, dtype=np.float64))
        if self.mask is not None:
            if world_to_pixel is None:
                raise ValueError("a mask region needs world_to_pixel to test world points")
            m: npt.NDArray[np.bool_] = self.mask
            px = np.asarray(world_to_pixel(pts), dtype=np.float64)
            col, row = np.floor(px[:, 0]), np.floor(px[:, 1])
            ok = (col >= 0) & (row >= 0) & (col < m.shape[1]) & (row < m.shape[0])
            hit = np.zeros(pts.shape[0], dtype=np.bool_)
            hit[ok] = m[row[ok].astype(np.int64), col[ok].astype(np.int64)]
            inside |= hit
        return inside


def _in_polygon(pts: npt.NDArray[np.float64], poly: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
    """Even-odd rule point-in-polygon for (N, 2) points and a (V, 2) ring."""
    x, y = pts[:, 0:1], pts[:, 1:2]
    x0, y0 = poly[:, 0][None], poly[:, 1][None]
    x1, y1 = np.roll(poly[:, 0], -1)[None], np.roll(poly[:, 1], -1)[None]
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    out: npt.NDArray[np.bool_] = (np.sum(crosses & (x < xint), axis=1) % 2) == 1
    return out


def region_of(v: Any) -> Any:
    if v is None:
        return None
    try:
        return Region.of(v)
    except (TypeError, IndexError) as exc:
        raise ValueError(f"not a region (polygon, list of polygons, mask or mask PNG): {exc}") from None


def normalised_shares(v: tuple[float, ...], name: str) -> tuple[float, ...]:
    """``v`` divided by its sum (a validator's check: finite, >= 0, positive sum).

    >>> normalised_shares((1, 3), "shares")
    (0.25, 0.75)
    """
    if not all(math.isfinite(x) and x >= 0 for x in v) or sum(v) <= 0:
        raise ValueError(f"{name} must be finite shares >= 0 with a positive sum, got {v}")
    return tuple(float(x) / sum(v) for x in v)


