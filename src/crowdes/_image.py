"""The package's one image reader (Pillow) and colour-table decoder.

:mod:`crowdes.scene` re-exports :func:`read_image` and :func:`read_image_size`;
every module that reads a picture (scene maps, region masks, dataset maps)
goes through them, so a missing, unreadable or oversized file is always a
:class:`~crowdes.errors.DataFormatError` naming the file.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from crowdes._types import BoolArray
from crowdes.errors import DataFormatError

__all__ = ["decode_colours", "read_image", "read_image_size"]


def decode_colours(
    rgb: np.ndarray[Any, np.dtype[np.uint8]], palette: Mapping[int, tuple[int, int, int]]
) -> tuple[np.ndarray[Any, np.dtype[np.uint8]], BoolArray]:
    """(H, W, 3) colours -> (H, W) ids of ``palette`` and (H, W) "is a palette colour".

    Args:
        rgb: (H, W, 3) uint8 colours.
        palette: id (0..255) -> its (r, g, b) colour.

    Returns:
        ``(ids, ok)``: uint8 ids (arbitrary where ``ok`` is False) and the bool mask.

    >>> ids, ok = decode_colours(np.array([[[0, 0, 0], [9, 9, 9]]], dtype=np.uint8), {3: (0, 0, 0)})
    >>> ids[ok].tolist(), ok.tolist()
    ([3], [[True, False]])
    """
    codes = (rgb[..., 0].astype(np.int64) << 16) | (rgb[..., 1].astype(np.int64) << 8) | rgb[..., 2]
    keys = np.array([(r << 16) | (g << 8) | b for r, g, b in palette.values()], dtype=np.int64)
    vals = np.array(list(palette), dtype=np.uint8)
    order = np.argsort(keys)
    keys, vals = keys[order], vals[order]
    idx = np.clip(np.searchsorted(keys, codes), 0, keys.size - 1)
    ok: BoolArray = keys[idx] == codes
    ids: np.ndarray[Any, np.dtype[np.uint8]] = vals[idx]
    return ids, ok


def read_image(
    path: str | Path, *, mode: str = "RGB", modes: Iterable[str] | None = None
) -> np.ndarray[Any, np.dtype[np.uint8]]:
    """Read an image file as a uint8 array: the package's one image reader.

    Args:
        path: Image file (any format Pillow reads: PNG, JPEG...).
        mode: Pillow mode to convert to: ``"RGB"`` -> (H, W, 3), ``"L"``
            (luma) -> (H, W). An alpha channel is dropped.
        modes: Source modes accepted (``None`` = any Pillow can convert);
            others are an error naming the mode.

    Returns:
        (H, W, 3) or (H, W) uint8 pixels, row 0 at the top.

    Raises:
        DataFormatError: missing file, not an image, truncated, an image over
            Pillow's decompression-bomb limit, or a mode outside ``modes``
            (names the file).
    """
    from PIL import Image, UnidentifiedImageError

    p = Path(path)
    try:
        with Image.open(p) as im:
            im.load()
            if modes is not None and im.mode not in tuple(modes):
                raise DataFormatError(f"unsupported image mode {im.mode!r}", path=p)
            arr: np.ndarray[Any, np.dtype[np.uint8]] = np.asarray(im.convert(mode), dtype=np.uint8)
    except FileNotFoundError:
        raise DataFormatError("image file not found", path=p) from None
    except Image.DecompressionBombError as exc:
        raise DataFormatError(f"image too large to read safely: {exc}", path=p) from None
    except (OSError, UnidentifiedImageError, ValueError) as exc:
        if isinstance(exc, DataFormatError):
            raise
        raise DataFormatError(f"cannot read image: {exc}", path=p) from None
    return arr


def read_image_size(path: str | Path) -> tuple[int, int]:
    """(height, width) in pixels of an image file, read from its header only.

    Raises:
        DataFormatError: missing file or not an image (names the file).
    """
    from PIL import Image, UnidentifiedImageError

    p = Path(path)
    try:
        with Image.open(p) as im:
            w, h = im.size
    except FileNotFoundError:
        raise DataFormatError("image file not found", path=p) from None
    except (OSError, UnidentifiedImageError) as exc:
        raise DataFormatError(f"cannot read image: {exc}", path=p) from None
    return int(h), int(w)
