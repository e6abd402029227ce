"""Scene features of the emitter's networks: input maps, cell areas, positions map, global condition.

Maps lie on an R x R grid over the image; positions given to the networks are
image-normalised, ``(u, v) = (col / width, row / height)``.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from scipy import ndimage

from crowdes._types import FloatArray
from crowdes.errors import SceneError
from crowdes.scene import Scene, SemanticClass

__all__ = [
    "blur_normalise",
    "cell_areas",
    "global_condition",
    "positions_map",
    "scene_extent_m",
    "scene_input_maps",
    "uv_to_world",
    "world_to_uv",
]

_N_SEM = len(SemanticClass)


def cell_areas(scene: Scene, resolution: int) -> FloatArray:
    """(R, R) world area in m^2 of each cell of the R x R grid over the image."""
    r = resolution
    cols = np.linspace(0.0, scene.width, r + 1)
    rows = np.linspace(0.0, scene.height, r + 1)
    gc, gr = np.meshgrid(cols, rows)
    w = scene.pixels_to_world(np.stack([gc.ravel(), gr.ravel()], axis=1)).reshape(r + 1, r + 1, 2)
    a, b, c, d = w[:-1, :-1], w[:-1, 1:], w[1:, 1:], w[1:, :-1]
    x = np.stack([a[..., 0], b[..., 0], c[..., 0], d[..., 0]])
    y = np.stack([a[..., 1], b[..., 1], c[..., 1], d[..., 1]])
    area: FloatArray = 0.5 * np.abs(np.sum(x * np.roll(y, -1, axis=0) - np.roll(x, -1, axis=0) * y, axis=0))
    return area


def scene_input_maps(scene: Scene, resolution: int) -> FloatArray:
    """(9, R, R) network input M_S: walkable fraction, 7 class fractions, known flag.

    The class channels are zero when ``scene.semantics_known`` is False (a bare
    walkable mask says nothing about classes).

    Raises:
        SceneError: the scene has no walkable/semantic map.
    """
    if scene.walkable is None or scene.semantic is None:
        raise SceneError(
            f"scene {scene.name or ''!s}: the emitter needs a walkable or semantic map "
            "(build the scene with Scene.from_semantic / from_walkable / from_image)"
        )
    walk = torch.from_numpy(np.ascontiguousarray(scene.walkable, dtype=np.float32))[None, None]
    chans = [F.adaptive_avg_pool2d(walk, resolution)[0, 0]]
    if scene.semantics_known:
        sem = torch.from_numpy(np.asarray(scene.semantic, dtype=np.int64))
        onehot = F.one_hot(sem, _N_SEM).permute(2, 0, 1).to(torch.float32)[None]
        chans.extend(F.adaptive_avg_pool2d(onehot, resolution)[0])
        flag = 1.0
    else:
        chans.extend(torch.zeros(_N_SEM, resolution, resolution))
        flag = 0.0
    chans.append(torch.full((resolution, resolution), flag))
    return torch.stack(chans).numpy().astype(np.float64)


def positions_map(uv: FloatArray, resolution: int) -> FloatArray:
    """(R, R) binary map M_D of the cells holding at least one of the (N, 2) normalised points."""
    m = np.zeros((resolution, resolution), dtype=np.float64)
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    ok = np.all((uv >= 0.0) & (uv < 1.0), axis=1)
    if ok.any():
        ij = np.floor(uv[ok] * resolution).astype(np.int64)
        m[ij[:, 1], ij[:, 0]] = 1.0
    return m


def global_condition(width_m: float, height_m: float, n_new: int, n_current: int) -> FloatArray:
    """(4,) scene-level scalars of the denoiser: log scene size (m), log set sizes."""
    return np.array(
        [math.log(max(width_m, 1e-3)) / 3.0, math.log(max(height_m, 1e-3)) / 3.0,
         math.log1p(n_new) / 3.0, math.log1p(n_current) / 3.0],
        dtype=np.float64,
    )


def scene_extent_m(scene: Scene) -> tuple[float, float]:
    """Mean world length (m) of the image's horizontal and vertical edges."""
    w, h = scene.width, scene.height
    c = scene.pixels_to_world(np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]]))
    width_m = 0.5 * (np.linalg.norm(c[1] - c[0]) + np.linalg.norm(c[2] - c[3]))
    height_m = 0.5 * (np.linalg.norm(c[3] - c[0]) + np.linalg.norm(c[2] - c[1]))
    return float(width_m), float(height_m)


def world_to_uv(scene: Scene, xy: FloatArray) -> FloatArray:
    """(N, 2) world points (m) -> (N, 2) image-normalised ``(u, v)``."""
    if xy.shape[0] == 0:
        return np.zeros((0, 2))
    px = scene.world_to_pixels(xy)
    uv: FloatArray = px / np.array([scene.width, scene.height], dtype=np.float64)
    return uv


def uv_to_world(scene: Scene, uv: FloatArray) -> FloatArray:
    """(N, 2) image-normalised ``(u, v)`` -> (N, 2) world points (m)."""
    xy: FloatArray = scene.pixels_to_world(uv * np.array([scene.width, scene.height], dtype=np.float64))
    return xy


def blur_normalise(counts: FloatArray, sigma: float) -> FloatArray:
    """Gaussian blur (sigma in cells) then divide by the maximum (all-zero stays zero)."""
    b = ndimage.gaussian_filter(np.asarray(counts, dtype=np.float64), sigma, mode="constant") if sigma > 0 else counts
    mx = float(b.max())
    return b / mx if mx > 0 else b
