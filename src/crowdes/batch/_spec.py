"""``GenerationSpec`` (one generation task), ``specs_from_grid`` and the JSON-lines spec file."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ConfigDict, Field, field_validator, model_validator

from crowdes._limits import FPS_RANGE, METERS_PER_PIXEL_RANGE
from crowdes._model import Integer, Number, Record
from crowdes.errors import DataFormatError, FieldValidationError, ValidationError
from crowdes.params import Controls
from crowdes.scene import Scene
from crowdes.scenes import available

__all__ = ["GenerationSpec", "json_lines", "read_specs", "specs_from_grid", "write_specs"]

_SAFE = re.compile(r"[^A-Za-z0-9._-]+")
_NAME = re.compile(r"^[A-Za-z0-9_-][A-Za-z0-9._-]{0,199}$")
MAX_DURATION_S = 86400.0
"""Longest ``duration`` of one spec (s): ``CrowdES.max_duration_s``' default, 24 h."""


def _label(text: str) -> str:
    """``text`` as a file-name-safe label (letters, digits, ``._-``)."""
    out = _SAFE.sub("-", text).strip("-.") or "scene"
    return out[:80]


class GenerationSpec(Record):
    """One generation task: the arguments of one ``CrowdES.generate`` call and its output's name (frozen).

    These are also the keys of one line of a JSON-lines spec file (:func:`read_specs`).

    Attributes:
        scene: A built-in scene name (``crowdes.scenes.available()``), the path of a colour-coded
            semantic or black/white walkable-mask PNG (it must exist), or a :class:`~crowdes.scene.Scene`
            (Python only).
        duration: Seconds of crowd to generate (> 0, at most 24 h).
        fps: Output frame rate (frames per second, default 5).
        seed: Seed of all randomness (>= 0, default 0).
        controls: :class:`~crowdes.params.Controls`, a dict of its fields or their JSON text (default none).
        model: ``"default"`` (the model shipped with the package) or a checkpoint directory.
        name: The output's name (letters, digits, ``._-``); default ``SCENE_seedS`` (plus ``_cHASH`` of
            the controls when there are any).
        meters_per_pixel: Scale of an image scene (m/px); for a built-in scene it overrides the scale.

    Example:
        >>> GenerationSpec(scene="campus", duration=30, seed=2).name
        'campus_seed2'
    """

    model_config = ConfigDict(frozen=True, extra="forbid", arbitrary_types_allowed=True)

    scene: str | Scene = Field(default="campus", description="Built-in name, image path or Scene.")
    duration: Number = Field(gt=0.0, le=MAX_DURATION_S, description="Seconds to generate.")
    fps: Number = Field(default=5.0, ge=FPS_RANGE[0], le=FPS_RANGE[1], description="Output frame rate.")
    seed: Integer = Field(default=0, ge=0, le=2**63 - 1, description="Seed of all randomness.")
    controls: Controls | None = Field(default=None, description="User controls.")
    model: str = Field(default="default", min_length=1, description="Model name or checkpoint directory.")
    name: str | None = Field(default=None, description="Output name; default from scene, seed and controls.")
    meters_per_pixel: Number | None = Field(default=None, ge=METERS_PER_PIXEL_RANGE[0],
                                            le=METERS_PER_PIXEL_RANGE[1], description="Scale (m/px).")

    @field_validator("duration", "fps", "meters_per_pixel")
    @classmethod
    def _finite(cls, v: float | None) -> float | None:
        if v is not None and not math.isfinite(v):
            raise ValueError(f"must be finite, got {v!r}")
        return v

    @field_validator("scene", mode="before")
    @classmethod
    def _scene(cls, v: Any) -> Any:
        if isinstance(v, Path):
            v = str(v)
        if isinstance(v, Scene):
            if v.walkable is None:
                raise ValueError("the Scene has no walkable/semantic map")
            return v
        if not isinstance(v, str):
            raise ValueError(f"expected a built-in scene name, an image path or a Scene, got {type(v).__name__}")
        if v in available() and not Path(v).exists():
            return v
        p = Path(v)
        if not p.exists():
            raise ValueError(f"no such scene file {v!r}, and not a built-in scene ({', '.join(available())})")
        if not p.is_file():
            raise ValueError(f"scene {v!r} is not a file")
        return v

    @field_validator("model")
    @classmethod
    def _model(cls, v: str) -> str:
        if v != "default" and not Path(v).is_dir():
            raise ValueError(f"no such checkpoint directory {v!r} (give 'default' or a directory written by "
                             "CrowdES.save_pretrained / crowdes train all)")
        return v

    @field_validator("controls", mode="before")
    @classmethod
    def _controls(cls, v: Any) -> Any:
        if isinstance(v, str):
            try:
                v = json.loads(v)
            except json.JSONDecodeError as exc:
                raise ValueError(f"controls: not valid JSON ({exc.msg})") from None
        if isinstance(v, dict) and not v:
            return None
        return v

    @model_validator(mode="after")
    def _default_name(self) -> GenerationSpec:
        if self.name is None:
            name = f"{self.scene_label}_seed{self.seed}"
            if self.controls is not None:
                name += f"_c{_digest(self.controls_json())[:8]}"
            object.__setattr__(self, "name", name)
        elif not _NAME.match(self.name):
            raise ValueError(f"name {self.name!r}: use 1..200 letters, digits, '.', '_' or '-' "
                             "(not starting with '.')")
        return self

    @property
    def scene_label(self) -> str:
        """The scene's name in the output's partition (``scene=LABEL``): built-in name or file stem."""
        if isinstance(self.scene, Scene):
            return _label(self.scene.name or "scene")
        if self.scene in available() and not Path(self.scene).exists():
            return self.scene
        return _label(Path(self.scene).name.split(".")[0])

    @property
    def output_name(self) -> str:
        """The output's path relative to the batch's folder: ``scene=LABEL/seed=S/NAME.parquet``."""
        return f"scene={self.scene_label}/seed={self.seed}/{self.name}.parquet"

    def controls_json(self) -> dict[str, Any]:
        """The controls as JSON fields (``{}`` when none; ``on_emit`` cannot be written and is left out)."""
        if self.controls is None:
            return {}
        out: dict[str, Any] = self.controls.model_dump(mode="json", exclude_none=True, exclude={"on_emit"})
        return {k: v for k, v in out.items() if v != []}

    def to_json_dict(self) -> dict[str, Any]:
        """The spec as one JSON object (a line of the spec file; a Scene object as its name and digest)."""
        scene: Any = self.scene
        if isinstance(scene, Scene):
            scene = {"scene_object": scene.name, "sha256": _scene_digest(scene)}
        out: dict[str, Any] = {"scene": scene, "duration": self.duration, "fps": self.fps, "seed": self.seed,
                               "model": self.model, "name": self.name}
        if self.controls is not None:
            out["controls"] = self.controls_json()
        if self.meters_per_pixel is not None:
            out["meters_per_pixel"] = self.meters_per_pixel
        return out


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _scene_digest(scene: Scene) -> str:
    h = hashlib.sha256()
    for arr in (scene.walkable, scene.semantic, scene.homography):
        if arr is not None:
            a = np.ascontiguousarray(arr)
            h.update(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes())
    return h.hexdigest()[:16]


def specs_from_grid(
    *,
    scenes: Sequence[str | Scene] | str | Scene = "campus",
    seeds: Iterable[int] | int = (0,),
    controls: Sequence[Controls | dict[str, Any] | None] | Controls | dict[str, Any] | None = None,
    duration: float = 60.0,
    fps: float = 5.0,
    model: str = "default",
    meters_per_pixel: float | None = None,
) -> list[GenerationSpec]:
    """Every combination of ``scenes`` x ``seeds`` x ``controls`` (that order: scenes outermost).

    Args:
        scenes: Scene inputs (each as :attr:`GenerationSpec.scene`), or one.
        seeds: Seeds, or one seed (``range(100)`` for a sweep).
        controls: Controls variants (``None`` = the model's own), or one.
        duration: Seconds of each scenario.
        fps: Output frame rate.
        model: Model name or checkpoint directory.
        meters_per_pixel: Scale of image scenes (m/px).

    Returns:
        One spec per combination; the default names are distinct when the combinations are.

    Example:
        >>> [s.name for s in specs_from_grid(scenes="campus", seeds=range(2), controls=[None, {"population": 9}])]
        ['campus_seed0', 'campus_seed0_cf61c0ac7', 'campus_seed1', 'campus_seed1_cf61c0ac7']
    """
    scene_list = [scenes] if isinstance(scenes, (str, Scene, Path)) else list(scenes)
    seed_list = [seeds] if isinstance(seeds, (int, np.integer)) else list(seeds)
    ctl_list = [controls] if controls is None or isinstance(controls, (Controls, dict)) else list(controls)
    if not scene_list or not seed_list or not ctl_list:
        raise ValidationError("specs_from_grid: scenes, seeds and controls must each have at least one entry")
    return [GenerationSpec(scene=sc, seed=int(sd), controls=ct, duration=duration, fps=fps, model=model,
                           meters_per_pixel=meters_per_pixel)
            for sc, sd, ct in itertools.product(scene_list, seed_list, ctl_list)]


def _relative_to(value: Any, base: Path, *, keep: Sequence[str] = ()) -> Any:
    """A relative path string resolved against ``base`` when that file exists (names in ``keep`` kept)."""
    if not isinstance(value, str) or value in keep or Path(value).is_absolute():
        return value
    cand = base / value
    return str(cand) if cand.exists() and not Path(value).exists() else value


def read_specs(path: str | Path) -> list[GenerationSpec]:
    """Read a JSON-lines spec file: one :class:`GenerationSpec` object per line (blank and ``#`` lines skipped).

    Relative ``scene`` and ``model`` paths are taken relative to the file's folder.

    Raises:
        DataFormatError: an unreadable file, a line that is not a JSON object, or a bad field (naming the
            file, the line and the field), or two specs with the same output.
    """
    p = Path(path)
    specs: list[GenerationSpec] = []
    for i, obj in json_lines(p, "spec", "GenerationSpec"):
        obj["scene"] = _relative_to(obj.get("scene", "campus"), p.parent, keep=available())
        obj["model"] = _relative_to(obj.get("model", "default"), p.parent, keep=("default",))
        try:
            specs.append(GenerationSpec(**obj))
        except FieldValidationError as exc:
            raise _line_error(exc, p, i) from None
    if not specs:
        raise DataFormatError("no specs (every line is blank or a comment)", path=p)
    check_unique(specs, where=str(p))
    return specs


def _line_error(exc: FieldValidationError, path: Path, line: int) -> DataFormatError:
    errs: list[Any] = list(exc.errors())
    e: dict[str, Any] = dict(errs[0]) if errs else {}
    loc = ".".join(str(x) for x in e.get("loc", ()) if x != "__root__") or None
    value = e.get("input")
    msg = str(e.get("msg", exc))
    if e.get("type") == "extra_forbidden":
        msg = f"unknown key (the keys are: {', '.join(GenerationSpec.model_fields)})"
    return DataFormatError(msg, path=path, line=line, field=loc,
                           value=None if isinstance(value, (dict, list)) else value)


def check_unique(specs: Sequence[GenerationSpec], *, where: str = "specs") -> None:
    """ValidationError when two specs would write the same output file."""
    seen: dict[str, int] = {}
    for k, s in enumerate(specs):
        out = s.output_name
        if out in seen:
            raise ValidationError(f"{where}: specs {seen[out] + 1} and {k + 1} both write {out}; give them "
                                  "distinct 'name's")
        seen[out] = k


def write_specs(specs: Iterable[GenerationSpec], path: str | Path) -> Path:
    """Write specs as a JSON-lines spec file (:func:`read_specs` reads it back; Scene objects cannot be written)."""
    lines = []
    for s in specs:
        if isinstance(s.scene, Scene):
            raise ValidationError(f"spec {s.name!r}: a Scene object cannot be written to a spec file; "
                                  "use a built-in name or an image path")
        lines.append(json.dumps(s.to_json_dict(), sort_keys=True))
    p = Path(path)
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p


def json_lines(p: Path, kind: str, fields: str) -> Iterator[tuple[int, dict[str, Any]]]:
    """(line number, object) of each non-blank, non-``#`` line of the JSON-lines file ``p``.

    Raises:
        DataFormatError: a missing or non-UTF-8 file, a line that is not JSON or not an object
            (naming the file and the line; ``kind`` / ``fields`` word the messages).
    """
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DataFormatError(f"no such {kind} file", path=p) from None
    except UnicodeDecodeError:
        raise DataFormatError("not UTF-8 text", path=p) from None
    for i, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as exc:
            raise DataFormatError(f"invalid JSON: {exc.msg} (column {exc.colno})", path=p, line=i) from None
        if not isinstance(obj, dict):
            raise DataFormatError(f"expected a JSON object of {fields} fields, got {type(obj).__name__}",
                                  path=p, line=i)
        yield i, obj
