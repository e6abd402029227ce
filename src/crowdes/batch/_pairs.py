"""``EvaluationPair`` (one generated-vs-reference comparison) and the JSON-lines pair file."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from pydantic import ConfigDict, Field, field_validator, model_validator

from crowdes._limits import FPS_RANGE
from crowdes._model import Integer, Number, Record
from crowdes.batch._spec import json_lines
from crowdes.errors import DataFormatError, FieldValidationError, ValidationError
from crowdes.scenes import available

__all__ = ["EvaluationPair", "read_pair_tracks", "read_pairs"]

MAX_GRID = 1000


class EvaluationPair(Record):
    """One comparison of :func:`~crowdes.batch.evaluate_many` (frozen); the keys of one line of a pair file.

    Attributes:
        generated: Generated track file (any format of ``crowdes.io``; its metadata gives fps and coordinates).
        reference: Reference track file, or ``None`` with ``recording``.
        recording: A dataset recording name (``crowdes.datasets.load``: ``seq_eth``, ``hyang_8``...) as the
            reference instead of a file; its scene is the default ``scene``.
        data_dir: Dataset root for ``recording`` (default ``$CROWDES_DATA``).
        scene: A built-in scene name or a ``scene.json`` (quadrats over its image), as ``crowdes evaluate --scene``.
        extent: ``[xmin, xmax, ymin, ymax]`` world metres instead of a scene, as ``--extent``.
        fps: Frame rate of a reference file that records none (``--fps``).
        generated_fps: Frame rate of a generated file that records none (default: the reference's).
        length: Seconds compared (default: the scene.json's length, else the reference's).
        grid: Quadrats per side (1..1000, default 10).
        name: The row's name in the table (default: the generated file's stem).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    generated: str = Field(min_length=1)
    reference: str | None = None
    recording: str | None = None
    data_dir: str | None = None
    scene: str | None = None
    extent: tuple[Number, Number, Number, Number] | None = None
    fps: Number | None = Field(default=None, ge=FPS_RANGE[0], le=FPS_RANGE[1])
    generated_fps: Number | None = Field(default=None, ge=FPS_RANGE[0], le=FPS_RANGE[1])
    length: Number | None = Field(default=None, gt=0.0)
    grid: Integer = Field(default=10, ge=1, le=MAX_GRID)
    name: str | None = None

    @field_validator("generated", "reference")
    @classmethod
    def _exists(cls, v: str | None) -> str | None:
        if v is not None and not Path(v).is_file():
            raise ValueError(f"no such track file {v!r}")
        return v

    @field_validator("extent")
    @classmethod
    def _extent(cls, v: tuple[float, float, float, float] | None) -> tuple[float, float, float, float] | None:
        if v is not None:
            xmin, xmax, ymin, ymax = v
            if not all(math.isfinite(a) for a in v) or not (xmax > xmin and ymax > ymin):
                raise ValueError("must be [xmin, xmax, ymin, ymax] metres, finite, with xmax > xmin and ymax > ymin")
        return v

    @field_validator("scene")
    @classmethod
    def _scene(cls, v: str | None) -> str | None:
        if v is not None and v not in available() and not Path(v).is_file():
            raise ValueError(f"not a scene.json file and not a built-in scene ({', '.join(available())})")
        return v

    @model_validator(mode="after")
    def _check(self) -> EvaluationPair:
        if (self.reference is None) == (self.recording is None):
            raise ValueError("give exactly one of 'reference' (a track file) and 'recording' (a dataset recording)")
        if self.scene is not None and self.extent is not None:
            raise ValueError("give 'scene' or 'extent', not both")
        if self.scene is None and self.extent is None and self.recording is None:
            raise ValueError("give 'scene' (a built-in name or scene.json) or 'extent' for the quadrats")
        if self.name is None:
            object.__setattr__(self, "name", Path(self.generated).name.split(".")[0])
        return self

    def to_json_dict(self) -> dict[str, Any]:
        """The pair as one JSON object (the fields that are set)."""
        out: dict[str, Any] = self.model_dump(mode="json", exclude_none=True)
        return out


def read_pairs(path: str | Path, *, defaults: dict[str, Any] | None = None) -> list[EvaluationPair]:
    """Read a JSON-lines pair file: one :class:`EvaluationPair` object per line (blank and ``#`` lines skipped).

    Args:
        path: The file; relative paths in it are taken relative to its folder.
        defaults: Fields for the lines that do not set them (the CLI's ``--scene``, ``--extent``, ``--grid``).

    Raises:
        DataFormatError: naming the file, the line and the field.
    """
    p = Path(path)
    pairs: list[EvaluationPair] = []
    for i, obj in json_lines(p, "pair", "EvaluationPair"):
        for key in ("generated", "reference", "scene", "data_dir"):
            v = obj.get(key)
            if isinstance(v, str) and not Path(v).is_absolute() and (p.parent / v).exists() and v not in available():
                obj[key] = str(p.parent / v)
        for k, v in (defaults or {}).items():  # a line's own scene or extent wins over both defaults
            if v is not None and k not in obj and not (k in ("scene", "extent") and ("scene" in obj or "extent" in obj)):
                obj[k] = v
        try:
            pairs.append(EvaluationPair(**obj))
        except FieldValidationError as exc:
            errs: list[Any] = list(exc.errors())
            e: dict[str, Any] = dict(errs[0]) if errs else {}
            loc = ".".join(str(x) for x in e.get("loc", ())) or None
            msg = str(e.get("msg", exc))
            if e.get("type") == "extra_forbidden":
                msg = f"unknown key (the keys are: {', '.join(EvaluationPair.model_fields)})"
            val = e.get("input")
            raise DataFormatError(msg, path=p, line=i, field=loc,
                                  value=None if isinstance(val, (dict, list)) else val) from None
    if not pairs:
        raise DataFormatError("no pairs (every line is blank or a comment)", path=p)
    names = [q.name for q in pairs]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise ValidationError(f"{p}: two pairs are named {dup!r}; give them distinct 'name's")
    return pairs


def read_pair_tracks(pair: EvaluationPair) -> tuple[Any, Any, Any, int | None]:
    """(generated at the reference's rate, reference, scene or None, frames compared or None) of a pair.

    Files are read as their metadata says; ``fps`` / ``generated_fps`` only choose for files without
    metadata and are an error when they contradict a file (as ``crowdes evaluate``).
    """
    import crowdes.datasets as datasets
    import crowdes.scenes as scenes
    from crowdes.io import read_metadata, read_tracks
    from crowdes.scene import Scene

    scene = None
    if pair.recording is not None:
        rec = datasets.load(pair.recording, pair.data_dir)
        ref = rec.tracks
        if pair.scene is None and pair.extent is None:
            scene = rec.scene
    else:
        assert pair.reference is not None
        ref = read_tracks(pair.reference, fps=pair.fps)
    gen_fps = pair.generated_fps
    if gen_fps is None and read_metadata(pair.generated) is None:
        gen_fps = ref.fps
    gen = read_tracks(pair.generated, fps=gen_fps)
    if pair.scene is not None:
        scene = (scenes.load(pair.scene, fps=ref.fps) if pair.scene in scenes.available()
                 and not Path(pair.scene).is_file() else Scene.from_json(pair.scene))
    if gen.fps != ref.fps:
        gen = gen.resample(ref.fps)
    length = None if pair.length is None else max(1, round(pair.length * ref.fps))
    return gen, ref, scene, length
