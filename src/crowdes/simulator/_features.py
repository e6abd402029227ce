"""The simulator's geometry and map features: agent frames, behaviour states, neighbours, map crops.

Everything the simulator network sees is expressed in an *agent frame*: the
origin is the agent's current position ``c_t``, the x axis points towards its
navigation control point ``c_nav`` and the y axis is x rotated by +90 degrees.
Behaviour states are K-means clusters of future segments in that frame,
additionally divided by ``|c_nav - c_t|`` (the paper's translation, rotation
and scale normalisation). Training and the rollout both call these functions,
so the network's inputs are built identically in both.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np

from crowdes._types import FloatArray, IntArray, as_generator
from crowdes.errors import ValidationError
from crowdes.models.simulator_net import MAP_CHANNELS
from crowdes.scene import Scene

__all__ = [
    "MAP_CHANNELS",
    "AgentFrames",
    "SceneMaps",
    "agent_frames",
    "assign_states",
    "fit_states",
    "gather_neighbours",
    "normalise_segments",
    "population_map",
    "scene_maps",
    "straight_control_points",
    "to_local",
    "to_world",
]

MIN_SCALE = 0.1
"""Smallest normalisation scale in metres (an agent standing on its control point)."""


@dataclass(frozen=True)
class AgentFrames:
    """Agent-centred frames for N agents.

    Attributes:
        origin: (N, 2) world position of each frame's origin (metres).
        rot: (N, 2, 2) columns are the frame's x and y axes in world coordinates.
        scale: (N,) ``max(|c_nav - c_t|, MIN_SCALE)`` in metres.
    """

    origin: FloatArray
    rot: FloatArray
    scale: FloatArray


def agent_frames(pos: FloatArray, cnav: FloatArray, fallback: FloatArray | None = None) -> AgentFrames:
    """Frames with x towards ``cnav``.

    Args:
        pos: (N, 2) current positions (metres).
        cnav: (N, 2) control points (metres).
        fallback: (N, 2) direction to use where ``cnav`` coincides with ``pos``
            (e.g. the last motion); defaults to +x.
    """
    d = np.asarray(cnav, np.float64) - np.asarray(pos, np.float64)
    n = np.linalg.norm(d, axis=-1)
    u = np.zeros_like(d)
    ok = n > 1e-6
    u[ok] = d[ok] / n[ok, None]
    if (~ok).any():
        fb = np.tile([1.0, 0.0], (d.shape[0], 1)) if fallback is None else np.asarray(fallback, np.float64)
        fn = np.linalg.norm(fb, axis=-1)
        fb_ok = fn > 1e-6
        fbu = np.where(fb_ok[:, None], fb / np.maximum(fn, 1e-12)[:, None], [1.0, 0.0])
        u[~ok] = fbu[~ok]
    rot = np.stack([u, np.stack([-u[:, 1], u[:, 0]], axis=-1)], axis=-1)  # (N, 2, 2), columns
    return AgentFrames(origin=np.asarray(pos, np.float64), rot=rot, scale=np.maximum(n, MIN_SCALE))


def to_local(points: FloatArray, frames: AgentFrames) -> FloatArray:
    """(N, ..., 2) world points -> (N, ..., 2) agent-frame coordinates (metres)."""
    p = np.asarray(points, np.float64)
    shape = p.shape
    q = p.reshape(shape[0], -1, 2) - frames.origin[:, None, :]
    r = frames.rot
    x = q[..., 0] * r[:, None, 0, 0] + q[..., 1] * r[:, None, 1, 0]
    y = q[..., 0] * r[:, None, 0, 1] + q[..., 1] * r[:, None, 1, 1]
    return np.stack([x, y], axis=-1).reshape(shape)


def to_world(local: FloatArray, frames: AgentFrames) -> FloatArray:
    """(N, ..., 2) agent-frame coordinates -> (N, ..., 2) world points (metres)."""
    p = np.asarray(local, np.float64)
    shape = p.shape
    q = p.reshape(shape[0], -1, 2)
    r = frames.rot
    x = q[..., 0] * r[:, None, 0, 0] + q[..., 1] * r[:, None, 0, 1] + frames.origin[:, None, 0]
    y = q[..., 0] * r[:, None, 1, 0] + q[..., 1] * r[:, None, 1, 1] + frames.origin[:, None, 1]
    return np.stack([x, y], axis=-1).reshape(shape)


def normalise_segments(local_future: FloatArray, scale: FloatArray, mode: str) -> FloatArray:
    """K-means features of future segments.

    Args:
        local_future: (N, T_f, 2) future positions in the agent frame (metres).
        scale: (N,) normalisation scale (metres).
        mode: ``"segment"`` (the whole segment, as the paper) or ``"endpoint"``
            (the last point only, as the published code).

    Returns:
        (N, D) features with D = 2 T_f or 2.
    """
    z = local_future / scale[:, None, None]
    if mode == "segment":
        return z.reshape(z.shape[0], -1)
    if mode == "endpoint":
        return z[:, -1, :]
    raise ValidationError(f"state mode must be 'segment' or 'endpoint', got {mode!r}")


def fit_states(
    features: FloatArray,
    n_states: int,
    *,
    seed: int | np.random.Generator | None = None,
    iters: int = 50,
    restarts: int = 3,
) -> FloatArray:
    """K-means (k-means++ init, Lloyd iterations, best of ``restarts``).

    Args:
        features: (N, D) samples.
        n_states: Number of clusters B.
        seed: Randomness for the initialisation.

    Returns:
        (B, D) cluster centres, ordered by decreasing cluster size (so state ids
        are stable and readable: state 0 is the most common behaviour).
    """
    x = np.asarray(features, np.float64)
    if x.ndim != 2 or x.shape[0] < n_states:
        raise ValidationError(
            f"K-means needs at least {n_states} samples of shape (N, D), got {x.shape}"
        )
    rng = as_generator(seed)
    best: tuple[float, FloatArray] | None = None
    for _ in range(restarts):
        centres = _kmeanspp(x, n_states, rng)
        for _ in range(iters):
            lab = assign_states(x, centres)
            new = centres.copy()
            for k in range(n_states):
                m = lab == k
                if m.any():
                    new[k] = x[m].mean(axis=0)
                else:  # re-seed an empty cluster at the worst-fit point
                    d = ((x - centres[lab]) ** 2).sum(axis=1)
                    new[k] = x[int(np.argmax(d))]
            shift = float(np.abs(new - centres).max())
            centres = new
            if shift < 1e-7:
                break
        lab = assign_states(x, centres)
        inertia = float(((x - centres[lab]) ** 2).sum())
        if best is None or inertia < best[0]:
            best = (inertia, centres)
    assert best is not None
    centres = best[1]
    counts = np.bincount(assign_states(x, centres), minlength=n_states)
    order = np.argsort(-counts, kind="stable")
    return centres[order]


def _kmeanspp(x: FloatArray, k: int, rng: np.random.Generator) -> FloatArray:
    n = x.shape[0]
    centres = [x[int(rng.integers(n))]]
    d2 = ((x - centres[0]) ** 2).sum(axis=1)
    for _ in range(1, k):
        total = d2.sum()
        i = int(rng.integers(n)) if total <= 0 else int(rng.choice(n, p=d2 / total))
        centres.append(x[i])
        d2 = np.minimum(d2, ((x - x[i]) ** 2).sum(axis=1))
    return np.stack(centres)


def assign_states(features: FloatArray, centres: FloatArray) -> IntArray:
    """(N,) index of the nearest centre (squared Euclidean) for each (N, D) feature."""
    x = np.asarray(features, np.float64)
    c = np.asarray(centres, np.float64)
    out = np.empty(x.shape[0], dtype=np.int64)
    step = 65536
    cc = (c**2).sum(axis=1)
    for s in range(0, x.shape[0], step):
        xs = x[s : s + step]
        d = cc[None, :] - 2.0 * xs @ c.T
        out[s : s + step] = np.argmin(d, axis=1)
    return out


def gather_neighbours(
    ego_pos: FloatArray,
    ego_ids: IntArray,
    cand_pos: FloatArray,
    cand_ids: IntArray,
    *,
    k: int,
    radius: float,
) -> IntArray:
    """Indices of the ``k`` nearest candidates within ``radius`` (excluding self).

    Args:
        ego_pos: (N, 2) query positions.
        ego_ids: (N,) their agent ids.
        cand_pos: (M, 2) candidate positions at the same frame.
        cand_ids: (M,) candidate agent ids.

    Returns:
        (N, k) indices into the candidates, -1 where there are fewer neighbours.
    """
    out = np.full((ego_pos.shape[0], k), -1, dtype=np.int64)
    _neighbours_kernel(
        np.ascontiguousarray(ego_pos, np.float64), np.ascontiguousarray(ego_ids, np.int64),
        np.ascontiguousarray(cand_pos, np.float64), np.ascontiguousarray(cand_ids, np.int64), float(radius), out,
    )
    return out


@nb.njit(cache=True)
def _neighbours_kernel(ego_pos: Any, ego_ids: Any, cand_pos: Any, cand_ids: Any, radius: float, out: Any) -> None:
    """Fill ``out`` (N, k), preset to -1, for :func:`gather_neighbours`.

    Nearest first, ties in candidate order (a stable sort); same distance
    arithmetic as ``np.linalg.norm`` of the difference (no fastmath).
    """
    k = out.shape[1]
    if k == 0:
        return
    best = np.empty(k)
    for i in range(ego_pos.shape[0]):
        m = 0  # neighbours found so far, sorted by distance in best / out[i]
        for j in range(cand_pos.shape[0]):
            if cand_ids[j] == ego_ids[i]:
                continue
            dx = ego_pos[i, 0] - cand_pos[j, 0]
            dy = ego_pos[i, 1] - cand_pos[j, 1]
            d = np.sqrt(dx * dx + dy * dy)
            if not d <= radius or (m == k and d >= best[k - 1]):
                continue
            p = min(m, k - 1)
            while p > 0 and best[p - 1] > d:  # insert after the equal ones (stable)
                best[p] = best[p - 1]
                out[i, p] = out[i, p - 1]
                p -= 1
            best[p] = d
            out[i, p] = j
            m = min(m + 1, k)


class SceneMaps:
    """Per-scene rasters sampled into agent-frame crops.

    Args:
        walkable: (H, W) bool walkable mask.
        semantic: (H, W) uint8 class ids (0..6), or ``None``.
        semantics_known: Whether ``semantic`` holds real classes.
        inverse_homography: (3, 3) world metres -> pixel ``(col, row)``.
        population: Optional (H, W) population (occupancy) map scaled to [0, 1].
    """

    def __init__(
        self,
        walkable: Any,
        *,
        semantic: Any = None,
        semantics_known: bool = False,
        inverse_homography: Any,
        population: Any = None,
    ) -> None:
        self.walkable = np.asarray(walkable, dtype=bool)
        self.height, self.width = self.walkable.shape
        self.semantic = None if semantic is None else np.asarray(semantic, dtype=np.uint8)
        self.semantics_known = bool(semantics_known) and self.semantic is not None
        self.inv_h = np.asarray(inverse_homography, np.float64)
        self.population = None if population is None else np.asarray(population, np.float32)
        if self.population is not None and self.population.shape != self.walkable.shape:
            raise ValidationError(
                f"population map shape {self.population.shape} != walkable shape {self.walkable.shape}"
            )

    def crops(
        self,
        frames: AgentFrames,
        *,
        grid: int,
        extent: float,
        flip: Any = None,
        use_semantics: Any = True,
        use_population: Any = True,
    ) -> np.ndarray[Any, np.dtype[np.float32]]:
        """(N, MAP_CHANNELS, grid, grid) float32 crops in the agent frame.

        Cell (i, j) covers local ``x = (j + 0.5) * extent / grid - extent / 2``
        and ``y = (i + 0.5) * extent / grid - extent / 2``; with ``flip`` (N,)
        bool the local y axis is mirrored (the flip augmentation).
        ``use_semantics`` / ``use_population`` (scalar or (N,) bool) blank those
        channels and clear their flag (semantic / population dropout).
        """
        n = frames.origin.shape[0]
        c = (np.arange(grid) + 0.5) * (extent / grid) - extent / 2.0
        gy, gx = np.meshgrid(c, c, indexing="ij")
        cells = np.ascontiguousarray(np.stack([gx, gy], axis=-1).reshape(-1, 2))
        f = np.zeros(n, bool) if flip is None else np.broadcast_to(np.asarray(flip, bool), (n,))
        out = np.empty((n, MAP_CHANNELS, grid * grid), np.float32)
        code, pop = self._rasters()
        _crop_kernel(np.ascontiguousarray(frames.origin), np.ascontiguousarray(frames.rot), cells,
                     np.ascontiguousarray(f), self.inv_h, code, pop, self.semantics_known,
                     self.population is not None, self.height, self.width, out)
        use_sem = np.broadcast_to(np.asarray(use_semantics, bool), (n,))
        if not use_sem.all():
            out[~use_sem, 1:9] = 0.0
        use_pop = np.broadcast_to(np.asarray(use_population, bool), (n,))
        if not use_pop.all():
            out[~use_pop, 9:11] = 0.0
        return out.reshape(n, MAP_CHANNELS, grid, grid)

    def _rasters(self) -> tuple[np.ndarray[Any, np.dtype[np.uint8]], np.ndarray[Any, np.dtype[np.float32]]]:
        """Per-pixel ``code`` (H*W + 1,) uint8 and population (H*W + 1,) float32; the last entry: outside.

        ``code`` = walkable + 2 x (semantic class + 1) (0: no known class). Compact,
        so that a rollout's scattered crop reads stay in cache (a float (H*W, C) table did not).
        """
        cached: tuple[Any, Any] | None = getattr(self, "_raster_cache", None)
        if cached is None:
            hw = self.height * self.width
            code = np.zeros(hw + 1, np.uint8)
            code[:hw] = self.walkable.reshape(-1)
            if self.semantics_known and self.semantic is not None:
                cls = self.semantic.reshape(-1).astype(np.int64)
                code[:hw] += np.where(cls < 7, 2 * (cls + 1), 0).astype(np.uint8)
            pop = np.zeros(hw + 1, np.float32)
            if self.population is not None:
                pop[:hw] = self.population.reshape(-1)
            cached = (code, pop)
            self._raster_cache = cached
        return cached


def _code_channels() -> np.ndarray[Any, np.dtype[np.float32]]:
    """(256, 8) channels 0-7 (walkable, 7 class one-hot) of each raster ``code`` (:meth:`SceneMaps._rasters`)."""
    v = np.arange(256)
    out = np.zeros((256, 8), np.float32)
    out[:, 0] = v & 1
    out[:, 1:] = (v[:, None] >> 1) == np.arange(1, 8)[None, :]
    return out


_CODE_CHANNELS = _code_channels()


@nb.njit(cache=True)
def _crop_kernel(
    origin: Any, rot: Any, cells: Any, flip: Any, inv_h: Any, code: Any, pop: Any, sem_known: bool,
    pop_known: bool, height: int, width: int, out: Any,
) -> None:
    """Fill ``out`` (N, MAP_CHANNELS, G*G) with the channels of the pixels under each agent's crop cells.

    Same arithmetic as :func:`to_world` followed by the homography; ``code`` / ``pop``
    from :meth:`SceneMaps._rasters`.
    """
    h = inv_h
    outside = height * width  # the last raster entry
    n_cells = cells.shape[0]
    px = np.empty(n_cells, np.int64)
    for a in range(origin.shape[0]):
        for c in range(n_cells):
            lx, ly = cells[c, 0], cells[c, 1]
            if flip[a]:
                ly = -ly
            wx = lx * rot[a, 0, 0] + ly * rot[a, 0, 1] + origin[a, 0]
            wy = lx * rot[a, 1, 0] + ly * rot[a, 1, 1] + origin[a, 1]
            w = h[2, 0] * wx + h[2, 1] * wy + h[2, 2]
            col = (h[0, 0] * wx + h[0, 1] * wy + h[0, 2]) / w
            row = (h[1, 0] * wx + h[1, 1] * wy + h[1, 2]) / w
            px[c] = outside
            if col >= 0 and col < width and row >= 0 and row < height:  # False for NaN
                px[c] = np.int64(np.floor(row)) * width + np.int64(np.floor(col))
        for ch in range(8):  # channel by channel: contiguous writes
            for c in range(n_cells):
                out[a, ch, c] = _CODE_CHANNELS[code[px[c]], ch]
        for c in range(n_cells):
            k = px[c]
            inside = k < outside
            out[a, 8, c] = 1.0 if sem_known and inside else 0.0
            out[a, 9, c] = pop[k]
            out[a, 10, c] = 1.0 if pop_known and inside else 0.0


def population_map(
    positions_px: FloatArray, height: int, width: int, *, sigma_px: float = 8.0
) -> np.ndarray[Any, np.dtype[np.float32]]:
    """Blurred, log-scaled, max-normalised occupancy map from pixel positions.

    Args:
        positions_px: (R, 2) pixel ``(col, row)`` positions of all track rows.
        height, width: Map size in pixels.
        sigma_px: Gaussian blur in pixels.

    Returns:
        (height, width) float32 in [0, 1].
    """
    from scipy.ndimage import gaussian_filter

    hist = np.zeros((height, width), np.float64)
    p = np.asarray(positions_px, np.float64)
    ci = np.floor(p[:, 0]).astype(np.int64)
    ri = np.floor(p[:, 1]).astype(np.int64)
    ok = (ci >= 0) & (ci < width) & (ri >= 0) & (ri < height)
    np.add.at(hist, (ri[ok], ci[ok]), 1.0)
    blur = gaussian_filter(hist, sigma_px)
    blur = np.log1p(blur / max(blur.mean(), 1e-12))
    m = blur.max()
    out: np.ndarray[Any, np.dtype[np.float32]] = (blur / m if m > 0 else blur).astype(np.float32)
    return out


def scene_maps(scene: Scene, *, population: Any = None) -> SceneMaps:
    """:class:`SceneMaps` of a scene with maps.

    Args:
        scene: A scene with a walkable mask (and optionally semantics).
        population: Optional (H, W) population map in [0, 1].

    Raises:
        ValidationError: the scene has no walkable mask.
    """
    if scene.walkable is None:
        raise ValidationError("the scene has no walkable mask; build it with Scene.from_semantic/from_walkable")
    return SceneMaps(
        scene.walkable, semantic=scene.semantic, semantics_known=bool(scene.semantics_known),
        inverse_homography=scene.inverse_homography, population=population,
    )


def straight_control_points(positions: FloatArray, goals: FloatArray, distance: FloatArray) -> FloatArray:
    """(N, 2) control points without a navigation mesh: ``distance`` metres towards the goal in a
    straight line (the goal itself when nearer).

    Args:
        positions: (N, 2) world metres.
        goals: (N, 2) world metres.
        distance: (N,) metres.

    >>> straight_control_points(np.zeros((1, 2)), np.array([[3.0, 4.0]]), np.array([1.0])).round(2).tolist()
    [[0.6, 0.8]]
    """
    p = np.asarray(positions, np.float64)
    d = np.asarray(goals, np.float64) - p
    n = np.linalg.norm(d, axis=-1)
    step = np.minimum(np.asarray(distance, np.float64), n) / np.maximum(n, 1e-9)
    out: FloatArray = p + d * step[:, None]
    return out
