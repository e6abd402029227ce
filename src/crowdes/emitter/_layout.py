"""The spatial layout of a scene: the layout net's maps and P, with the scene's navmesh.

Besides :class:`Layout` the module holds the look-ups the sampler makes on a
layout's M_A and navmesh (cached on the layout object, which is per scene).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from crowdes._types import FloatArray
from crowdes.emitter._features import positions_map
from crowdes.errors import ValidationError
from crowdes.navmesh import NavMesh

__all__ = ["Layout", "appearance_at", "appearance_weights", "island_fix"]


@dataclass(frozen=True, eq=False)
class Layout:
    """The spatial layout of one scene (maps on an R x R grid over the image).

    Attributes:
        scene_maps: (9, R, R) M_S input (walkable, 7 class fractions, known flag).
        appearance: (R, R) M_A in [0, 1]: where agents appear / leave.
        population_map: (R, R) M_P in [0, 1]: where agents are.
        population_probs: (K,) P: probability of 0..K-1 agents in the scene.
        cell_area_m2: (R, R) world area of each cell, m^2.
        navmesh: The scene's walkable navigation mesh (world metres).
        extent_m: (width, height) of the image in metres.
    """

    scene_maps: FloatArray
    appearance: FloatArray
    population_map: FloatArray
    population_probs: FloatArray
    cell_area_m2: FloatArray
    navmesh: NavMesh
    extent_m: tuple[float, float]
    _centroids: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def resolution(self) -> int:
        """R."""
        return int(self.appearance.shape[0])

    @property
    def expected_population(self) -> float:
        """Mean of P (agents)."""
        return float(np.dot(np.arange(self.population_probs.size), self.population_probs))

    def condition_maps(self, current_uv: FloatArray) -> FloatArray:
        """(12, R, R) C_e = {M_S, M_A, M_P, M_D} for current agents at (N, 2) normalised positions."""
        r = self.resolution
        return np.concatenate(
            [self.scene_maps, self.appearance[None], self.population_map[None],
             positions_map(current_uv, r)[None]]
        )

    def with_probs(self, probs: Any) -> Layout:
        """A copy with another population distribution P (e.g. a user's)."""
        p = np.asarray(probs, dtype=np.float64).reshape(-1)
        if p.size < 1 or not np.all(np.isfinite(p)) or (p < 0).any() or p.sum() <= 0:
            raise ValidationError(f"population probabilities must be finite, >= 0 and not all 0, got {p[:8]}")
        return Layout(self.scene_maps, self.appearance, self.population_map, p / p.sum(),
                      self.cell_area_m2, self.navmesh, self.extent_m)


def appearance_at(layout: Layout, uv: FloatArray) -> FloatArray:
    """M_A (restricted to walkable cells, floored at 1e-3) at the cells of (..., 2) normalised points.

    Points off the image (or NaN) get 1e-3.
    """
    cache = layout._centroids
    if "ma" not in cache:
        cache["ma"] = np.maximum(layout.appearance * (layout.scene_maps[0] > 0), 1e-3)
    ma = cache["ma"]
    r = ma.shape[0]
    ij = np.floor(np.nan_to_num(uv, nan=-1.0) * r).astype(np.int64)
    ok = np.all((ij >= 0) & (ij < r), axis=-1)
    ij = np.clip(ij, 0, r - 1)
    val: FloatArray = np.where(ok, ma[ij[..., 1], ij[..., 0]], 1e-3)
    return val


def appearance_weights(layout: Layout) -> FloatArray:
    """(R, R) M_A restricted to walkable cells (the walkable map if that is empty); cached per layout."""
    cache = layout._centroids
    if "wts" not in cache:
        wts = layout.appearance * (layout.scene_maps[0] > 0)
        cache["wts"] = wts if wts.sum() > 0 else layout.scene_maps[0].copy()
    out: FloatArray = cache["wts"]
    return out


def island_fix(layout: Layout, starts: FloatArray, ends: FloatArray) -> FloatArray:
    """(N, 2) ends (m) with those in another walkable island than their start moved into the start's.

    A moved end goes to the nearest navmesh triangle centroid of the start's island
    (to the start itself where that island has none).
    """
    nm = layout.navmesh
    n = starts.shape[0]
    comp = nm.component(np.concatenate([starts, ends]))  # one call: the look-up is per point
    cs, ce = comp[:n], comp[n:]
    bad = np.flatnonzero((cs != ce) & (cs >= 0))
    if bad.size == 0:
        return ends
    cache = layout._centroids
    if "xy" not in cache:
        tri = np.asarray(nm.vertices)[np.asarray(nm.triangles)]
        cen = tri.mean(axis=1)
        cache["xy"] = cen
        cache["comp"] = nm.component(cen)
    cen, comp = cache["xy"], cache["comp"]
    ends = ends.copy()
    for i in bad.tolist():
        cand = cen[comp == cs[i]]
        if cand.shape[0] == 0:
            ends[i] = starts[i]
            continue
        ends[i] = cand[np.argmin(np.sum((cand - ends[i]) ** 2, axis=1))]
    return ends
