"""Random points on a :class:`NavMesh`: uniform by area or by a pixel density map (private)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from crowdes._types import BoolArray, FloatArray, IntArray
from crowdes.errors import NavMeshError

if TYPE_CHECKING:
    from crowdes.navmesh._mesh import NavMesh

__all__: list[str] = []

_TRIES = 64  # rejection rounds for a point of a weighted pixel that lies on the mesh


def uniform_points(
    V: FloatArray, T: IntArray, tri_area: FloatArray, n: int, rng: np.random.Generator
) -> FloatArray:
    """(n, 2) points uniform by area on the triangles ``T`` (F, 3) of ``V`` (n_vertices, 2).

    Draws, in order: n triangles (by ``tri_area``), then n and n uniforms.
    """
    p = tri_area / tri_area.sum()
    t = rng.choice(len(p), size=n, p=p)
    r1 = rng.random(n)
    r2 = rng.random(n)
    flip = r1 + r2 > 1
    r1[flip] = 1 - r1[flip]
    r2[flip] = 1 - r2[flip]
    a = V[T[t, 0]]
    out: FloatArray = a + r1[:, None] * (V[T[t, 1]] - a) + r2[:, None] * (V[T[t, 2]] - a)
    return out


def weighted_points(nav: NavMesh, weights: FloatArray, n: int, rng: np.random.Generator) -> FloatArray:
    """(n, 2) points of pixels picked by weight, uniform in the pixel's square where it is on the mesh.

    Args:
        nav: A mesh built from a mask (``homography`` and ``mask_shape`` set).
        weights: (H, W) non-negative density map in the mask's pixel space.
        n: Number of points.
        rng: Source of randomness: n pixels, then per rejection round two uniforms per point left.

    Raises:
        NavMeshError: the mesh has no pixel space, or bad ``weights`` (shape,
            NaN, negative, no mass on the mesh).
    """
    if nav.homography is None or nav.mask_shape is None:
        raise NavMeshError("weights need a mesh built from a mask (pixel space unknown)")
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != nav.mask_shape:
        raise NavMeshError(f"weights must have the mask's shape {nav.mask_shape}, got {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise NavMeshError("weights must be finite and >= 0")
    member = pixel_membership(nav)
    wm = (w * member).ravel()
    total = wm.sum()
    if not total > 0:
        raise NavMeshError("weights have no mass on the walkable mesh")
    W_ = nav.mask_shape[1]
    out = np.empty((n, 2))
    todo = np.arange(n)
    pix = rng.choice(wm.size, size=n, p=wm / total)
    for _ in range(_TRIES):
        if len(todo) == 0:
            break
        col = (pix[todo] % W_) + rng.random(len(todo)) - 0.5
        row = (pix[todo] // W_) + rng.random(len(todo)) - 0.5
        pts = apply_h(nav.homography, np.column_stack([col, row]))
        ok = nav._locate(pts) >= 0
        out[todo[ok]] = pts[ok]
        todo = todo[~ok]
    if len(todo):  # the pixel centre is on the mesh by construction
        c = np.column_stack([pix[todo] % W_, pix[todo] // W_]).astype(float)
        out[todo] = apply_h(nav.homography, c)
    return out


def pixel_membership(nav: NavMesh) -> BoolArray:
    """(H, W) whether each mask pixel's centre is on the mesh (computed once, kept on the mesh)."""
    if nav._pixel_member is None:
        assert nav.homography is not None and nav.mask_shape is not None
        H_, W_ = nav.mask_shape
        rr, cc = np.mgrid[0:H_, 0:W_]
        pts = apply_h(nav.homography, np.column_stack([cc.ravel(), rr.ravel()]).astype(float))
        nav._pixel_member = (nav._locate(pts) >= 0).reshape(H_, W_)
    return nav._pixel_member


def apply_h(h: np.ndarray, pts: np.ndarray) -> FloatArray:
    """(N, 2) the (N, 2) points ``pts`` mapped by the (3, 3) homography ``h``."""
    w = h[2, 0] * pts[:, 0] + h[2, 1] * pts[:, 1] + h[2, 2]
    x = (h[0, 0] * pts[:, 0] + h[0, 1] * pts[:, 1] + h[0, 2]) / w
    y = (h[1, 0] * pts[:, 0] + h[1, 1] * pts[:, 1] + h[1, 2]) / w
    return np.column_stack([x, y])
