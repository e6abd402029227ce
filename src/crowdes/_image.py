"""The package's one image reader (Pillow) and colour-table decoder.

:mod:`crowdes.scene` re-exports :func:`read_image` and :func:`read_image_size`;
every module that reads a picture (scene maps, region masks, dataset maps)
goes through them, so a missing, unreadable or oversized file is always a
:class:`~crowdes.errors.DataFormatError` naming the file.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from crowdes._limits import LimitError, check_memory, limit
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
            the pixel limit (100 Mpx by default, ``CROWDES_MAX_IMAGE_PIXELS``;
            checked from the header, before decoding) or the memory limit, or a
            mode outside ``modes`` (names the file).
    """
    from PIL import UnidentifiedImageError

    p = Path(path)
    try:
        with _open(p) as im:
            _check_pixels(p, *im.size)
            im.load()
            if modes is not None and im.mode not in tuple(modes):
                raise DataFormatError(f"unsupported image mode {im.mode!r}", path=p)
            arr: np.ndarray[Any, np.dtype[np.uint8]] = np.asarray(im.convert(mode), dtype=np.uint8)
    except FileNotFoundError:
        raise DataFormatError("image file not found", path=p) from None
    except (OSError, UnidentifiedImageError, ValueError) as exc:
        if isinstance(exc, DataFormatError):
            raise
        raise DataFormatError(f"cannot read image: {exc}", path=p) from None
    return arr


# bytes per pixel while a map is read and decoded (RGB, the int64 colour codes, class ids, masks)
_BYTES_PER_PIXEL = 32


def _check_pixels(p: Path, width: int, height: int) -> None:
    n = int(width) * int(height)
    top = limit("max_image_pixels")
    if n > top:
        raise DataFormatError(
            f"image is {width} x {height} = {n:,} pixels, over the limit of {int(top):,} pixels "
            "(raise it with CROWDES_MAX_IMAGE_PIXELS)", path=p,
        )
    try:
        check_memory(n * _BYTES_PER_PIXEL, f"reading a {width} x {height} image")
    except LimitError as exc:
        raise DataFormatError(str(exc), path=p) from None


@contextmanager
def _open(p: Path) -> Iterator[Any]:
    """``PIL.Image.open``, Pillow's decompression-bomb error as a DataFormatError naming the file and the limits."""
    import warnings

    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)  # crowdes' own check follows
            im = Image.open(p)
    except Image.DecompressionBombError:
        pil = 2 * int(Image.MAX_IMAGE_PIXELS or 0)
        raise DataFormatError(
            f"image too large to read safely: over Pillow's decompression-bomb limit of {pil:,} pixels "
            f"(PIL.Image.MAX_IMAGE_PIXELS x 2) and crowdes' limit of {int(limit('max_image_pixels')):,} "
            "pixels (CROWDES_MAX_IMAGE_PIXELS)", path=p,
        ) from None
    with im:
        yield im


def read_image_size(path: str | Path) -> tuple[int, int]:
    """(height, width) in pixels of an image file, read from its header only.

    Raises:
        DataFormatError: missing file, not an image, or over the pixel limit (names the file).
    """
    from PIL import UnidentifiedImageError

    p = Path(path)
    try:
        with _open(p) as im:
            w, h = im.size
    except FileNotFoundError:
        raise DataFormatError("image file not found", path=p) from None
    except (OSError, UnidentifiedImageError) as exc:
        raise DataFormatError(f"cannot read image: {exc}", path=p) from None
    return int(h), int(w)
