"""The spatial layout of a scene: the layout net's maps and P, with the scene's navmesh.

Besides :class:`Layout` the module holds the look-ups the sampler makes on a
layout's M_A and navmesh (cached on the layout object, which is per scene).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from crowdes._types import FloatArray
from crowdes.emitter._density import decode_density, resample_density
from crowdes.emitter._features import positions_map
from crowdes.errors import ValidationError
from crowdes.navmesh import NavMesh

__all__ = [
    "Layout",
    "appearance_at",
    "appearance_weights",
    "camera_density",
    "camera_population",
    "camera_settings",
    "island_fix",
    "opening_target",
    "proposal_power",
    "same_scene",
    "scene_fingerprint",
]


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
        proposal_power: The start proposals and guidance weights follow
            ``appearance ** proposal_power`` (1 = M_A as it is; see
            ``EmitterConfig.appearance_power``).
        opening_target: ``(starts, ends)`` shares near an opening that the emitter aims at on
            this scene (its camera's, ``EmitterConfig.seen_openings``); None = the config's.
        start_density: (DENSITY_CELLS, DENSITY_CELLS) density of this camera's real starts and ends
            (``EmitterConfig.seen_starts``, :func:`~crowdes.emitter.fit_start_density`); where set, the
            start proposals and guidance weights follow it instead of M_A. None = M_A.
    """

    scene_maps: FloatArray
    appearance: FloatArray
    population_map: FloatArray
    population_probs: FloatArray
    cell_area_m2: FloatArray
    navmesh: NavMesh
    extent_m: tuple[float, float]
    proposal_power: float = 1.0
    opening_target: tuple[float, float] | None = None
    start_density: FloatArray | None = None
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
                      self.cell_area_m2, self.navmesh, self.extent_m, self.proposal_power, self.opening_target,
                      self.start_density)

    @property
    def fingerprint(self) -> str:
        """:func:`scene_fingerprint` of this layout's scene (its input maps and extent)."""
        return scene_fingerprint(self.scene_maps, self.extent_m)

    @property
    def proposal_map(self) -> FloatArray:
        """(R, R) ``appearance ** proposal_power`` (the camera's ``start_density`` where set) on walkable
        cells (0 elsewhere); cached."""
        cache = self._centroids
        if "proposal" not in cache:
            base = (self.appearance ** self.proposal_power if self.start_density is None
                    else resample_density(self.start_density, self.resolution))
            cache["proposal"] = base * (self.scene_maps[0] > 0)
        out: FloatArray = cache["proposal"]
        return out


def appearance_at(layout: Layout, uv: FloatArray) -> FloatArray:
    """M_A (restricted to walkable cells, floored at 1e-3) at the cells of (..., 2) normalised points.

    Points off the image (or NaN) get 1e-3.
    """
    cache = layout._centroids
    if "ma" not in cache:
        cache["ma"] = np.maximum(layout.proposal_map, 1e-3)
    ma = cache["ma"]
    r = ma.shape[0]
    ij = np.floor(np.nan_to_num(uv, nan=-1.0) * r).astype(np.int64)
    ok = np.all((ij >= 0) & (ij < r), axis=-1)
    ij = np.clip(ij, 0, r - 1)
    val: FloatArray = np.where(ok, ma[ij[..., 1], ij[..., 0]], 1e-3)
    return val


def appearance_weights(layout: Layout) -> FloatArray:
    """(R, R) M_A (to its ``proposal_power``) restricted to walkable cells (the walkable map if that is empty); cached per layout."""
    cache = layout._centroids
    if "wts" not in cache:
        wts = layout.proposal_map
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


_SIG_CELLS = 16
"""The signature's grid: the walkable fraction on 16 x 16 cells, in 16 levels (one hex digit each)."""


def scene_fingerprint(scene_maps: FloatArray, extent_m: tuple[float, float]) -> str:
    """A scene's camera signature: its extent (m) and its walkable fraction on a 16 x 16 grid.

    The map in ``scene_maps[0]`` (the (C, R, R) network input's walkable channel, R a
    multiple of 16) is averaged onto 16 x 16 cells and each fraction written as one hex
    digit (16 levels). :func:`same_scene` compares two signatures with a tolerance, so the
    masks of one camera that differ in a few hundred pixels (parked cars) still match.

    Example:
        >>> m = np.zeros((9, 32, 32)); m[0, 8:24] = 1.0
        >>> sig = scene_fingerprint(m, (10.0, 8.0))
        >>> sig[:12], len(sig)
        ('10.00x8.00:0', 267)
    """
    walk = np.asarray(scene_maps, dtype=np.float64)[0]
    r = walk.shape[0]
    k = max(r // _SIG_CELLS, 1)
    coarse = walk[: k * _SIG_CELLS, : k * _SIG_CELLS].reshape(_SIG_CELLS, k, _SIG_CELLS, k).mean(axis=(1, 3))
    digits = np.clip(np.rint(coarse * 15.0), 0, 15).astype(np.int64).ravel()
    return f"{extent_m[0]:.2f}x{extent_m[1]:.2f}:" + "".join("0123456789abcdef"[d] for d in digits)


def same_scene(a: str, b: str, *, tol: float = 0.02) -> bool:
    """Whether two :func:`scene_fingerprint` signatures are one camera: extents within 1 %, and
    walkable fractions within ``tol`` on average.

    Example:
        >>> m = np.zeros((9, 32, 32)); m[0, 8:24] = 1.0
        >>> a = scene_fingerprint(m, (10.0, 8.0))
        >>> m2 = m.copy(); m2[0, 8, 0:2] = 0.0  # a few pixels edited
        >>> same_scene(a, scene_fingerprint(m2, (10.0, 8.0))), same_scene(a, scene_fingerprint(m, (12.0, 8.0)))
        (True, False)
    """
    try:
        (ea, ma), (eb, mb) = a.split(":"), b.split(":")
        wa, ha = (float(v) for v in ea.split("x"))
        wb, hb = (float(v) for v in eb.split("x"))
        da = np.array([int(c, 16) for c in ma]) / 15.0
        db = np.array([int(c, 16) for c in mb]) / 15.0
    except ValueError:
        return False
    if da.shape != db.shape or not (np.isclose(wa, wb, rtol=0.01) and np.isclose(ha, hb, rtol=0.01)):
        return False
    return bool(np.mean(np.abs(da - db)) <= tol)


def proposal_power(fingerprint: str, *, power: float, power_seen: float | None, seen: tuple[str, ...]) -> float:
    """The power of M_A for a scene: ``power_seen`` where the training saw its camera, else ``power``.

    Example:
        >>> m = np.zeros((9, 32, 32)); m[0, 8:24] = 1.0
        >>> sig = scene_fingerprint(m, (10.0, 8.0))
        >>> proposal_power(sig, power=1.0, power_seen=4.0, seen=(sig,))
        4.0
        >>> proposal_power(scene_fingerprint(m, (20.0, 8.0)), power=1.0, power_seen=4.0, seen=(sig,))
        1.0
    """
    if power_seen is not None and any(same_scene(fingerprint, s) for s in seen):
        return float(power_seen)
    return float(power)


def opening_target(fingerprint: str, seen: tuple[tuple[str, float, float], ...]) -> tuple[float, float] | None:
    """The ``(starts, ends)`` opening shares fitted for the scene's camera (the first matching entry), or None.

    Example:
        >>> m = np.zeros((9, 32, 32)); m[0, 8:24] = 1.0
        >>> sig = scene_fingerprint(m, (10.0, 8.0))
        >>> opening_target(sig, ((sig, 0.9, 0.8),)), opening_target(sig, ())
        ((0.9, 0.8), None)
    """
    for sig, fs, fe in seen:
        if same_scene(fingerprint, sig):
            return float(fs), float(fe)
    return None


def camera_density(fingerprint: str, seen: tuple[tuple[str, str], ...]) -> FloatArray | None:
    """The stored start density (``(signature, text)`` entries, :func:`~crowdes.emitter._density.encode_density`)
    of the scene's camera, the first matching entry's, or None.

    Example:
        >>> from crowdes.emitter._density import encode_density
        >>> m = np.zeros((9, 32, 32)); m[0, 8:24] = 1.0
        >>> sig = scene_fingerprint(m, (10.0, 8.0))
        >>> d = np.ones((32, 32)); d[0, 0] = 4.0
        >>> float(camera_density(sig, ((sig, encode_density(d)),))[0, 0]), camera_density(sig, ())
        (1.0, None)
    """
    for sig, text in seen:
        if same_scene(fingerprint, sig):
            return decode_density(text)
    return None


def camera_population(fingerprint: str, seen: tuple[tuple[str, tuple[float, ...]], ...]) -> FloatArray | None:
    """The stored recent P (``EmitterConfig.seen_population``) of the scene's camera, normalised, or None.

    Example:
        >>> m = np.zeros((9, 32, 32)); m[0, 8:24] = 1.0
        >>> sig = scene_fingerprint(m, (10.0, 8.0))
        >>> camera_population(sig, ((sig, (1.0, 3.0)),)).tolist(), camera_population(sig, ())
        ([0.25, 0.75], None)
    """
    for sig, probs in seen:
        if same_scene(fingerprint, sig):
            p = np.asarray(probs, dtype=np.float64)
            out: FloatArray = p / p.sum()
            return out
    return None


def camera_settings(fingerprint: str, config: Any) -> tuple[float, tuple[float, float] | None, FloatArray | None,
                                                            FloatArray | None]:
    """``(proposal power, opening target, start density, recent P)`` of a scene with this signature under an
    ``EmitterConfig``."""
    power = proposal_power(fingerprint, power=config.appearance_power, power_seen=config.appearance_power_seen,
                           seen=config.seen_scenes)
    return (power, opening_target(fingerprint, config.seen_openings), camera_density(fingerprint, config.seen_starts),
            camera_population(fingerprint, config.seen_population))
