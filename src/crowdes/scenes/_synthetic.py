"""Synthetic walkable masks with known openings: corridors, junctions, a cross, a gated plaza.

They are black/white maps, as a user brings them (``Scene.from_walkable``,
semantics unknown), whose only ways in and out are where the walkable area
meets the image border (:meth:`crowdes.scene.Scene.openings`). The tests and
``benchmarks/bench_openings.py`` check on them where generated agents start
and end.
"""

from __future__ import annotations

import numpy as np

from crowdes._limits import check_range
from crowdes._types import BoolArray
from crowdes.errors import ValidationError
from crowdes.scene import Scene

__all__ = ["SYNTHETIC_MAPS", "synthetic_map"]

SYNTHETIC_MAPS: tuple[str, ...] = ("corridor", "l_junction", "t_junction", "cross", "plaza")
"""Names accepted by :func:`synthetic_map`."""

# (image width, height) in metres and the width of the walkways
_SIZES: dict[str, tuple[float, float, float]] = {
    "corridor": (8.0, 4.0, 1.8),
    "l_junction": (12.0, 12.0, 2.0),
    "t_junction": (14.0, 10.0, 2.0),
    "cross": (14.0, 14.0, 2.0),
    "plaza": (20.0, 16.0, 2.5),
}


def _band(lo_m: float, hi_m: float, n: int, mpp: float) -> slice:
    """Pixel slice of the cells whose centres lie in ``[lo_m, hi_m)``."""
    c = (np.arange(n) + 0.5) * mpp
    idx = np.flatnonzero((c >= lo_m) & (c < hi_m))
    return slice(int(idx[0]), int(idx[-1]) + 1)


def _mask(kind: str, mpp: float, width: float | None) -> BoolArray:
    w_m, h_m, lane = _SIZES[kind]
    lane = lane if width is None else width
    w, h = round(w_m / mpp), round(h_m / mpp)
    m = np.zeros((h, w), dtype=bool)
    cx, cy = w_m / 2, h_m / 2
    rows = _band(cy - lane / 2, cy + lane / 2, h, mpp)  # the horizontal walkway
    cols = _band(cx - lane / 2, cx + lane / 2, w, mpp)  # the vertical walkway
    if kind in ("corridor", "t_junction", "cross"):
        m[rows, :] = True
    if kind == "cross":
        m[:, cols] = True
    if kind == "t_junction":
        m[rows.start:, cols] = True  # the stem, down to the bottom border
    if kind == "l_junction":
        m[rows, : cols.stop] = True  # from the left border to the corner
        m[rows.start:, cols] = True  # from the corner down to the bottom border
    if kind == "plaza":
        m[_band(4.0, h_m - 2.0, h, mpp), _band(4.0, w_m - 4.0, w, mpp)] = True  # 12 m x 10 m plaza
        m[_band(cy - lane / 2 + 1, cy + lane / 2 + 1, h, mpp), :w // 2] = True  # west gate
        m[_band(cy - lane / 2 + 1, cy + lane / 2 + 1, h, mpp), w // 2:] = True  # east gate
        m[: h // 2, cols] = True  # north gate
    return m


def synthetic_map(kind: str, *, meters_per_pixel: float = 0.1, width_m: float | None = None) -> Scene:
    """A black/white walkable map whose openings are known (see :data:`SYNTHETIC_MAPS`).

    Args:
        kind: ``"corridor"`` (8 m long, 1.8 m wide, open at both ends; image
            8 m x 4 m), ``"l_junction"`` (2 m walkways from the left and the bottom
            border meeting at a corner; 12 m x 12 m), ``"t_junction"`` (a
            left-right walkway with a stem to the bottom; 14 m x 10 m),
            ``"cross"`` (four arms; 14 m x 14 m) or ``"plaza"`` (a 12 m x 10 m
            square with three 2.5 m gates to the left, top and right borders;
            20 m x 16 m).
        meters_per_pixel: Raster scale (m/px), 0.02 to 0.5.
        width_m: Walkway width in metres (default: the kind's, above), 0.6 to 4.

    Returns:
        A :class:`~crowdes.scene.Scene` from the mask (``semantics_known`` False),
        named ``kind``, world = pixel x ``meters_per_pixel`` (y down).

    >>> s = synthetic_map("corridor")
    >>> [round(float(w), 1) for w in s.openings().widths]
    [1.8, 1.8]
    """
    if kind not in _SIZES:
        raise ValidationError(f"unknown synthetic map {kind!r}; known: {', '.join(SYNTHETIC_MAPS)}")
    mpp = check_range(meters_per_pixel, "meters_per_pixel", 0.02, 0.5, unit="m/px")
    width = None
    if width_m is not None:
        width = check_range(width_m, "width_m", 0.6, 4.0, unit="m")
    return Scene.from_walkable(_mask(kind, mpp, width), meters_per_pixel=mpp, name=kind)
