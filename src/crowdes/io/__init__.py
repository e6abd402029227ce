"""Track and agent-parameter files (layer 2): one dispatch table by suffix or ``fmt=`` name.

* :func:`write_tracks` / :func:`read_tracks` / :func:`read_metadata` -- a :class:`CrowdScenario`
  to and from every format of :data:`FORMATS` (``CrowdScenario.save`` / ``load`` call these).
* :class:`TrackMetadata` -- frame rate, coordinate kind, units, scene, crowdes version, source:
  recorded by every writer, used by every reader; a reader's flag that contradicts it is a
  :class:`~crowdes.errors.DataFormatError`.
* :func:`save_params` / :func:`load_params` -- lists of :class:`~crowdes.params.AgentParams` as
  ``.json`` or ``.parquet``.

See docs/io.md for each format, with a round-trip example.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from crowdes.errors import DataFormatError, ValidationError
from crowdes.io._metadata import SIDECAR_SUFFIX, TrackMetadata, metadata_of, sidecar_path
from crowdes.io._params import as_param_list, read_params_json, write_params_json
from crowdes.params import AgentParams
from crowdes.scenario import CrowdScenario

__all__ = ["FORMATS", "SIDECAR_SUFFIX", "Format", "TrackMetadata", "format_of", "load_params", "read_metadata",
           "read_tracks", "save_params", "sidecar_path", "write_tracks"]


@dataclass(frozen=True)
class Format:
    """One track format: its ``fmt=`` name, the suffixes that select it, and its private module."""

    name: str
    suffixes: tuple[str, ...]
    module: str
    description: str

    def impl(self, template: str) -> Callable[..., Any]:
        """The module's function ``template.format(self.name)`` (``read_{}``, ``write_{}``, ``read_{}_metadata``)."""
        fn: Callable[..., Any] = getattr(importlib.import_module(self.module), template.format(self.name))
        return fn


# the dispatch table: name -> Format (longest suffix wins: ".ethucy.txt" before ".txt")
FORMATS: dict[str, Format] = {f.name: f for f in (
    Format("csv", (".csv", ".csv.gz"), "crowdes.io._csv",
           "benchmark CSV (scene, agent_id, agent_type, frame, x, y) + sidecar PATH.meta.json"),
    Format("parquet", (".parquet", ".pq"), "crowdes.io._parquet",
           "Parquet (pyarrow): tracks + param_* columns + metadata in the schema"),
    Format("jupedsim", (".sqlite", ".sqlite3", ".db"), "crowdes.io._jupedsim",
           "JuPedSim SQLite trajectory database, version 2 (PedPy reads it)"),
    Format("pedpy", (".txt",), "crowdes.io._text", "PedPy text: id frame x y, '#' framerate and unit lines"),
    Format("ethucy", (".ethucy.txt",), "crowdes.io._text", "ETH/UCY (Social-GAN) text: frame id x y, tab separated"),
)}


def format_of(path: str | Path, fmt: str | None = None) -> Format:
    """The :class:`Format` named by ``fmt``, else the one the file name's suffix selects."""
    if fmt is not None:
        if fmt not in FORMATS:
            raise ValidationError(f"unknown track format {fmt!r} (known: {', '.join(FORMATS)})")
        return FORMATS[fmt]
    name = Path(path).name.lower()
    best = max(((s, f) for f in FORMATS.values() for s in f.suffixes if name.endswith(s)),
               key=lambda sf: len(sf[0]), default=None)
    if best is None:
        known = ", ".join(s for f in FORMATS.values() for s in f.suffixes)
        raise ValidationError(f"{path}: cannot tell the track format from the file name (known suffixes: "
                              f"{known}); pass fmt= (--format)")
    return best[1]


def write_tracks(tracks: CrowdScenario, path: str | Path, *, fmt: str | None = None,
                 metadata: TrackMetadata | None = None, **kw: Any) -> Path:
    """Write ``tracks`` (and their params and metadata) to ``path`` in the format of its suffix or ``fmt``.

    Args:
        tracks: The scenario.
        path: Output file; the format comes from its suffix (see :data:`FORMATS`) unless ``fmt``.
        fmt: A format name of :data:`FORMATS`.
        metadata: What to record (default: derived from ``tracks``, ``source=None``); its
            ``fps``/``coords`` must agree with ``tracks``.
        **kw: Format options (``walkable=`` for ``jupedsim``).

    Returns:
        The path written.
    """
    if not isinstance(tracks, CrowdScenario):
        raise ValidationError(f"tracks must be a CrowdScenario, got {type(tracks).__name__}")
    f = format_of(path, fmt)
    meta = metadata_of(tracks, metadata)
    p = Path(path)
    f.impl("write_{}")(tracks, p, meta, **kw)
    return p


def read_tracks(path: str | Path, *, fmt: str | None = None, fps: float | None = None,
                coords: str | None = None, **kw: Any) -> CrowdScenario:
    """Read a track file into a :class:`CrowdScenario`, using the metadata the file records.

    Args:
        path: Track file; the format comes from its suffix unless ``fmt``.
        fmt: A format name of :data:`FORMATS`.
        fps: Frame rate; required when the file records none; must agree with the file's otherwise.
        coords: ``"world"`` / ``"pixel"``; must agree with the file's metadata; without metadata
            the default is ``"world"`` (with a one-line warning where the format leaves it open).

    Raises:
        DataFormatError: a malformed file, or a flag contradicting its metadata (naming the file,
            the key and both values).
    """
    p = Path(path)
    f = format_of(p, fmt)
    if not p.is_file():
        raise DataFormatError("no such file" if not p.exists() else "not a file", path=p)
    sc: CrowdScenario = f.impl("read_{}")(p, fps=fps, coords=coords, **kw)
    return sc


def read_metadata(path: str | Path, *, fmt: str | None = None) -> TrackMetadata | None:
    """The metadata a track file records (None when it records none, e.g. a plain CSV)."""
    p = Path(path)
    f = format_of(p, fmt)
    if not p.is_file():
        raise DataFormatError("no such file" if not p.exists() else "not a file", path=p)
    meta: TrackMetadata | None = f.impl("read_{}_metadata")(p)
    return meta


def save_params(params: Mapping[int, AgentParams] | Sequence[AgentParams] | Iterable[AgentParams],
                path: str | Path) -> Path:
    """Write agent parameters to ``.json`` (``{"format": "crowdes-agents", "version": 1, "agents": [...]}``)
    or ``.parquet`` (one row per agent); a mapping's keys fill a missing ``agent_id``. Exact round trip."""
    items = as_param_list(params)
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".json":
        write_params_json(items, p)
    elif suffix == ".parquet":
        importlib.import_module("crowdes.io._parquet").write_params_parquet(items, p)
    else:
        raise ValidationError(f"{p}: agent parameters are written as .json or .parquet, not {suffix or 'no suffix'!r}")
    return p


def load_params(path: str | Path) -> list[AgentParams]:
    """Read the agents of :func:`save_params` (.json or .parquet); errors name the file and the field."""
    p = Path(path)
    suffix = p.suffix.lower()
    if not p.is_file():
        raise DataFormatError("no such file" if not p.exists() else "not a file", path=p)
    if suffix == ".json":
        return read_params_json(p)
    if suffix == ".parquet":
        out: list[AgentParams] = importlib.import_module("crowdes.io._parquet").read_params_parquet(p)
        return out
    raise ValidationError(f"{p}: agent parameters are read from .json or .parquet, not {suffix or 'no suffix'!r}")
