"""Semantic classes, their palette, and homography helpers (the vocabulary of :mod:`crowdes.scene`)."""

from __future__ import annotations

from enum import IntEnum
from typing import Any

import numpy as np

from crowdes._types import FloatArray
from crowdes.errors import SceneError

__all__ = [
    "DEFAULT_WALKABLE_CLASSES",
    "SEMANTIC_PALETTE",
    "SemanticClass",
    "apply_homography",
    "check_homography",
    "homography_from",
]


class SemanticClass(IntEnum):
    """The 7 semantic classes of a scene map (the integer is the map's pixel value).

    >>> SemanticClass(5).name
    'SIDEWALK'
    """

    BUILDING = 0
    STRUCTURE = 1
    BUSH = 2
    GRASS = 3
    TREE = 4
    SIDEWALK = 5
    ROAD = 6


DEFAULT_WALKABLE_CLASSES: tuple[SemanticClass, ...] = (
    SemanticClass.GRASS,
    SemanticClass.TREE,
    SemanticClass.SIDEWALK,
    SemanticClass.ROAD,
)
"""Classes walkable by default (DESIGN.md): grass, tree, sidewalk, road."""

SEMANTIC_PALETTE: dict[SemanticClass, tuple[int, int, int]] = {
    SemanticClass.BUILDING: (255, 255, 0),
    SemanticClass.STRUCTURE: (0, 0, 255),
    SemanticClass.BUSH: (255, 0, 255),
    SemanticClass.GRASS: (0, 255, 255),
    SemanticClass.TREE: (0, 255, 0),
    SemanticClass.SIDEWALK: (128, 128, 128),
    SemanticClass.ROAD: (192, 192, 192),
}
"""RGB colour of each class in a colour-coded semantic PNG (:meth:`Scene.from_image`)."""

N_CLASSES = len(SemanticClass)
# source image modes Scene.from_image accepts (others, e.g. 16-bit or float, are not colour maps)
COLOUR_MODES = ("RGB", "P", "PA", "RGBA", "LA", "L", "1", "CMYK", "YCbCr")


def apply_homography(h: FloatArray, points: FloatArray) -> FloatArray:
    """Apply a 3x3 homography to (N, 2) points (projective division included).

    >>> apply_homography(np.diag([2.0, 3.0, 1.0]), np.array([[1.0, 1.0]]))
    array([[2., 3.]])
    """
    pts = np.asarray(points, dtype=np.float64)
    w = h[2, 0] * pts[..., 0] + h[2, 1] * pts[..., 1] + h[2, 2]
    x = (h[0, 0] * pts[..., 0] + h[0, 1] * pts[..., 1] + h[0, 2]) / w
    y = (h[1, 0] * pts[..., 0] + h[1, 1] * pts[..., 1] + h[1, 2]) / w
    return np.stack([x, y], axis=-1)


def check_homography(h: Any, what: str) -> FloatArray:
    arr = np.asarray(h, dtype=np.float64)
    if arr.shape != (3, 3):
        raise SceneError(f"{what}: homography must be 3x3, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise SceneError(f"{what}: homography contains NaN or inf: {arr.tolist()}")
    if abs(np.linalg.det(arr)) < 1e-300 or np.linalg.cond(arr) > 1e15:
        raise SceneError(f"{what}: homography is singular: {arr.tolist()}")
    return arr


def homography_from(homography: Any, meters_per_pixel: float | None) -> FloatArray:
    if homography is not None and meters_per_pixel is not None:
        raise SceneError("give either homography or meters_per_pixel, not both")
    if meters_per_pixel is not None:
        mpp = float(meters_per_pixel)
        if not (np.isfinite(mpp) and mpp > 0):
            raise SceneError(f"meters_per_pixel must be positive, got {meters_per_pixel!r}")
        return np.diag([mpp, mpp, 1.0])
    if homography is None:
        return np.eye(3)
    return check_homography(homography, "Scene")
