"""``Scene``: the image frame a crowd lives in (size, pixel<->world mapping, fps).

Pixel coordinates are ``(x=col, y=row)`` with the origin at the top-left
corner; world coordinates are metres. ``homography`` maps homogeneous pixel
``(col, row, 1)`` to homogeneous world ``(x, y, 1)``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from crowdes._types import FloatArray
from crowdes.errors import DataFormatError, SceneError

__all__ = ["Scene", "apply_homography"]


def apply_homography(h: FloatArray, points: FloatArray) -> FloatArray:
    """Apply a 3x3 homography to (N, 2) points (projective division included).

    >>> apply_homography(np.diag([2.0, 3.0, 1.0]), np.array([[1.0, 1.0]]))
    array([[2., 3.]])
    """
    pts = np.asarray(points, dtype=np.float64)
    w = h[2, 0] * pts[..., 0] + h[2, 1] * pts[..., 1] + h[2, 2]
    x = (h[0, 0] * pts[..., 0] + h[0, 1] * pts[..., 1] + h[0, 2]) / w
    y = (h[1, 0] * pts[..., 0] + h[1, 1] * pts[..., 1] + h[1, 2]) / w
    return np.stack([x, y], axis=-1)


def _check_homography(h: Any, what: str) -> FloatArray:
    arr = np.asarray(h, dtype=np.float64)
    if arr.shape != (3, 3):
        raise SceneError(f"{what}: homography must be 3x3, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise SceneError(f"{what}: homography contains NaN or inf: {arr.tolist()}")
    if abs(np.linalg.det(arr)) < 1e-300 or np.linalg.cond(arr) > 1e15:
        raise SceneError(f"{what}: homography is singular: {arr.tolist()}")
    return arr


@dataclass(frozen=True, eq=False)
class Scene:
    """A scene's image frame and its calibration.

    Attributes:
        height: Image height in pixels (rows).
        width: Image width in pixels (columns).
        homography: (3, 3) pixel ``(col, row, 1)`` -> world metres.
        fps: Frame rate of tracks recorded in this scene, frames per second.
        length: Optional number of frames of the recording.
        name: Optional scene name.
    """

    height: int
    width: int
    homography: FloatArray = field(default_factory=lambda: np.eye(3))
    fps: float = 5.0
    length: int | None = None
    name: str | None = None

    def __post_init__(self) -> None:
        for attr in ("height", "width"):
            v = getattr(self, attr)
            if isinstance(v, bool) or int(v) != v or int(v) <= 0:
                raise SceneError(f"Scene.{attr} must be a positive integer number of pixels, got {v!r}")
            object.__setattr__(self, attr, int(v))
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise SceneError(f"Scene.fps must be a positive number of frames per second, got {self.fps!r}")
        object.__setattr__(self, "fps", float(self.fps))
        if self.length is not None:
            if isinstance(self.length, bool) or int(self.length) != self.length or self.length < 0:
                raise SceneError(f"Scene.length must be a non-negative frame count, got {self.length!r}")
            object.__setattr__(self, "length", int(self.length))
        h = _check_homography(self.homography, "Scene")
        h.setflags(write=False)
        object.__setattr__(self, "homography", h)
        inv = np.linalg.inv(h)
        inv.setflags(write=False)
        object.__setattr__(self, "_inverse", inv)

    @property
    def inverse_homography(self) -> FloatArray:
        """(3, 3) world metres -> pixel ``(col, row, 1)``."""
        inv: FloatArray = object.__getattribute__(self, "_inverse")
        return inv

    @classmethod
    def from_meters_per_pixel(
        cls, height: int, width: int, meters_per_pixel: float, **kwargs: Any
    ) -> Scene:
        """A nadir scene where world = pixel x ``meters_per_pixel`` (y down)."""
        if not (np.isfinite(meters_per_pixel) and meters_per_pixel > 0):
            raise SceneError(f"meters_per_pixel must be positive, got {meters_per_pixel!r}")
        h = np.diag([meters_per_pixel, meters_per_pixel, 1.0])
        return cls(height=height, width=width, homography=h, **kwargs)

    def pixels_to_world(self, points: FloatArray) -> FloatArray:
        """(N, 2) pixel ``(col, row)`` -> (N, 2) world metres."""
        return apply_homography(self.homography, points)

    def world_to_pixels(self, points: FloatArray) -> FloatArray:
        """(N, 2) world metres -> (N, 2) pixel ``(col, row)`` (fractional)."""
        return apply_homography(self.inverse_homography, points)

    # ------------------------------------------------------------------ I/O
    @classmethod
    def from_json(cls, path: str | Path) -> Scene:
        """Read a ``scene.json`` (keys ``height, width, length, fps,
        homography_pixel_xy_to_world``; ``name`` optional)."""
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise DataFormatError(f"cannot read scene file: {exc.strerror}", path=p) from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise DataFormatError(f"invalid JSON: {exc.msg}", path=p, line=exc.lineno) from None
        if not isinstance(data, dict):
            raise DataFormatError("expected a JSON object", path=p)
        for key in ("height", "width", "fps", "homography_pixel_xy_to_world"):
            if key not in data:
                raise DataFormatError("missing required key", path=p, column=key)
        try:
            return cls(
                height=data["height"],
                width=data["width"],
                fps=data["fps"],
                length=data.get("length"),
                homography=np.asarray(data["homography_pixel_xy_to_world"], dtype=np.float64),
                name=data.get("name"),
            )
        except (SceneError, TypeError, ValueError) as exc:
            raise DataFormatError(str(exc), path=p) from None

    def to_dict(self) -> dict[str, Any]:
        """The ``scene.json`` mapping."""
        d: dict[str, Any] = {
            "height": self.height,
            "width": self.width,
            "length": self.length,
            "fps": self.fps if self.fps != int(self.fps) else int(self.fps),
            "homography_pixel_xy_to_world": self.homography.tolist(),
        }
        if self.name is not None:
            d["name"] = self.name
        return d

    def to_json(self, path: str | Path) -> None:
        """Write ``scene.json`` (readable by :meth:`from_json`)."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=1), encoding="utf-8")
