"""Which semantic classes people walk on: a per-class preference learned from real recordings.

On a map with known semantics every class of ``Scene.walkable_classes`` (grass, tree, sidewalk, road
by default) used to be walked on alike: on the built-in campus 29.5 % of all walking was on grass
and 8 % under trees, with straight cuts across every lawn, while real pedestrians (SDD) keep to
the paths. :func:`fit_class_walk_ratio` measures, on training recordings with known semantics, each
class's share of the real walking divided by its share of the walkable area (SDD training videos:
grass 0.12, tree 0.18, sidewalk 1.67, road 1.73); :func:`walking_scene` drops from a scene's
walkable classes those whose ratio is below a threshold, so the navmesh (paths, projection,
starts and ends) keeps to the preferred ground.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from crowdes._types import FloatArray
from crowdes.errors import ValidationError
from crowdes.scene import Scene

__all__ = ["MIN_KEPT_AREA", "fit_class_walk_ratio", "walking_classes", "walking_scene"]

MIN_KEPT_AREA = 0.25
"""A scene keeps all its walkable classes when dropping the disliked ones would leave less than this
share of its walkable area (a map made mostly of lawn is walked on as it is)."""

_N_CLASSES = 7


def _class_positions(scene: Scene, x: FloatArray, y: FloatArray) -> np.ndarray[Any, np.dtype[np.int64]]:
    """Semantic class ids of the points on walkable pixels (points elsewhere dropped)."""
    assert scene.semantic is not None and scene.walkable is not None
    px = scene.world_to_pixels(np.column_stack([x, y]))
    ok = np.all(np.isfinite(px), axis=1)
    c = np.clip(np.rint(px[ok, 0]), 0, scene.width - 1).astype(np.int64)
    r = np.clip(np.rint(px[ok, 1]), 0, scene.height - 1).astype(np.int64)
    keep = scene.walkable[r, c]
    out: np.ndarray[Any, np.dtype[np.int64]] = scene.semantic[r[keep], c[keep]].astype(np.int64)
    return out


def fit_class_walk_ratio(recordings: Sequence[Any]) -> tuple[float, ...] | None:
    """Per semantic class: its share of the real walking / its share of the walkable area.

    Args:
        recordings: Objects with ``scene`` (a :class:`~crowdes.scene.Scene`) and ``tracks``
            (world metres). Only scenes with known semantics count; each recording
            weighs the same (shares are averaged over recordings).

    Returns:
        7 ratios in :class:`~crowdes.scene.SemanticClass` order (0 for a class with
        no walkable area), or None when no recording has known semantics.
    """
    walk, area, n = np.zeros(_N_CLASSES), np.zeros(_N_CLASSES), 0
    for rec in recordings:
        sc = rec.scene
        if not sc.semantics_known or sc.semantic is None or sc.walkable is None or not sc.walkable.any():
            continue
        lab = _class_positions(sc, np.asarray(rec.tracks.x), np.asarray(rec.tracks.y))
        if lab.size == 0:
            continue
        walk += np.bincount(lab, minlength=_N_CLASSES)[:_N_CLASSES] / lab.size
        cls = sc.semantic[sc.walkable].astype(np.int64)
        area += np.bincount(cls, minlength=_N_CLASSES)[:_N_CLASSES] / cls.size
        n += 1
    if n == 0:
        return None
    ratio = np.where(area > 0, walk / np.maximum(area, 1e-12), 0.0)
    return tuple(float(v) for v in ratio)


def walking_classes(scene: Scene, ratio: Sequence[float], min_ratio: float) -> tuple[int, ...] | None:
    """The walkable classes of ``scene`` people prefer (ratio >= ``min_ratio``), or None to keep them all.

    None where the semantics are unknown, nothing would be dropped, or the kept
    classes would cover less than :data:`MIN_KEPT_AREA` of the walkable area.
    """
    if len(ratio) != _N_CLASSES:
        raise ValidationError(f"class_walk_ratio needs {_N_CLASSES} values (one per SemanticClass), got {len(ratio)}")
    if not scene.semantics_known or scene.semantic is None or scene.walkable is None or min_ratio <= 0:
        return None
    have = [int(c) for c in scene.walkable_classes]
    keep = tuple(c for c in have if ratio[c] >= min_ratio)
    if len(keep) == len(have) or not keep:
        return None
    kept_area = (scene.walkable & np.isin(scene.semantic, keep)).sum()
    if kept_area < MIN_KEPT_AREA * scene.walkable.sum():
        return None
    return keep


def walking_scene(scene: Scene, ratio: Sequence[float] | None, min_ratio: float) -> Scene:
    """``scene`` with its walkable classes restricted to the preferred ones (itself when unchanged)."""
    if ratio is None:
        return scene
    keep = walking_classes(scene, ratio, min_ratio)
    if keep is None:
        return scene
    assert scene.semantic is not None and scene.walkable is not None  # checked by walking_classes
    walk = scene.walkable & np.isin(scene.semantic, keep)  # a walkable mask given with the map stays the bound
    return scene.replace(walkable_classes=keep, walkable=walk, semantic=scene.semantic, semantics_known=True)
