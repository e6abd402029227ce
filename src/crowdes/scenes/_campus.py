"""The built-in "campus" scene: a university plaza drawn from geometric primitives.

Everything is laid out in world metres (x right, y down, origin at the top-left
corner of the image) and rasterised at the requested scale, so the map is the
same place at any resolution.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from crowdes.scene import Scene, SemanticClass

__all__ = ["CAMPUS_SIZE_M", "campus_plaza", "campus_regions"]

CAMPUS_SIZE_M = (64.0, 44.8)
"""(width, height) of the campus plaza in metres."""

S = SemanticClass

# (x0, y0, x1, y1) rectangles in metres
_BUILDINGS = {
    "library": (2.0, 0.0, 22.0, 12.0),
    "lab": (42.0, 0.0, 62.0, 10.0),
    "cafeteria": (52.0, 18.0, 64.0, 30.0),
    "lecture_hall": (2.0, 15.0, 12.0, 25.0),
}
# doorway (notch into the building) and apron (paved area in front), metres
_ENTRANCES = {
    "library": ((11.0, 11.0, 13.0, 12.0), (9.0, 12.0, 15.0, 14.5)),
    "lab": ((51.0, 9.0, 53.0, 10.0), (49.0, 10.0, 55.0, 12.5)),
    "cafeteria": ((52.0, 23.0, 53.0, 25.0), (49.5, 21.0, 52.0, 27.0)),
    "lecture_hall": ((6.0, 24.0, 8.0, 25.0), (5.0, 25.0, 9.0, 27.0)),
}
_PLAZA = (22.0, 14.0, 42.0, 30.0)
_ROAD = (0.0, 38.6, 64.0, 44.8)
_ROAD_SIDEWALK = (0.0, 35.8, 64.0, 38.6)
# paved paths: polyline of (x, y) metres and width metres
_PATHS = [
    ([(12.0, 13.5), (16.0, 16.0), (23.0, 17.0)], 3.0),  # library -> plaza
    ([(52.0, 11.5), (47.0, 14.0), (41.0, 16.0)], 3.0),  # lab -> plaza
    ([(50.0, 24.0), (41.0, 24.0)], 3.0),  # cafeteria -> plaza
    ([(32.0, 29.0), (32.0, 36.5)], 3.5),  # plaza -> road sidewalk
    ([(32.0, 0.0), (32.0, 15.0)], 3.5),  # north gate -> plaza
    ([(0.0, 28.5), (23.0, 28.5)], 3.0),  # west gate -> plaza
    ([(7.0, 26.0), (7.0, 28.5)], 2.0),  # lecture hall -> west path
    ([(42.0, 29.0), (48.0, 33.0), (58.0, 36.5)], 2.5),  # plaza -> bus stop
]
_FOUNTAIN = (32.0, 22.0, 2.6)  # cx, cy, r (structure)
_FOUNTAIN_BASIN_GRASS = (32.0, 22.0, 0.0)
_BENCHES = [(25.0, 15.2, 28.0, 15.8), (36.0, 15.2, 39.0, 15.8), (25.0, 28.2, 28.0, 28.8),
            (36.0, 28.2, 39.0, 28.8)]
_KIOSK = (24.0, 32.0, 27.0, 34.5)
_BUS_SHELTER = (56.0, 35.8, 60.0, 36.4)
_BUSHES = [(2.0, 31.0, 20.0, 32.5), (14.0, 19.0, 19.0, 20.5), (44.0, 18.0, 49.0, 19.5),
           (36.0, 31.5, 40.0, 33.0), (23.0, 8.0, 29.0, 9.5), (35.0, 8.0, 41.0, 9.5)]
_TREES = [(5.0, 34.0, 1.8), (16.0, 35.0, 1.6), (26.0, 37.0, 1.4), (40.0, 37.0, 1.4),
          (50.0, 37.0, 1.4), (19.0, 23.0, 2.0), (45.0, 28.0, 1.8), (58.0, 13.5, 2.0),
          (26.0, 4.0, 1.8), (38.0, 4.0, 1.8), (14.0, 30.5, 1.2), (60.0, 32.5, 1.4),
          (23.0, 14.0, 1.2), (41.0, 14.0, 1.2), (23.0, 30.0, 1.2), (41.0, 30.0, 1.2)]


def _grid(width_m: float, height_m: float, mpp: float) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]]:
    w = round(width_m / mpp)
    h = round(height_m / mpp)
    # pixel (col, row) is the world point (col * mpp, row * mpp) (Scene.from_semantic's convention)
    x = np.arange(w, dtype=np.float64) * mpp
    y = np.arange(h, dtype=np.float64) * mpp
    return np.meshgrid(x, y)


def _rect(x: Any, y: Any, r: tuple[float, float, float, float]) -> Any:
    return (x >= r[0]) & (x < r[2]) & (y >= r[1]) & (y < r[3])


def _disk(x: Any, y: Any, cx: float, cy: float, rad: float) -> Any:
    return (x - cx) ** 2 + (y - cy) ** 2 <= rad**2


def _polyline(x: Any, y: Any, pts: list[tuple[float, float]], width: float) -> Any:
    out = np.zeros(x.shape, dtype=bool)
    for i in range(len(pts) - 1):
        (ax, ay), (bx, by) = pts[i], pts[i + 1]
        dx, dy = bx - ax, by - ay
        t = np.clip(((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy), 0.0, 1.0)
        out |= (x - (ax + t * dx)) ** 2 + (y - (ay + t * dy)) ** 2 <= (width / 2) ** 2
    return out


def campus_plaza(*, meters_per_pixel: float = 0.16, fps: float = 5.0) -> Scene:
    """The campus plaza as a 7-class semantic :class:`~crowdes.scene.Scene`.

    64 m x 44.8 m: four buildings (library, lab, cafeteria, lecture hall) with
    entrances, a paved central plaza with a fountain and benches, paths
    across the lawn (trees are walkable canopy, bushes are not), gates at the
    north and west borders, a sidewalk and a road with a bus shelter at the
    bottom.

    Args:
        meters_per_pixel: Scale of the raster (default 0.16 m/px: 400 x 280 px).
        fps: Frame rate stored in the scene.

    Example:
        >>> s = campus_plaza()
        >>> (s.width, s.height), s.semantics_known, round(s.walkable_fraction, 2)
        ((400, 280), True, 0.73)
    """
    x, y = _grid(*CAMPUS_SIZE_M, meters_per_pixel)
    sem = np.full(x.shape, int(S.GRASS), dtype=np.uint8)

    def paint(mask: Any, cls: SemanticClass) -> None:
        sem[mask] = int(cls)

    paint(_rect(x, y, _ROAD), S.ROAD)
    paint(_rect(x, y, _ROAD_SIDEWALK), S.SIDEWALK)
    paint(_rect(x, y, _PLAZA), S.SIDEWALK)
    for pts, width in _PATHS:
        paint(_polyline(x, y, pts, width), S.SIDEWALK)
    for r in _BUSHES:
        paint(_rect(x, y, r), S.BUSH)
    for cx, cy, rad in _TREES:
        paint(_disk(x, y, cx, cy, rad), S.TREE)
    for r in _BUILDINGS.values():
        paint(_rect(x, y, r), S.BUILDING)
    for door, apron in _ENTRANCES.values():
        paint(_rect(x, y, apron), S.SIDEWALK)
        paint(_rect(x, y, door), S.SIDEWALK)
    paint(_disk(x, y, *_FOUNTAIN), S.STRUCTURE)
    for r in _BENCHES:
        paint(_rect(x, y, r), S.STRUCTURE)
    paint(_rect(x, y, _KIOSK), S.STRUCTURE)
    paint(_rect(x, y, _BUS_SHELTER), S.STRUCTURE)
    return Scene.from_semantic(sem, meters_per_pixel=meters_per_pixel, fps=fps, name="campus")


def _box(r: tuple[float, float, float, float]) -> tuple[tuple[float, float], ...]:
    x0, y0, x1, y1 = r
    return ((x0, y0), (x1, y0), (x1, y1), (x0, y1))


def campus_regions() -> dict[str, tuple[tuple[tuple[float, float], ...], ...]]:
    """Named areas of the campus as polygons in world metres (for :class:`~crowdes.Controls`).

    ``entrances`` (the four building doorways with their aprons), one region
    per building door (``library_door``...), ``gates`` (where the north and
    west paths and the road sidewalk leave the image), ``plaza``,
    ``bus_stop`` and ``road``.
    """
    out: dict[str, tuple[tuple[tuple[float, float], ...], ...]] = {}
    doors = []
    for name, (door, apron) in _ENTRANCES.items():
        x0 = min(door[0], apron[0])
        y0 = min(door[1], apron[1])
        x1 = max(door[2], apron[2])
        y1 = max(door[3], apron[3])
        poly = _box((x0, y0, x1, y1))
        out[f"{name}_door"] = (poly,)
        doors.append(poly)
    out["entrances"] = tuple(doors)
    out["gates"] = (
        _box((30.0, 0.0, 34.0, 2.0)), _box((0.0, 27.0, 2.0, 30.0)),
        _box((0.0, 35.8, 2.0, 38.6)), _box((62.0, 35.8, 64.0, 38.6)),
    )
    out["plaza"] = (_box(_PLAZA),)
    out["bus_stop"] = (_box((54.0, 34.5, 62.0, 38.6)),)
    out["road"] = (_box(_ROAD),)
    return out
