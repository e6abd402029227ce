"""Semantic classes, their palette, and homography helpers (the vocabulary of :mod:`crowdes.scene`)."""

from __future__ import annotations

import json
from enum import IntEnum
from pathlib import Path
from typing import Any

import numpy as np

from crowdes._image import decode_colours
from crowdes._limits import (
    FPS_RANGE,
    METERS_PER_PIXEL_RANGE,
    as_int,
    as_number,
    check_count,
    check_range,
)
from crowdes._types import BoolArray, FloatArray
from crowdes.errors import DataFormatError, SceneError, ValidationError

__all__ = [
    "DEFAULT_WALKABLE_CLASSES",
    "SEMANTIC_PALETTE",
    "SemanticClass",
    "apply_homography",
    "check_homography",
    "check_meters_per_pixel",
    "decode_palette",
    "homography_from",
    "parse_scene_fields",
    "read_scene_fields",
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
    """``h`` as a finite, invertible (3, 3) float array (``what`` names the owner in errors)."""
    try:
        arr = np.asarray(h, dtype=np.float64)
    except (TypeError, ValueError):
        raise SceneError(f"{what}: homography must be a 3x3 array of numbers, got {h!r:.80}") from None
    if arr.shape != (3, 3):
        raise SceneError(f"{what}: homography must be 3x3, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise SceneError(f"{what}: homography contains NaN or inf: {arr.tolist()}")
    if abs(np.linalg.det(arr)) < 1e-300 or np.linalg.cond(arr) > 1e15:
        raise SceneError(f"{what}: homography is singular: {arr.tolist()}")
    return arr


def check_meters_per_pixel(value: Any, name: str = "meters_per_pixel") -> float:
    """``value`` as a scale in :data:`~crowdes._limits.METERS_PER_PIXEL_RANGE` (0.001..100 m/px).

    Raises:
        SceneError: not a number (bools and strings are not) or out of the range.
    """
    try:
        return check_range(value, name, *METERS_PER_PIXEL_RANGE, unit="m/px")
    except ValidationError as exc:
        raise SceneError(str(exc)) from None


def homography_from(homography: Any, meters_per_pixel: float | None) -> FloatArray:
    if homography is not None and meters_per_pixel is not None:
        raise SceneError("give either homography or meters_per_pixel, not both")
    if meters_per_pixel is not None:
        mpp = check_meters_per_pixel(meters_per_pixel)
        return np.diag([mpp, mpp, 1.0])
    if homography is None:
        return np.eye(3)
    return check_homography(homography, "Scene")


def read_scene_fields(path: Path) -> dict[str, Any]:
    """The checked ``Scene`` fields of the ``scene.json`` at ``path`` (see :func:`parse_scene_fields`).

    Raises:
        DataFormatError: an unreadable file or invalid JSON (naming the file and line), or a bad key.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DataFormatError(f"cannot read scene file: {exc.strerror}", path=path) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataFormatError(f"invalid JSON: {exc.msg}", path=path, line=exc.lineno) from None
    return parse_scene_fields(data, path)


def parse_scene_fields(data: Any, path: Any) -> dict[str, Any]:
    """The ``Scene`` keyword arguments of a parsed ``scene.json`` object, strictly typed.

    Keys: ``height``, ``width`` (whole numbers >= 1, at most the ``max_scene_side``
    limit), ``fps`` (a number in :data:`~crowdes._limits.FPS_RANGE`; not a bool, not a
    string), ``homography_pixel_xy_to_world`` (3 rows of 3 finite numbers), and the
    optional ``length`` (a whole number >= 1 of frames; ``null`` or absent = unknown;
    0 is refused) and ``name`` (a string). Other keys are ignored.

    Raises:
        DataFormatError: naming the file, the key and the value, and why.
    """

    if not isinstance(data, dict):
        raise DataFormatError(f"expected a JSON object, got {type(data).__name__}", path=path)
    for key in ("height", "width", "fps", "homography_pixel_xy_to_world"):
        if key not in data:
            raise DataFormatError("missing required key", path=path, field=key)

    def field(key: str, parse: Any) -> Any:
        try:
            return parse(data[key])
        except ValidationError as exc:  # as_int / check_range / a limit: keep the message, name the key
            raise DataFormatError(str(exc), path=path, field=key, value=json_repr(data[key])) from None

    def side(key: str) -> Any:
        def parse(v: Any) -> int:
            n = as_int(v, key)
            if n < 1:
                raise ValidationError(f"{key} must be a whole number of pixels >= 1")
            check_count(n, "max_scene_side", f"scene {key}")
            return n
        return parse

    def length(v: Any) -> int:
        n = as_int(v, "length")
        if n < 1:
            raise ValidationError("length must be a whole number of frames >= 1 (null or no key = unknown)")
        return n

    out: dict[str, Any] = {
        "height": field("height", side("height")),
        "width": field("width", side("width")),
        "fps": field("fps", lambda v: check_range(v, "fps", *FPS_RANGE, unit="frames per second")),
        "length": None if data.get("length") is None else field("length", length),
    }
    out["homography"] = _parse_homography(data["homography_pixel_xy_to_world"], path)
    name = data.get("name")
    if name is not None and not isinstance(name, str):
        raise DataFormatError("name must be a string", path=path, field="name", value=json_repr(name))
    out["name"] = name
    return out


def _parse_homography(h: Any, path: Any) -> FloatArray:

    key = "homography_pixel_xy_to_world"
    if not isinstance(h, list) or len(h) != 3 or not all(isinstance(r, list) and len(r) == 3 for r in h):
        shape = [len(r) if isinstance(r, list) else type(r).__name__ for r in h] if isinstance(h, list) else None
        raise DataFormatError(f"expected 3 rows of 3 numbers, got rows {shape}" if shape is not None
                              else f"expected 3 rows of 3 numbers, got {type(h).__name__}",
                              path=path, field=key)
    try:
        arr = np.array([[as_number(v, f"{key}[{i}][{j}]") for j, v in enumerate(r)] for i, r in enumerate(h)])
    except ValidationError as exc:
        raise DataFormatError(str(exc), path=path, field=key) from None
    return arr


def json_repr(value: Any, n: int = 40) -> str:
    """Short JSON text of a value (for messages)."""
    import json

    try:
        text = json.dumps(value)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= n else text[: n - 3] + "..."


def decode_palette(
    rgb: np.ndarray[Any, np.dtype[np.uint8]],
) -> tuple[np.ndarray[Any, np.dtype[np.uint8]], BoolArray]:
    """The palette decoder: (H, W, 3) colours -> (H, W) class ids and (H, W) "is a palette colour"."""
    return decode_colours(rgb, {int(k): v for k, v in SEMANTIC_PALETTE.items()})
