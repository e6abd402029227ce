"""``TrackMetadata``: what a track file says about itself, and how a reader reconciles it with its flags."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Any, Literal

from pydantic import ConfigDict, Field, field_validator, model_validator

from crowdes._model import Number, Record
from crowdes._version import __version__
from crowdes.errors import DataFormatError, FieldValidationError, ValidationError
from crowdes.scenario import CrowdScenario

__all__ = ["SIDECAR_SUFFIX", "TrackMetadata", "metadata_of", "reconcile", "sidecar_path"]

SIDECAR_SUFFIX = ".meta.json"
"""A CSV ``PATH`` keeps its metadata in ``PATH.meta.json`` (e.g. ``crowd.csv.meta.json``)."""
_UNITS = {"world": "m", "pixel": "px"}


class TrackMetadata(Record):
    """What a track file records about its tracks (frozen).

    Attributes:
        coords: ``"world"`` (x, y in metres) or ``"pixel"`` (image column, row).
        fps: Frame rate, frames per second (> 0).
        units: ``"m"`` or ``"px"``; default from ``coords`` (and it must agree with it).
        scene: The scene's name, if any.
        crowdes_version: The crowdes version that wrote the file.
        source: What wrote it (``"crowdes generate"``, ``"crowdes data export"``, ...), if known.

    Example:
        >>> TrackMetadata(coords="pixel", fps=25).units
        'px'
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    coords: Literal["world", "pixel"] = Field(description="World metres or image pixels (col, row).")
    fps: Number = Field(gt=0.0, description="Frame rate, frames per second (finite, > 0).")
    units: Literal["m", "px"] | None = Field(default=None, description="'m' (world) or 'px' (pixel).")
    scene: str | None = Field(default=None, description="The scene's name.")
    crowdes_version: str = Field(default=__version__, description="Version of crowdes that wrote the file.")
    source: str | None = Field(default=None, description="What wrote the file.")

    @field_validator("fps")
    @classmethod
    def _finite(cls, v: float) -> float:
        if not math.isfinite(v):
            raise ValueError(f"must be finite, got {v!r}")
        return v

    @model_validator(mode="after")
    def _units(self) -> TrackMetadata:
        want = _UNITS[self.coords]
        if self.units is None:
            object.__setattr__(self, "units", want)
        elif self.units != want:
            raise ValueError(f"units {self.units!r} do not match coords {self.coords!r} (expected {want!r})")
        return self

    def to_json_dict(self) -> dict[str, Any]:
        """The metadata as the JSON object of a sidecar / schema entry (with format and version)."""
        return {"format": "crowdes-tracks", "version": 1, **self.model_dump(mode="json")}

    @classmethod
    def from_json_dict(cls, obj: Any, *, path: str | Path) -> TrackMetadata:
        """Parse :meth:`to_json_dict`'s object; DataFormatError naming ``path`` and the key if it is wrong."""
        if not isinstance(obj, dict):
            raise DataFormatError(f"metadata must be a JSON object, got {type(obj).__name__}", path=path)
        fmt, ver = obj.get("format"), obj.get("version")
        if fmt != "crowdes-tracks":
            raise DataFormatError(f"not crowdes track metadata (format {fmt!r}, expected 'crowdes-tracks')",
                                  path=path, field="format")
        if ver != 1:
            raise DataFormatError(f"unsupported metadata version {ver!r} (this crowdes reads version 1)",
                                  path=path, field="version")
        body = {k: v for k, v in obj.items() if k not in ("format", "version", "agents", "agent_types")}
        try:
            return cls.model_validate(body)
        except FieldValidationError as exc:
            d = exc.errors(include_url=False)[0]
            key = ".".join(str(x) for x in d["loc"]) or None
            raise DataFormatError(f"invalid metadata: {exc}", path=path, field=key) from None


def check_fps(fps: Any) -> float:
    """``fps`` as a positive finite float; ValidationError otherwise."""
    if isinstance(fps, bool) or (not isinstance(fps, (int, float)) and not hasattr(fps, "__float__")):
        raise ValidationError(f"fps must be a positive number of frames per second, got {fps!r}")
    f = float(fps)
    if not (math.isfinite(f) and f > 0):
        raise ValidationError(f"fps must be a positive number of frames per second, got {fps!r}")
    return f


def sidecar_path(path: str | Path) -> Path:
    """``PATH.meta.json``: where a CSV's metadata lives."""
    p = Path(path)
    return p.with_name(p.name + SIDECAR_SUFFIX)


def read_sidecar(path: str | Path) -> dict[str, Any] | None:
    """The parsed sidecar JSON of ``path`` (None when there is none); DataFormatError if unreadable."""
    side = sidecar_path(path)
    if not side.is_file():
        return None
    try:
        obj = json.loads(side.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataFormatError(f"unreadable metadata sidecar: {exc}", path=side) from None
    TrackMetadata.from_json_dict(obj, path=side)  # validates
    return dict(obj)


def metadata_of(sc: CrowdScenario, metadata: TrackMetadata | None, *, source: str | None = None) -> TrackMetadata:
    """The metadata to write for ``sc``: derived from it, or ``metadata`` checked against it."""
    if metadata is None:
        return TrackMetadata(coords=sc.coords, fps=sc.fps, scene=sc.scene, source=source)
    if not isinstance(metadata, TrackMetadata):
        raise ValidationError(f"metadata must be a crowdes.io.TrackMetadata, got {type(metadata).__name__}")
    if metadata.coords != sc.coords:
        raise ValidationError(f"metadata says coords={metadata.coords!r} but the tracks are {sc.coords!r}")
    if not math.isclose(metadata.fps, sc.fps, rel_tol=1e-9):
        raise ValidationError(f"metadata says fps={metadata.fps:g} but the tracks are at {sc.fps:g} fps")
    return metadata


def reconcile(
    meta: TrackMetadata | None, *, path: str | Path, fps: float | None, coords: str | None,
    default_fps: float | None = None, default_coords: str | None = None,
) -> tuple[float, Literal["world", "pixel"]]:
    """The (fps, coords) a reader uses: the file's metadata, the flags, or the documented defaults.

    A flag that contradicts the file's metadata is a DataFormatError naming the file, the key and
    both values. Without metadata, ``fps`` is required (unless the format has its own,
    ``default_fps``) and coords default to ``default_coords`` or ``"world"`` with a warning.
    """
    if coords is not None and coords not in ("world", "pixel"):
        raise ValidationError(f"coords must be 'world' or 'pixel', got {coords!r}")
    if fps is not None:
        fps = check_fps(fps)
    if meta is not None:
        if fps is not None and not math.isclose(fps, meta.fps, rel_tol=1e-9):
            raise DataFormatError(f"fps={fps:g} contradicts the file's metadata (fps {meta.fps:g})",
                                  path=path, field="fps", value=fps)
        if coords is not None and coords != meta.coords:
            raise DataFormatError(f"coords={coords!r} contradicts the file's metadata (coords {meta.coords!r})",
                                  path=path, field="coords", value=coords)
        return meta.fps, meta.coords
    use_fps = fps if fps is not None else default_fps
    if use_fps is None:
        raise DataFormatError("the file records no frame rate (no metadata): pass fps= (--fps N)", path=path,
                              field="fps")
    if coords is None:
        if default_coords is None:
            warnings.warn(f"{path}: no metadata; reading x, y as world metres (pass coords='pixel' / "
                          "--coords pixel for image pixels)", UserWarning, stacklevel=3)
        coords = default_coords or "world"
    return use_fps, coords  # type: ignore[return-value]
