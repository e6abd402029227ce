"""``resolve_scene``: any scene input (Scene, built-in name, PNG, array) -> a ``Scene`` with maps."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from crowdes.errors import SceneError, ValidationError
from crowdes.scene import Scene, check_meters_per_pixel, read_image
from crowdes.scenes._registry import available, load

__all__ = ["resolve_scene"]


def resolve_scene(
    image: Any,
    *,
    meters_per_pixel: float | None = None,
    homography: Any = None,
    fps: float = 5.0,
) -> Scene:
    """Turn a scene input (the facade's ``image`` argument) into a :class:`~crowdes.scene.Scene` with maps.

    Args:
        image: A :class:`Scene` with maps; a built-in scene name
            (``crowdes.scenes.available()``); a path to a colour-coded
            semantic PNG (:data:`~crowdes.scene.SEMANTIC_PALETTE`) or to a
            black/white walkable-mask PNG (white = walkable); an (H, W) bool
            or 0/1 walkable mask; an (H, W) integer map of class ids 0..6; or
            an (H, W, 3) uint8 colour-coded semantic image.
        meters_per_pixel: Scale of an uncalibrated image/mask (m/px).
        homography: 3x3 pixel ``(col, row, 1)`` -> world metres instead.
        fps: Frame rate stored in a new scene.

    Returns:
        The scene (the given :class:`Scene` itself when no calibration is given).

    Raises:
        SceneError / DataFormatError / ValidationError: unreadable or
            uncalibrated input, no walkable pixel (message says which).

    >>> resolve_scene("campus").name
    'campus'
    >>> resolve_scene(np.eye(4, dtype=bool), meters_per_pixel=0.5).walkable_fraction
    0.25
    """
    calib = meters_per_pixel is not None or homography is not None
    scene: Scene
    if isinstance(image, Scene):
        if image.walkable is None:
            raise SceneError("the scene has no walkable/semantic map; build it with Scene.from_semantic, "
                             "from_walkable or from_image")
        if calib:
            if homography is None:
                mpp = check_meters_per_pixel(meters_per_pixel)
            h = homography if homography is not None else np.diag([mpp, mpp, 1.0])
            image = image.replace(homography=np.asarray(h, dtype=np.float64))
        scene = image
    elif isinstance(image, str) and image in available() and not Path(image).exists():
        scene = load(image, meters_per_pixel=meters_per_pixel, fps=fps)
    elif isinstance(image, (str, Path)):
        if not calib:
            raise ValidationError(
                f"{image}: an image needs its scale: give meters_per_pixel (m/px) or a homography "
                "(argument, Controls or --meters-per-pixel)"
            )
        path = Path(image)
        scene = Scene.from_rgb(read_image(path), meters_per_pixel=meters_per_pixel, homography=homography,
                               fps=fps, name=path.stem, source=path)
    else:
        scene = _from_array(np.asarray(image), meters_per_pixel=meters_per_pixel, homography=homography,
                            fps=fps)
    if scene.walkable is None or not scene.walkable.any():
        raise SceneError(f"scene {scene.name or ''}: no walkable pixel")
    return scene


def _from_array(arr: np.ndarray[Any, Any], *, meters_per_pixel: float | None, homography: Any,
                fps: float) -> Scene:
    if meters_per_pixel is None and homography is None:
        raise ValidationError("an array map needs its scale: give meters_per_pixel (m/px) or a homography")
    kw: dict[str, Any] = {"meters_per_pixel": meters_per_pixel, "homography": homography, "fps": fps}
    if arr.ndim == 3 and arr.shape[2] in (3, 4):
        return Scene.from_rgb(arr[..., :3].astype(np.uint8), **kw)
    if arr.ndim == 2 and (arr.dtype == np.bool_ or np.isin(arr, (0, 1)).all()):
        return Scene.from_walkable(arr.astype(bool), **kw)
    if arr.ndim == 2:
        return Scene.from_semantic(arr, **kw)
    raise SceneError(f"cannot read a scene map from an array of shape {arr.shape}")
