"""The registry of built-in scenes: names, descriptions, drawing and regions."""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

from crowdes.errors import ValidationError
from crowdes.scene import Scene
from crowdes.scenes._campus import CAMPUS_SIZE_M, campus_plaza, campus_regions

__all__ = ["DEFAULT_SCENE", "SceneInfo", "available", "info", "load", "regions"]

DEFAULT_SCENE = "campus"
"""Scene used when none is given (``crowdes generate`` without ``--scene``)."""


@dataclass(frozen=True)
class SceneInfo:
    """Description of a built-in scene.

    Attributes:
        name: Registry name.
        description: One line.
        size_m: (width, height) in metres.
        meters_per_pixel: Default raster scale.
    """

    name: str
    description: str
    size_m: tuple[float, float]
    meters_per_pixel: float


_REGISTRY: dict[str, tuple[SceneInfo, Callable[..., Scene], Callable[[], dict[str, tuple[tuple[tuple[float, float], ...], ...]]]]] = {
    "campus": (
        SceneInfo(
            "campus",
            "university plaza: 4 buildings with entrances, fountain plaza, lawn paths, trees, bushes, road",
            CAMPUS_SIZE_M, 0.16,
        ),
        campus_plaza,
        campus_regions,
    ),
}


def available() -> tuple[str, ...]:
    """Names of the built-in scenes."""
    return tuple(_REGISTRY)


def _entry(name: str) -> tuple[SceneInfo, Callable[..., Scene], Callable[[], dict[str, tuple[tuple[tuple[float, float], ...], ...]]]]:
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValidationError(f"unknown built-in scene {name!r}; available: {', '.join(_REGISTRY)}") from None


def info(name: str) -> SceneInfo:
    """The :class:`SceneInfo` of a built-in scene."""
    return _entry(name)[0]


@functools.lru_cache(maxsize=8)
def _load(name: str, meters_per_pixel: float, fps: float) -> Scene:
    return _entry(name)[1](meters_per_pixel=meters_per_pixel, fps=fps)


def load(name: str = DEFAULT_SCENE, *, meters_per_pixel: float | None = None, fps: float = 5.0) -> Scene:
    """Draw a built-in scene (cached: the same object for the same arguments).

    Args:
        name: One of :func:`available`.
        meters_per_pixel: Raster scale (default: the scene's own).
        fps: Frame rate stored in the scene.

    Raises:
        ValidationError: unknown name or bad scale.
    """
    inf = _entry(name)[0]
    mpp = inf.meters_per_pixel if meters_per_pixel is None else float(meters_per_pixel)
    if not (mpp > 0.02 and mpp <= 2.0):
        raise ValidationError(f"meters_per_pixel must be in (0.02, 2] m/px, got {meters_per_pixel!r}")
    return _load(name, mpp, float(fps))


def regions(name: str = DEFAULT_SCENE) -> dict[str, tuple[tuple[tuple[float, float], ...], ...]]:
    """Named areas of a built-in scene: name -> polygons ((x, y) world metres)."""
    return _entry(name)[2]()
