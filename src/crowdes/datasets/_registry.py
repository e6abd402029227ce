"""Recording names -> readers, with a per-process cache (recordings are immutable)."""

from __future__ import annotations

import functools
import re
from collections.abc import Callable
from pathlib import Path

from crowdes.datasets._common import Recording, resolve_data_dir
from crowdes.datasets._ethucy import ETH_RECORDINGS, ETH_UCY, UCY_RECORDINGS, load_eth, load_ucy
from crowdes.errors import DatasetError

__all__ = ["available", "known_names", "load"]

_FIXED: dict[str, Callable[[str, Path], Recording]] = {
    **{n: load_eth for n in ETH_RECORDINGS},
    **{n: load_ucy for n in UCY_RECORDINGS},
}

_DYNAMIC: list[tuple[re.Pattern[str], Callable[[str, Path], Recording], str]] = []


def register_pattern(pattern: str, loader: Callable[[str, Path], Recording], example: str) -> None:
    """Register a reader for every name matching ``pattern`` (SDD videos, Edinburgh days)."""
    _DYNAMIC.append((re.compile(pattern), loader, example))


_DISCOVER: list[Callable[[Path], list[str]]] = []


def register_discovery(fn: Callable[[Path], list[str]]) -> None:
    """Register a function listing the recordings of a dataset present under a root."""
    _DISCOVER.append(fn)


def known_names() -> tuple[str, ...]:
    """Fixed recording names (ETH/UCY and single-recording datasets)."""
    return tuple(_FIXED)


def register_fixed(name: str, loader: Callable[[str, Path], Recording]) -> None:
    """Register a reader for one fixed recording name."""
    _FIXED[name] = loader


def _loader_for(name: str) -> Callable[[str, Path], Recording]:
    if name in _FIXED:
        return _FIXED[name]
    for pat, loader, _ in _DYNAMIC:
        if pat.fullmatch(name):
            return loader
    examples = ", ".join([*ETH_UCY, *(ex for _, _, ex in _DYNAMIC), *(n for n in _FIXED if n not in ETH_UCY)])
    raise DatasetError(f"unknown recording {name!r}; known: {examples}")


@functools.lru_cache(maxsize=64)
def _load_cached(name: str, root: str) -> Recording:
    return _loader_for(name)(name, Path(root))


def load(name: str, data_dir: str | Path | None = None) -> Recording:
    """Read one recording: its scene (maps, calibration) and tracks (world metres, native fps).

    Args:
        name: Recording name: ``seq_eth``, ``seq_hotel``, ``crowds_zara01``..``03``,
            ``students001``, ``students003``, ``uni_examples``, an SDD video
            ``<scene>_<n>`` (e.g. ``hyang_8``), ``gcs``, or ``edin_<day>``.
        data_dir: Dataset root (holding ``eth_ucy/``, ``sdd/``, ``gcs/``,
            ``edinburgh/``); default ``$CROWDES_DATA``.

    Returns:
        The :class:`Recording` (cached per process: the same object for the same
        name and root).

    Raises:
        DatasetError: unknown name, or a missing file (the message names the
            expected path and where to download the dataset).
        DataFormatError: a malformed file (names the file and line).
    """
    loader = _loader_for(name)
    del loader
    root = resolve_data_dir(data_dir)
    return _load_cached(name, str(root))


def available(data_dir: str | Path | None = None) -> tuple[str, ...]:
    """Names of the recordings whose files are present under the data root."""
    root = resolve_data_dir(data_dir)
    out: list[str] = []
    for n in ETH_UCY:
        if n in ETH_RECORDINGS:
            ok = (root / "eth_ucy" / "ETH" / ETH_RECORDINGS[n][0] / "obsmat.txt").exists()
        else:
            ok = (root / "eth_ucy" / "UCY" / UCY_RECORDINGS[n][0] / "annotation.vsp").exists()
        if ok:
            out.append(n)
    for fn in _DISCOVER:
        out.extend(fn(root))
    return tuple(out)
