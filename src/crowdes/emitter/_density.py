"""A trained camera's own density of starts and ends, as the start proposals on its scenes.

M_A, the paper's appearance map, is learned as a *binary* "someone appears or leaves here" map;
raised to a power (``EmitterConfig.appearance_power_seen``) it sharpens, but it still spreads a cell
where one person in an hour appeared as much as one where fifty did once it is past the net's
threshold. On a camera the training saw more than once, the training recordings themselves say how
often people appear at each place: :func:`fit_start_density` measures that (the starts of the
agents that appear during a recording and the ends of those that leave before it ends, the trips
the emitter learns from; each recording weighs the same), and a layout of that camera draws its
start proposals and guidance weights from it (``EmitterConfig.seen_starts``,
:attr:`crowdes.emitter.Layout.proposal_map`). The denoiser is trained with its proposal at the true
start, so a proposal drawn where real people appear is the condition it learned.

The density is stored in the emitter's ``config.json`` as text: :data:`DENSITY_CELLS` x
:data:`DENSITY_CELLS` cells over the image, each the square root of the density (relative to the
densest cell) in 256 levels, two hex digits per cell.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.ndimage import gaussian_filter

from crowdes._types import FloatArray
from crowdes.emitter._features import world_to_uv
from crowdes.errors import ValidationError
from crowdes.scenario import inner_endpoints

__all__ = ["DENSITY_CELLS", "decode_density", "encode_density", "fit_start_density", "resample_density"]

DENSITY_CELLS = 32
"""Cells per side of a stored start density (over the image, like the layout's maps)."""


def encode_density(density: FloatArray) -> str:
    """A (DENSITY_CELLS, DENSITY_CELLS) density (>= 0, not all 0) as text (:func:`decode_density` reads it).

    Example:
        >>> d = np.zeros((DENSITY_CELLS, DENSITY_CELLS)); d[0, 0], d[5, 3] = 1.0, 0.25
        >>> s = encode_density(d)
        >>> len(s), s[:2]
        (2048, 'ff')
        >>> back = decode_density(s)
        >>> round(float(back[5, 3]), 3), float(back[1, 1])
        (0.25, 0.0)
    """
    d = np.asarray(density, dtype=np.float64)
    if d.shape != (DENSITY_CELLS, DENSITY_CELLS) or not np.all(np.isfinite(d)) or (d < 0).any() or d.max() <= 0:
        raise ValidationError(f"a start density must be a ({DENSITY_CELLS}, {DENSITY_CELLS}) array of finite "
                              f"values >= 0, not all 0; got shape {d.shape}")
    levels = np.clip(np.rint(np.sqrt(d / d.max()) * 255.0), 0, 255).astype(np.int64).ravel()
    return "".join(f"{v:02x}" for v in levels.tolist())


def decode_density(text: str) -> FloatArray:
    """(DENSITY_CELLS, DENSITY_CELLS) density in [0, 1] (densest cell 1) from :func:`encode_density` text.

    Raises:
        ValidationError: text of the wrong length, with characters other than hex digits, or all zero.
    """
    n = DENSITY_CELLS * DENSITY_CELLS
    if not isinstance(text, str) or len(text) != 2 * n:
        raise ValidationError(f"a stored start density must be {2 * n} hex digits, got "
                              f"{len(text) if isinstance(text, str) else type(text).__name__}")
    try:
        levels = np.frombuffer(bytes.fromhex(text), dtype=np.uint8).astype(np.float64)
    except ValueError:
        raise ValidationError(f"a stored start density must be hex digits, got {text[:16]!r}...") from None
    if levels.max() <= 0:
        raise ValidationError("a stored start density is all zero")
    out: FloatArray = ((levels / 255.0) ** 2).reshape(DENSITY_CELLS, DENSITY_CELLS)
    return out


def fit_start_density(recordings: Any, *, blur_cells: float = 1.0) -> FloatArray | None:
    """Where people appear and leave on training recordings of one camera, as a density over the image.

    Of each recording: the first point of every agent that appears during it and the last point of
    every agent that leaves before its end (the recording cuts the others), in image coordinates
    (a point off the picture in the border cell nearest to it), counted on :data:`DENSITY_CELLS` x :data:`DENSITY_CELLS` cells, each recording normalised to
    the same weight; summed, blurred by ``blur_cells`` cells (Gaussian sigma) and scaled to a
    densest cell of 1.

    Args:
        recordings: Objects with ``scene`` (:class:`~crowdes.scene.Scene`) and ``tracks``
            (:class:`~crowdes.scenario.CrowdScenario`), all of one camera.
        blur_cells: Gaussian sigma in cells (>= 0).

    Returns:
        (DENSITY_CELLS, DENSITY_CELLS) array, rows = image rows (v), or None when no recording
        has an agent that appears or leaves inside it.

    Example:
        >>> from crowdes.scene import Scene
        >>> from crowdes.scenario import CrowdScenario
        >>> from types import SimpleNamespace
        >>> scene = Scene.from_walkable(np.ones((64, 64), dtype=bool), meters_per_pixel=0.25)
        >>> tr = CrowdScenario.from_arrays([0, 0, 0, 1, 1, 1], [0, 1, 2, 1, 2, 3],  # agent 0 cut at frame 0
        ...                                [1.0, 2.0, 3.0, 8.0, 9.0, 10.0], [1.0] * 3 + [8.0] * 3, fps=1.0)
        >>> d = fit_start_density([SimpleNamespace(scene=scene, tracks=tr)], blur_cells=0.0)
        >>> d.shape, float(d.max()), int((d > 0).sum())  # agent 0's end, agent 1's start (its end is cut)
        ((32, 32), 1.0, 2)
    """
    if not (isinstance(blur_cells, (int, float)) and np.isfinite(blur_cells) and blur_cells >= 0):
        raise ValidationError(f"fit_start_density: blur_cells must be a number >= 0, got {blur_cells!r}")
    total = np.zeros((DENSITY_CELLS, DENSITY_CELLS))
    for i, rec in enumerate(recordings):
        if not (hasattr(rec, "scene") and hasattr(rec, "tracks")):
            raise ValidationError(f"fit_start_density: recording {i} ({type(rec).__name__}) has no scene and tracks")
        h = _start_counts(rec.scene, rec.tracks)
        if h.sum() > 0:
            total += h / h.sum()
    if total.sum() <= 0:
        return None
    if blur_cells > 0:
        total = gaussian_filter(total, sigma=float(blur_cells), mode="constant")
    out: FloatArray = total / total.max()
    return out


def _start_counts(scene: Any, tracks: Any) -> FloatArray:
    """(DENSITY_CELLS, DENSITY_CELLS) counts of one recording's inner starts and ends."""
    if tracks.coords != "world":
        tracks = tracks.to_world(scene)
    h = np.zeros((DENSITY_CELLS, DENSITY_CELLS))
    pts = np.concatenate(inner_endpoints(tracks))  # the rule opening_shares counts by
    if pts.shape[0] == 0:
        return h
    uv = world_to_uv(scene, pts)
    ok = np.all(np.isfinite(uv), axis=1)
    # a track that begins just off the picture (ZARA's do) counts in the border cell it enters by
    ij = np.clip(np.floor(uv[ok] * DENSITY_CELLS), 0, DENSITY_CELLS - 1).astype(np.int64)
    np.add.at(h, (ij[:, 1], ij[:, 0]), 1.0)
    return h


def resample_density(density: FloatArray, resolution: int) -> FloatArray:
    """(R, R) nearest-cell resampling of a (DENSITY_CELLS, DENSITY_CELLS) density onto the layout's grid."""
    idx = np.minimum(((np.arange(resolution) + 0.5) / resolution * density.shape[0]).astype(np.int64),
                     density.shape[0] - 1)
    out: FloatArray = density[np.ix_(idx, idx)]
    return out
