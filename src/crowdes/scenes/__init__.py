"""Built-in scenes drawn by crowdes' own code (no data files, no network).

>>> from crowdes import scenes
>>> scenes.available()
('campus',)
>>> scenes.load("campus").name
'campus'

Each scene is a 7-class semantic :class:`~crowdes.scene.Scene` with a
metre calibration; :func:`regions` gives named polygons (entrances, gates...)
ready for :class:`~crowdes.Controls` ``spawn_region`` / ``destination_region``.
:func:`resolve_scene` turns any scene input (a :class:`~crowdes.scene.Scene`,
a built-in name, a PNG path, an array) into a :class:`~crowdes.scene.Scene`
with maps. This package does not import torch.
"""

from __future__ import annotations

from crowdes.scenes._campus import campus_plaza
from crowdes.scenes._registry import DEFAULT_SCENE, SceneInfo, available, info, load, regions
from crowdes.scenes._resolve import resolve_scene
from crowdes.scenes._synthetic import SYNTHETIC_MAPS, synthetic_map

__all__ = [
    "DEFAULT_SCENE",
    "SYNTHETIC_MAPS",
    "SceneInfo",
    "available",
    "campus_plaza",
    "info",
    "load",
    "regions",
    "resolve_scene",
    "synthetic_map",
]
