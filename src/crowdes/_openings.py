"""Where a scene can be entered and left: its *openings* (the vocabulary of :mod:`crowdes.scene`).

An opening is a run of walkable pixels along the image border: the walkable
area meets the edge of the picture there, so people walk in and out of view
through it (the open end of a corridor, a path leaving the frame, a plaza's
gate cut by the border). The 7-class palette has no door class, so doors
inside a picture are not openings; a user marks them with ``Controls``'
``spawn_region`` / ``destination_region``.

Torch-free; computed from the walkable mask and the homography alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from crowdes._semantics import apply_homography
from crowdes._types import BoolArray, FloatArray
from crowdes.errors import ValidationError

__all__ = ["OPENING_RADIUS_M", "Openings", "find_openings"]

OPENING_RADIUS_M = 2.0
"""Distance (m) within which a point counts as *at* an opening (issue 16's 2 m)."""


@dataclass(frozen=True, eq=False)
class Openings:
    """The openings of a scene: segments of the image border where the walkable area meets it.

    Attributes:
        segments: (M, 2, 2) world metres, each opening from one end to the other
            (on the image's outer edge, i.e. half a pixel beyond the border pixels).
        widths: (M,) the openings' lengths in metres.
        sides: (M,) which border: ``"top"``, ``"bottom"``, ``"left"``, ``"right"``.
        inward: (M, 2) unit world vectors from the middle of each opening into the picture.
    """

    segments: FloatArray
    widths: FloatArray
    sides: tuple[str, ...]
    inward: FloatArray

    def __len__(self) -> int:
        return int(self.segments.shape[0])

    def __repr__(self) -> str:
        w = ", ".join(f"{s} {x:.1f} m" for s, x in zip(self.sides, self.widths.tolist(), strict=True))
        return f"Openings({len(self)}: {w})"

    @property
    def midpoints(self) -> FloatArray:
        """(M, 2) the middle of each opening (world metres)."""
        out: FloatArray = self.segments.mean(axis=1)
        return out

    def nearest(self, points: Any) -> tuple[FloatArray, np.ndarray[Any, np.dtype[np.int64]], FloatArray]:
        """Distance to, index of and closest point on the nearest opening of each point.

        Args:
            points: (N, 2) world metres.

        Returns:
            ``(distance (N,) m, index (N,), closest (N, 2) m)``; with no opening,
            the distance is ``inf``, the index -1 and the closest point NaN.
        """
        p = _points(points)
        n = p.shape[0]
        if len(self) == 0 or n == 0:
            return (np.full(n, np.inf), np.full(n, -1, np.int64), np.full((n, 2), np.nan))
        dist, q = self.distances(p)
        k = np.argmin(dist, axis=1)
        rows = np.arange(n)
        return dist[rows, k], k.astype(np.int64), q[rows, k]

    def distances(self, points: Any) -> tuple[FloatArray, FloatArray]:
        """Distances (N, M) in metres and closest points (N, M, 2) from each point to each opening."""
        p = _points(points)
        if len(self) == 0:
            return np.zeros((p.shape[0], 0)), np.zeros((p.shape[0], 0, 2))
        a = self.segments[None, :, 0]  # (1, M, 2)
        d = self.segments[None, :, 1] - a
        dd = np.maximum(np.sum(d * d, axis=-1), 1e-18)
        t = np.clip(np.sum((p[:, None] - a) * d, axis=-1) / dd, 0.0, 1.0)  # (N, M)
        q: FloatArray = a + t[..., None] * d
        dist: FloatArray = np.linalg.norm(p[:, None] - q, axis=-1)
        return dist, q

    def distance(self, points: Any) -> FloatArray:
        """(N,) metres from each (N, 2) world point to the nearest opening (``inf`` with none)."""
        return self.nearest(points)[0]

    def near(self, points: Any, radius: float = OPENING_RADIUS_M) -> BoolArray:
        """(N,) whether each point is within ``radius`` metres of an opening."""
        out: BoolArray = self.distance(points) <= float(radius)
        return out


def _points(points: Any) -> FloatArray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 1 and p.size == 2:
        p = p[None]
    if p.ndim != 2 or p.shape[1] != 2 or not np.all(np.isfinite(p)):
        raise ValidationError(f"points must be a finite (N, 2) array of world metres, got shape {p.shape}")
    return p


def _runs(line: BoolArray) -> list[tuple[int, int]]:
    """Inclusive ``(first, last)`` index pairs of the True runs of a 1-D mask."""
    x = np.concatenate([[False], np.asarray(line, bool), [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(x))
    return [(int(a), int(b) - 1) for a, b in zip(edges[0::2], edges[1::2], strict=True)]


def _edge(side: str, a: int, b: int, h: int, w: int) -> FloatArray:
    """(2, 2) pixel ``(col, row)`` ends of the outer edge of border pixels ``a..b`` of ``side``."""
    lo = -0.5  # pixel centres at integers: the image's edge is half a pixel out
    ends = {"top": ((a + lo, lo), (b - lo, lo)), "bottom": ((a + lo, h + lo), (b - lo, h + lo)),
            "left": ((lo, a + lo), (lo, b - lo)), "right": ((w + lo, a + lo), (w + lo, b - lo))}
    return np.asarray(ends[side], dtype=np.float64)


def find_openings(walkable: BoolArray, homography: FloatArray, *, min_width_m: float = 0.5) -> Openings:
    """The openings of a walkable mask: its runs of walkable border pixels, in world metres.

    Args:
        walkable: (H, W) bool mask, pixel ``(row, col)`` = point ``(col, row)``.
        homography: (3, 3) pixel ``(col, row, 1)`` -> world metres.
        min_width_m: Runs shorter than this (m) are dropped (a pixel of walkable
            ground touching the border is not a way in).

    Returns:
        :class:`Openings`, in the order top, bottom, left, right, each side along
        its axis. A corner pixel counts on both of its sides.
    """
    m = np.asarray(walkable, dtype=bool)
    if m.ndim != 2 or min(m.shape) < 1:
        raise ValidationError(f"walkable mask must be a non-empty (H, W) array, got shape {m.shape}")
    h, w = m.shape
    sides = {"top": m[0, :], "bottom": m[h - 1, :], "left": m[:, 0], "right": m[:, w - 1]}
    normal = {"top": (0.0, 1.0), "bottom": (0.0, -1.0), "left": (1.0, 0.0), "right": (-1.0, 0.0)}
    hom = np.asarray(homography, np.float64)
    segs: list[FloatArray] = []
    inward: list[FloatArray] = []
    names: list[str] = []
    for name, line in sides.items():
        for a, b in _runs(line):
            px = _edge(name, a, b, h, w)
            segs.append(apply_homography(hom, px))
            mid = px.mean(axis=0)
            step = apply_homography(hom, np.stack([mid, mid + np.asarray(normal[name])]))
            v = step[1] - step[0]
            inward.append(v / max(float(np.linalg.norm(v)), 1e-12))
            names.append(name)
    if not segs:
        return Openings(np.zeros((0, 2, 2)), np.zeros(0), (), np.zeros((0, 2)))
    s = np.stack(segs)
    wid = np.linalg.norm(s[:, 1] - s[:, 0], axis=1)
    keep = wid >= float(min_width_m)
    kept = tuple(n for n, k in zip(names, keep.tolist(), strict=True) if k)
    return Openings(s[keep], wid[keep], kept, np.stack(inward)[keep])
