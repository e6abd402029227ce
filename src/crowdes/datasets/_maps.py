"""Scene maps for the real datasets: third-party walkability / semantic masks,
aligned to the video frame of each recording (see docs/datasets.md for the
choice per recording and the walkable fractions it gives)."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from crowdes._types import BoolArray, FloatArray
from crowdes.datasets._common import read_gray, require
from crowdes.errors import DatasetError
from crowdes.scene import Scene

__all__ = ["ETHUCY_MAPS", "MapChoice", "ethucy_scene", "luna_walkable", "nsp_walkable"]


class MapChoice(NamedTuple):
    """Which walkability map a recording uses.

    Attributes:
        path: Map file relative to the data root.
        kind: ``"luna"`` (black = walkable) or ``"nsp"`` (1 = walkable).
        crop: (rows, cols) top-left window that is the video frame (NSP zara2
            is the frame padded by 64 rows and 16 columns of non-walkable).
        size: (height, width) of the video frame.
    """

    path: str
    kind: str
    crop: tuple[int, int] | None
    size: tuple[int, int]


_FRAME = (576, 720)

#: The fixed map choice per ETH/UCY recording (the best-fitting of maps_luna
#: and maps_nsp by the share of annotated positions on walkable pixels).
ETHUCY_MAPS: dict[str, MapChoice] = {
    "seq_eth": MapChoice("eth_ucy/maps_luna/eth/seg.png", "luna", None, (480, 640)),
    "seq_hotel": MapChoice("eth_ucy/maps_luna/hotel/seg.png", "luna", None, _FRAME),
    "crowds_zara01": MapChoice("eth_ucy/maps_nsp/zara1/oracle.png", "nsp", None, _FRAME),
    "crowds_zara02": MapChoice("eth_ucy/maps_nsp/zara2/oracle.png", "nsp", _FRAME, _FRAME),
    "crowds_zara03": MapChoice("eth_ucy/maps_nsp/zara1/oracle.png", "nsp", None, _FRAME),
    "students001": MapChoice("eth_ucy/maps_nsp/univ/oracle.png", "nsp", None, _FRAME),
    "students003": MapChoice("eth_ucy/maps_nsp/univ/oracle.png", "nsp", None, _FRAME),
    "uni_examples": MapChoice("eth_ucy/maps_nsp/univ/oracle.png", "nsp", None, _FRAME),
}


def luna_walkable(path: Path) -> BoolArray:
    """Project-Luna map (``seg.png`` / ``segmentation.jpg``): dark (< 128) = walkable.

    Luna's eth/hotel/univ maps have soft (anti-aliased) edges; the mid-grey
    threshold puts the boundary where the drawn edge is.
    """
    g = read_gray(path)
    out: BoolArray = g < 128
    return out


def nsp_walkable(path: Path) -> BoolArray:
    """NSP ``oracle.png``: 1 = walkable."""
    g = read_gray(path)
    out: BoolArray = g == 1
    return out


def load_map(choice: MapChoice, root: Path, dataset: str = "maps") -> BoolArray:
    """The aligned (H, W) walkable mask of a :class:`MapChoice`."""
    p = require(root / choice.path, dataset)
    m = luna_walkable(p) if choice.kind == "luna" else nsp_walkable(p)
    if choice.crop is not None:
        m = m[: choice.crop[0], : choice.crop[1]]
    if m.shape != choice.size:
        raise DatasetError(
            f"map {p} has shape {m.shape}, expected the video frame {choice.size} (rows, cols)"
        )
    return m


def ethucy_scene(
    name: str, root: Path, *, homography: FloatArray, fps: float, length: int
) -> tuple[Scene, str]:
    """The scene of an ETH/UCY recording: its fixed map (:data:`ETHUCY_MAPS`) + calibration."""
    choice = ETHUCY_MAPS[name]
    mask = load_map(choice, root)
    scene = Scene.from_walkable(
        np.asarray(mask), homography=homography, fps=fps, length=length, name=name
    )
    how = f"{choice.path} ({'black' if choice.kind == 'luna' else '1'} = walkable"
    how += f", top-left {choice.crop[1]}x{choice.crop[0]} crop)" if choice.crop else ")"
    return scene, how


def walkable_from_tracks(
    pixels: FloatArray, shape: tuple[int, int], *, radius: int, close: int | None = None
) -> BoolArray:
    """A walkable mask from where people were seen (for scenes without a map).

    The rule (documented in docs/datasets.md): pixels within ``radius`` of an
    observed position, then a morphological closing with a disk of ``close``
    pixels (default ``2 * radius``) to bridge gaps between nearby paths, then
    holes of at most ``(4 radius)^2`` pixels filled.

    Args:
        pixels: (N, 2) observed pixel ``(col, row)`` positions.
        shape: (height, width) of the frame.
        radius: Dilation radius in pixels.
        close: Closing radius in pixels.
    """
    from scipy import ndimage

    h, w = shape
    occ = np.zeros(shape, dtype=bool)
    col = np.rint(pixels[:, 0]).astype(np.int64)
    row = np.rint(pixels[:, 1]).astype(np.int64)
    ok = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    occ[row[ok], col[ok]] = True
    c = 2 * radius if close is None else close
    # dilation by radius + c, then erosion by c (= closing of the radius
    # dilation), both as exact Euclidean disks via distance transforms; the
    # frame border does not erode (edt measures distance to False pixels only)
    grown = np.asarray(ndimage.distance_transform_edt(~occ) <= radius + c)
    closed = np.asarray(ndimage.distance_transform_edt(grown) > c) if c > 0 else grown
    # fill small holes only (noise between paths), keep real obstacles such
    # as GCS's information booth
    holes = np.asarray(ndimage.binary_fill_holes(closed)) & ~closed
    lab, n = ndimage.label(holes)
    if n:
        area = np.bincount(lab.ravel())
        small = area <= (4 * radius) ** 2
        small[0] = False
        closed = closed | small[lab]
    return closed
