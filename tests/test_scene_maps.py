"""Scene semantic / walkable maps: derivation, validation, image round trip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import crowdes
from crowdes.errors import DataFormatError, SceneError
from crowdes.scene import SEMANTIC_PALETTE, Scene, SemanticClass


def _semantic(h: int = 8, w: int = 10, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.integers(0, 7, size=(h, w)).astype(np.uint8)


def test_semantic_class_values_and_reexport() -> None:
    assert crowdes.SemanticClass is SemanticClass
    assert [c.name for c in SemanticClass] == [
        "BUILDING", "STRUCTURE", "BUSH", "GRASS", "TREE", "SIDEWALK", "ROAD"
    ]
    assert [int(c) for c in SemanticClass] == list(range(7))


def test_from_semantic_derives_walkable_from_default_classes() -> None:
    sem = _semantic()
    s = Scene.from_semantic(sem, meters_per_pixel=0.25, fps=25)
    expect = np.isin(sem, [3, 4, 5, 6])
    assert s.walkable is not None and s.walkable.dtype == np.bool_
    np.testing.assert_array_equal(s.walkable, expect)
    assert s.semantics_known is True
    assert (s.height, s.width) == sem.shape
    np.testing.assert_allclose(s.pixels_to_world(np.array([[4.0, 2.0]])), [[1.0, 0.5]])
    assert s.walkable_fraction == pytest.approx(expect.mean())


def test_from_semantic_custom_walkable_classes() -> None:
    sem = _semantic(seed=1)
    s = Scene.from_semantic(sem, walkable_classes=[SemanticClass.ROAD])
    np.testing.assert_array_equal(s.walkable, sem == 6)
    np.testing.assert_array_equal(s.homography, np.eye(3))


def test_from_walkable_marks_semantics_unknown() -> None:
    m = np.zeros((5, 7), dtype=bool)
    m[2:, 3:] = True
    s = Scene.from_walkable(m.astype(np.uint8), homography=np.diag([0.1, 0.2, 1.0]))
    assert s.semantics_known is False
    np.testing.assert_array_equal(s.walkable, m)
    np.testing.assert_array_equal(s.semantic == SemanticClass.SIDEWALK, m)
    np.testing.assert_array_equal(s.semantic == SemanticClass.BUILDING, ~m)


def test_maps_are_read_only_and_scene_without_maps_still_works() -> None:
    s = Scene.from_walkable(np.ones((3, 3), dtype=bool))
    with pytest.raises(ValueError):
        s.walkable[0, 0] = False  # type: ignore[index]
    plain = Scene(height=4, width=5, fps=5)
    assert plain.semantic is None and plain.walkable is None and not plain.semantics_known
    assert plain.walkable_fraction is None


def test_bad_maps_raise_scene_error() -> None:
    with pytest.raises(SceneError, match="shape"):
        Scene(height=3, width=3, semantic=np.zeros((3, 4), dtype=np.uint8))
    sem = np.zeros((3, 3), dtype=np.uint8)
    sem[1, 2] = 9
    with pytest.raises(SceneError, match=r"row=1, col=2"):
        Scene.from_semantic(sem)
    with pytest.raises(SceneError, match="0/1"):
        Scene.from_walkable(np.full((2, 2), 3))
    with pytest.raises(SceneError, match="not both"):
        Scene.from_walkable(np.ones((2, 2)), homography=np.eye(3), meters_per_pixel=1.0)


def test_from_image_round_trip(tmp_path: Path) -> None:
    sem = _semantic(6, 9, seed=3)
    s = Scene.from_semantic(sem, meters_per_pixel=0.5)
    p = tmp_path / "map.png"
    s.save_semantic_image(p)
    back = Scene.from_image(p, meters_per_pixel=0.5, fps=10)
    np.testing.assert_array_equal(back.semantic, sem)
    np.testing.assert_array_equal(back.walkable, s.walkable)
    assert back.fps == 10 and back.name == "map"


def test_from_image_palette_colours(tmp_path: Path) -> None:
    rgb = np.zeros((1, 7, 3), dtype=np.uint8)
    for k, v in SEMANTIC_PALETTE.items():
        rgb[0, int(k)] = v
    p = tmp_path / "p.png"
    Image.fromarray(np.dstack([rgb, np.full((1, 7), 255, np.uint8)]), mode="RGBA").save(p)
    s = Scene.from_image(p)
    assert s.semantic.tolist() == [[0, 1, 2, 3, 4, 5, 6]]
    assert (SEMANTIC_PALETTE[SemanticClass.BUILDING], SEMANTIC_PALETTE[SemanticClass.ROAD]) == (
        (255, 255, 0), (192, 192, 192)
    )


def test_from_image_unknown_colour_names_pixel(tmp_path: Path) -> None:
    rgb = np.full((4, 5, 3), 128, dtype=np.uint8)
    rgb[3, 1] = (10, 20, 30)
    p = tmp_path / "bad.png"
    Image.fromarray(rgb).save(p)
    with pytest.raises(DataFormatError, match=r"row=3, col=1.*\(10, 20, 30\)") as ei:
        Scene.from_image(p)
    assert ei.value.path == str(p)
    with pytest.raises(DataFormatError, match="not found"):
        Scene.from_image(tmp_path / "missing.png")


def test_is_walkable_world_and_pixel() -> None:
    m = np.zeros((4, 4), dtype=bool)
    m[1, 2] = True
    s = Scene.from_walkable(m, meters_per_pixel=2.0)
    assert s.is_walkable(np.array([[4.0, 2.0], [0.0, 0.0], [100.0, 1.0]])).tolist() == [
        True, False, False
    ]
    assert s.is_walkable(np.array([[2.2, 0.8]]), coords="pixel").tolist() == [True]


def test_replace_rederives_walkable() -> None:
    sem = _semantic(seed=4)
    s = Scene.from_semantic(sem)
    r = s.replace(walkable_classes=(SemanticClass.BUILDING,))
    np.testing.assert_array_equal(r.walkable, sem == 0)
    r2 = s.replace(fps=12.5)
    np.testing.assert_array_equal(r2.walkable, s.walkable)
    assert r2.fps == 12.5
