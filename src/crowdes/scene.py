"""``Scene``: the image frame a crowd lives in (size, pixel<->world mapping, fps, maps).

Pixel coordinates are ``(x=col, y=row)`` with the origin at the top-left
corner; world coordinates are metres. ``homography`` maps homogeneous pixel
``(col, row, 1)`` to homogeneous world ``(x, y, 1)``.

A scene may carry a semantic map (``(H, W)`` uint8 :class:`SemanticClass`
ids) and a walkable mask (``(H, W)`` bool). Either one can be given; the
other is derived (walkable = the pixel's class is in ``walkable_classes``;
from a bare mask, walkable pixels become sidewalk and the rest building, and
``semantics_known`` is False).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from crowdes._image import read_image, read_image_size
from crowdes._limits import FPS_RANGE, as_int, check_count, check_range
from crowdes._openings import OPENING_RADIUS_M, Openings, find_openings
from crowdes._semantics import (
    COLOUR_MODES,
    DEFAULT_WALKABLE_CLASSES,
    N_CLASSES,
    SEMANTIC_PALETTE,
    SemanticClass,
    apply_homography,
    check_homography,
    check_meters_per_pixel,
    decode_palette,
    homography_from,
    read_scene_fields,
)
from crowdes._types import BoolArray, FloatArray
from crowdes.errors import DataFormatError, SceneError, ValidationError

if TYPE_CHECKING:  # pragma: no cover
    from collections.abc import Sequence

    import numpy.typing as npt

__all__ = [
    "DEFAULT_WALKABLE_CLASSES",
    "OPENING_RADIUS_M",
    "SEMANTIC_PALETTE",
    "Openings",
    "Scene",
    "SemanticClass",
    "apply_homography",
    "check_meters_per_pixel",
    "read_image",
    "read_image_size",
]


@dataclass(frozen=True, eq=False, repr=False)
class Scene:
    """A scene's image frame and its calibration.

    Attributes:
        height: Image height in pixels (rows).
        width: Image width in pixels (columns).
        homography: (3, 3) pixel ``(col, row, 1)`` -> world metres.
        fps: Frame rate of tracks recorded in this scene, frames per second.
        length: Optional number of frames of the recording.
        name: Optional scene name.
        semantic: Optional (height, width) uint8 map of :class:`SemanticClass` ids.
        walkable: Optional (height, width) bool walkable mask; derived from
            ``semantic`` and ``walkable_classes`` when not given.
        semantics_known: Whether ``semantic`` holds real classes (False when it
            was derived from a binary walkable mask). ``None`` = infer.
        walkable_classes: Classes counted as walkable when deriving ``walkable``.

    Example:
        >>> sem = np.full((4, 6), SemanticClass.BUILDING, dtype=np.uint8)
        >>> sem[1:3, :] = SemanticClass.SIDEWALK
        >>> s = Scene.from_semantic(sem, meters_per_pixel=0.5)
        >>> s.walkable.sum(), s.semantics_known, s.walkable_fraction
        (np.int64(12), True, 0.5)
    """

    height: int
    width: int
    homography: FloatArray = field(default_factory=lambda: np.eye(3))
    fps: float = 5.0
    length: int | None = None
    name: str | None = None
    semantic: np.ndarray[Any, np.dtype[np.uint8]] | None = None
    walkable: BoolArray | None = None
    semantics_known: bool | None = None
    walkable_classes: tuple[SemanticClass, ...] = DEFAULT_WALKABLE_CLASSES

    if TYPE_CHECKING:  # the forms users pass: numpy scalars, nested lists, arrays (normalised below)
        def __init__(self, height: int | np.integer[Any], width: int | np.integer[Any],
                     homography: Sequence[Sequence[float]] | npt.NDArray[Any] = ...,
                     fps: float | np.floating[Any] | np.integer[Any] = ...,
                     length: int | np.integer[Any] | None = ..., name: str | None = ...,
                     semantic: npt.ArrayLike | None = ..., walkable: npt.ArrayLike | None = ...,
                     semantics_known: bool | None = ..., walkable_classes: Sequence[int] = ...) -> None: ...

    def __post_init__(self) -> None:
        try:
            for attr in ("height", "width"):
                v = as_int(getattr(self, attr), f"Scene.{attr}")
                if v <= 0:
                    raise SceneError(f"Scene.{attr} must be a positive integer number of pixels, got {v!r}")
                check_count(v, "max_scene_side", f"Scene.{attr}")
                object.__setattr__(self, attr, v)
            object.__setattr__(self, "fps", check_range(self.fps, "Scene.fps", *FPS_RANGE,
                                                        unit="frames per second"))
            if self.length is not None:
                n = as_int(self.length, "Scene.length")
                if n < 0:
                    raise SceneError(f"Scene.length must be a non-negative frame count, got {n!r}")
                object.__setattr__(self, "length", n)
        except ValidationError as exc:  # a bool, a string, a limit: one SceneError naming the field
            raise SceneError(str(exc)) from None
        h = check_homography(self.homography, "Scene")
        h.setflags(write=False)
        object.__setattr__(self, "homography", h)
        inv = np.linalg.inv(h)
        inv.setflags(write=False)
        object.__setattr__(self, "_inverse", inv)
        self._init_maps()

    def _init_maps(self) -> None:
        try:
            classes = tuple(SemanticClass(int(c)) for c in self.walkable_classes)
        except (TypeError, ValueError):
            raise SceneError(
                f"Scene.walkable_classes must be SemanticClass values 0..{N_CLASSES - 1}, "
                f"got {self.walkable_classes!r}"
            ) from None
        object.__setattr__(self, "walkable_classes", classes)
        shape = (self.height, self.width)
        sem = self.semantic
        walk = self.walkable
        if sem is not None:
            sem_arr = np.asarray(sem)
            if sem_arr.shape != shape:
                raise SceneError(
                    f"Scene.semantic must have shape (height, width) = {shape}, got {sem_arr.shape}"
                )
            if sem_arr.dtype == np.bool_ or not (
                np.issubdtype(sem_arr.dtype, np.integer) or np.issubdtype(sem_arr.dtype, np.floating)
            ):
                raise SceneError(f"Scene.semantic must hold integer class ids, got dtype {sem_arr.dtype}")
            bad = ~np.isin(sem_arr, np.arange(N_CLASSES))
            if bad.any():
                r, c = (int(v) for v in np.argwhere(bad)[0])
                raise SceneError(
                    f"Scene.semantic: pixel (row={r}, col={c}) has class {sem_arr[r, c]!r}, "
                    f"expected an integer 0..{N_CLASSES - 1} (SemanticClass)"
                )
            sem_arr = np.ascontiguousarray(sem_arr, dtype=np.uint8)
        if walk is not None:
            walk_arr = np.asarray(walk)
            if walk_arr.shape != shape:
                raise SceneError(
                    f"Scene.walkable must have shape (height, width) = {shape}, got {walk_arr.shape}"
                )
            if walk_arr.dtype != np.bool_:
                vals = np.unique(walk_arr)
                if not np.isin(vals, (0, 1)).all():
                    raise SceneError(
                        f"Scene.walkable must be boolean (or 0/1), found values {vals[:6].tolist()}"
                    )
            walk_arr = np.ascontiguousarray(walk_arr, dtype=np.bool_)
        known = self.semantics_known
        if sem is not None and walk is None:
            walk_arr = np.isin(sem_arr, np.asarray([int(c) for c in classes], dtype=np.uint8))
            known = True if known is None else bool(known)
        elif sem is None and walk is not None:
            sem_arr = np.where(walk_arr, np.uint8(SemanticClass.SIDEWALK), np.uint8(SemanticClass.BUILDING))
            sem_arr = sem_arr.astype(np.uint8)
            known = False
        elif sem is not None and walk is not None:
            known = True if known is None else bool(known)
        else:
            known = False
        if sem is not None or walk is not None:
            sem_arr.setflags(write=False)
            walk_arr.setflags(write=False)
            object.__setattr__(self, "semantic", sem_arr)
            object.__setattr__(self, "walkable", walk_arr)
        object.__setattr__(self, "semantics_known", known)

    def __repr__(self) -> str:
        maps = "none"
        if self.walkable is not None:
            maps = f"walkable {self.walkable.mean():.1%}" + (
                ", semantic" if self.semantics_known else ", binary"
            )
        return (
            f"Scene({self.width}x{self.height}, fps={self.fps:g}, length={self.length}, "
            f"name={self.name!r}, maps={maps})"
        )

    @property
    def inverse_homography(self) -> FloatArray:
        """(3, 3) world metres -> pixel ``(col, row, 1)``."""
        inv: FloatArray = object.__getattribute__(self, "_inverse")
        return inv

    @classmethod
    def from_meters_per_pixel(
        cls, height: int, width: int, meters_per_pixel: float, **kwargs: Any
    ) -> Scene:
        """A nadir scene where world = pixel x ``meters_per_pixel`` (y down).

        Raises:
            SceneError: ``meters_per_pixel`` not a number in 0.001..100 m/px
                (:data:`crowdes._limits.METERS_PER_PIXEL_RANGE`).
        """
        mpp = check_meters_per_pixel(meters_per_pixel)
        h = np.diag([mpp, mpp, 1.0])
        return cls(height=height, width=width, homography=h, **kwargs)

    @classmethod
    def from_semantic(
        cls,
        semantic: Any,
        *,
        homography: Any = None,
        meters_per_pixel: float | None = None,
        fps: float = 5.0,
        walkable_classes: Iterable[SemanticClass | int] = DEFAULT_WALKABLE_CLASSES,
        walkable: Any = None,
        length: int | None = None,
        name: str | None = None,
    ) -> Scene:
        """A scene from a (H, W) map of :class:`SemanticClass` ids.

        Args:
            semantic: (H, W) integer class ids 0..6.
            homography: (3, 3) pixel ``(col, row, 1)`` -> world metres. Give this
                or ``meters_per_pixel``; with neither, world = pixels.
            meters_per_pixel: Nadir scale (world = pixel x scale, y down).
            fps: Frame rate of tracks in this scene.
            walkable_classes: Classes that count as walkable.
            walkable: Optional explicit (H, W) walkable mask overriding the classes.
            length: Optional number of frames.
            name: Optional scene name.

        Raises:
            SceneError: bad shape, unknown class id, bad homography/scale.
        """
        sem = np.asarray(semantic)
        if sem.ndim != 2:
            raise SceneError(f"semantic map must be 2-D (H, W), got shape {sem.shape}")
        h = homography_from(homography, meters_per_pixel)
        return cls(
            height=sem.shape[0], width=sem.shape[1], homography=h, fps=fps, length=length,
            name=name, semantic=sem, walkable=walkable, semantics_known=True,
            walkable_classes=tuple(SemanticClass(int(c)) for c in walkable_classes),
        )

    @classmethod
    def from_walkable(
        cls,
        mask: Any,
        *,
        homography: Any = None,
        meters_per_pixel: float | None = None,
        fps: float = 5.0,
        length: int | None = None,
        name: str | None = None,
    ) -> Scene:
        """A scene from a binary (H, W) walkable mask (True / 1 = walkable).

        The semantic map is derived (walkable -> sidewalk, the rest -> building)
        and ``semantics_known`` is False.

        >>> s = Scene.from_walkable(np.eye(3, dtype=bool), meters_per_pixel=0.1)
        >>> s.semantic.tolist()[0], s.semantics_known
        ([5, 0, 0], False)
        """
        m = np.asarray(mask)
        if m.ndim != 2:
            raise SceneError(f"walkable mask must be 2-D (H, W), got shape {m.shape}")
        h = homography_from(homography, meters_per_pixel)
        return cls(
            height=m.shape[0], width=m.shape[1], homography=h, fps=fps, length=length,
            name=name, walkable=m,
        )

    @classmethod
    def from_image(
        cls,
        path: str | Path,
        *,
        homography: Any = None,
        meters_per_pixel: float | None = None,
        fps: float = 5.0,
        walkable_classes: Iterable[SemanticClass | int] = DEFAULT_WALKABLE_CLASSES,
        length: int | None = None,
        name: str | None = None,
    ) -> Scene:
        """A scene from a colour-coded semantic image (PNG; see :data:`SEMANTIC_PALETTE`).

        An alpha channel is ignored. Any colour not in the palette is an error
        naming the first such pixel and its colour (so lossy formats such as
        JPEG are rejected rather than guessed).

        Raises:
            DataFormatError: unreadable file or a colour outside the palette.
        """
        p = Path(path)
        rgb = read_image(p, modes=COLOUR_MODES)
        sem, ok = decode_palette(rgb)
        if not ok.all():
            r, c = (int(v) for v in np.argwhere(~ok)[0])
            colour = tuple(int(v) for v in rgb[r, c])
            n_bad = int((~ok).sum())
            raise DataFormatError(
                f"pixel (row={r}, col={c}) has colour {colour}, which is not a semantic class "
                f"colour ({n_bad} such pixels); palette: "
                + ", ".join(f"{k.name.lower()} {v}" for k, v in SEMANTIC_PALETTE.items()),
                path=p, value=colour,
            )
        return cls.from_semantic(
            sem, homography=homography, meters_per_pixel=meters_per_pixel, fps=fps,
            walkable_classes=walkable_classes, length=length, name=name or p.stem,
        )

    @classmethod
    def from_rgb(
        cls,
        rgb: Any,
        *,
        meters_per_pixel: float | None = None,
        homography: Any = None,
        fps: float = 5.0,
        name: str | None = None,
        source: str | Path | None = None,
    ) -> Scene:
        """A scene from an (H, W, 3) uint8 picture: a semantic map or a walkable mask.

        Every pixel a :data:`SEMANTIC_PALETTE` colour -> a 7-class semantic
        scene; else every pixel grey (R = G = B) -> a walkable mask (value
        >= 128 = walkable, ``semantics_known`` False).

        Args:
            rgb: (H, W, 3) uint8 colours (e.g. :func:`read_image`).
            meters_per_pixel: Nadir scale (m/px); or give ``homography``.
            homography: (3, 3) pixel ``(col, row, 1)`` -> world metres.
            fps: Frame rate stored in the scene.
            name: Scene name.
            source: File the pixels came from (named in errors only).

        Raises:
            DataFormatError: a pixel that is neither a palette colour nor grey
                (names the first one).
            SceneError: bad shape or calibration.

        >>> img = np.zeros((2, 3, 3), dtype=np.uint8); img[0] = 255
        >>> Scene.from_rgb(img, meters_per_pixel=0.5).walkable.tolist()
        [[True, True, True], [False, False, False]]
        """
        arr = np.asarray(rgb)
        if arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.uint8:
            raise SceneError(f"an RGB scene image must be (H, W, 3) uint8, got {arr.shape} {arr.dtype}")
        kw: dict[str, Any] = {"meters_per_pixel": meters_per_pixel, "homography": homography, "fps": fps}
        sem, ok = decode_palette(arr)
        if ok.all():
            return cls.from_semantic(sem, name=name, **kw)
        grey = (arr[..., 0] == arr[..., 1]) & (arr[..., 1] == arr[..., 2])
        if grey.all():  # a black/white (or grey) walkable mask: bright = walkable
            return cls.from_walkable(arr[..., 0] >= 128, name=name, **kw)
        r, c = (int(v) for v in np.argwhere(~ok)[0])
        raise DataFormatError(
            f"pixel (row={r}, col={c}) has colour {tuple(int(v) for v in arr[r, c])}: "
            "neither a semantic class colour (see crowdes.scene.SEMANTIC_PALETTE) nor a grey walkable mask",
            path=source,
        )

    # --------------------------------------------------------------- maps
    @property
    def has_maps(self) -> bool:
        """Whether the scene carries a semantic map and a walkable mask."""
        return self.walkable is not None

    @property
    def walkable_fraction(self) -> float | None:
        """Share of walkable pixels (``None`` without maps)."""
        return None if self.walkable is None else float(self.walkable.mean())

    def openings(self, *, min_width_m: float = 0.5) -> Openings:
        """Where the walkable area meets the image border (:class:`~crowdes.scene.Openings`, metres)."""
        if self.walkable is None:
            raise SceneError("this scene has no walkable mask")
        return find_openings(self.walkable, self.homography, min_width_m=min_width_m)

    def semantic_rgb(self) -> np.ndarray[Any, np.dtype[np.uint8]]:
        """(H, W, 3) uint8 colour-coded semantic map (inverse of :meth:`from_image`)."""
        if self.semantic is None:
            raise SceneError("this scene has no semantic map")
        lut = np.zeros((256, 3), dtype=np.uint8)
        for k, v in SEMANTIC_PALETTE.items():
            lut[int(k)] = v
        out: np.ndarray[Any, np.dtype[np.uint8]] = lut[self.semantic]
        return out

    def save_semantic_image(self, path: str | Path) -> None:
        """Write the colour-coded semantic map as a PNG readable by :meth:`from_image`."""
        from PIL import Image

        Image.fromarray(self.semantic_rgb(), mode="RGB").save(Path(path), format="PNG")

    def is_walkable(self, points: FloatArray, *, coords: str = "world") -> BoolArray:
        """(N,) whether each point falls on a walkable pixel (False off the frame).

        Args:
            points: (N, 2) world metres (``coords="world"``) or pixel ``(col, row)``.
            coords: ``"world"`` or ``"pixel"``.
        """
        if self.walkable is None:
            raise SceneError("this scene has no walkable mask")
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        px = self.world_to_pixels(pts) if coords == "world" else pts
        col = np.rint(px[:, 0])
        row = np.rint(px[:, 1])
        inside = np.isfinite(col) & np.isfinite(row)
        inside &= (col >= 0) & (col < self.width) & (row >= 0) & (row < self.height)
        out = np.zeros(pts.shape[0], dtype=np.bool_)
        out[inside] = self.walkable[row[inside].astype(np.int64), col[inside].astype(np.int64)]
        return out

    def replace(self, **changes: Any) -> Scene:
        """A copy with some fields changed (maps are re-derived as in the constructor)."""
        base: dict[str, Any] = {
            "height": self.height, "width": self.width, "homography": self.homography,
            "fps": self.fps, "length": self.length, "name": self.name,
            "semantic": self.semantic, "walkable": self.walkable,
            "semantics_known": self.semantics_known, "walkable_classes": self.walkable_classes,
        }
        if "semantic" in changes and "walkable" not in changes:
            base["walkable"] = None
            base["semantics_known"] = None
        if "walkable" in changes and "semantic" not in changes:
            base["semantic"] = None
            base["semantics_known"] = None
        if "walkable_classes" in changes and "walkable" not in changes:
            base["walkable"] = None
            base["semantics_known"] = self.semantics_known
        base.update(changes)
        return Scene(**base)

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
        homography_pixel_xy_to_world``; ``name`` optional).

        Types are strict (docs/metrics.md, "scene.json"): ``height`` and
        ``width`` whole numbers 1..100000 px; ``fps`` a number in 0.001..10000
        (``true`` and ``"5"`` are not numbers); ``length`` a whole number >= 1
        of frames, or ``null`` / absent when unknown (0 is refused); the
        homography 3 rows of 3 finite numbers, invertible.

        Raises:
            DataFormatError: naming the file, the key and the value.
        """
        p = Path(path)
        fields = read_scene_fields(p)
        try:
            return cls(**fields)
        except (SceneError, TypeError, ValueError) as exc:
            raise DataFormatError(str(exc), path=p) from None

    def to_dict(self) -> dict[str, Any]:
        """The ``scene.json`` mapping (calibration only; maps are not included)."""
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
