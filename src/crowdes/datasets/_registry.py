"""Recording names -> readers, with a per-process cache (recordings are immutable)."""

from __future__ import annotations

import functools
import re
from collections.abc import Callable
from pathlib import Path

from crowdes.datasets._common import Recording, resolve_data_dir
from crowdes.datasets._edinburgh import edin_days, load_edinburgh
from crowdes.datasets._ethucy import ETH_RECORDINGS, ETH_UCY, UCY_RECORDINGS, load_eth, load_ucy
from crowdes.datasets._gcs import load_gcs
from crowdes.datasets._sdd import load_sdd, sdd_present
from crowdes.errors import DatasetError

__all__ = ["available", "load"]

_FIXED: dict[str, Callable[[str, Path], Recording]] = {
    **{n: load_eth for n in ETH_RECORDINGS},
    **{n: load_ucy for n in UCY_RECORDINGS},
    "gcs": load_gcs,
}

_DYNAMIC: list[tuple[re.Pattern[str], Callable[[str, Path], Recording], str]] = [
    (re.compile(r"edin_[A-Za-z0-9]+"), load_edinburgh, "edin_<day> (e.g. edin_01Jul)"),
    (re.compile(r"(bookstore|coupa|deathCircle|gates|hyang|little|nexus|quad)_\d+"), load_sdd,
     "<sdd scene>_<video> (e.g. hyang_8)"),
]




_DISCOVER: list[Callable[[Path], list[str]]] = [
    sdd_present,
    lambda root: ["gcs"] if (root / "gcs" / "Annotation").is_dir() else [],
    edin_days,
]








def _loader_for(name: str) -> Callable[[str, Path], Recording]:
    if name in _FIXED:
        return _FIXED[name]
    for pat, loader, _ in _DYNAMIC:
        if pat.fullmatch(name):
            return loader
    examples = ", ".join([*ETH_UCY, *(n for n in _FIXED if n not in ETH_UCY), *(ex for _, _, ex in _DYNAMIC)])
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
    _loader_for(name)  # unknown names fail before the data dir is checked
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
