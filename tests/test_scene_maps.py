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


def test_read_image_is_the_one_reader(tmp_path: Path) -> None:
    from crowdes.scene import read_image, read_image_size

    rgb = np.zeros((3, 4, 3), dtype=np.uint8)
    rgb[1, 2] = (200, 100, 50)
    p = tmp_path / "a.png"
    Image.fromarray(rgb).save(p)
    got = read_image(p)
    assert got.dtype == np.uint8 and got.shape == (3, 4, 3) and np.array_equal(got, rgb)
    grey = read_image(p, mode="L")
    assert grey.shape == (3, 4) and grey[1, 2] == np.asarray(Image.fromarray(rgb).convert("L"))[1, 2]
    assert read_image_size(p) == (3, 4)
    with pytest.raises(DataFormatError, match="image file not found") as ei:
        read_image(tmp_path / "missing.png")
    assert ei.value.path == str(tmp_path / "missing.png")
    junk = tmp_path / "junk.png"
    junk.write_text("not an image")
    with pytest.raises(DataFormatError, match="cannot read image"):
        read_image(junk)
    with pytest.raises(DataFormatError, match="cannot read image"):
        read_image_size(junk)
    with pytest.raises(DataFormatError, match="unsupported image mode 'RGB'"):
        read_image(p, modes=("L",))


def test_read_image_refuses_decompression_bombs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from crowdes.scene import read_image

    p = tmp_path / "big.png"
    Image.fromarray(np.zeros((40, 40), dtype=np.uint8)).save(p)
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 100)  # 1600 px > 2 x 100: a "bomb"
    with pytest.raises(DataFormatError, match="too large") as ei:
        read_image(p)
    assert ei.value.path == str(p)


def test_from_rgb_decodes_palette_grey_or_names_the_pixel() -> None:
    sem = _semantic()
    s = Scene.from_rgb(Scene.from_semantic(sem).semantic_rgb(), meters_per_pixel=0.5, name="x")
    assert np.array_equal(s.semantic, sem) and s.semantics_known and s.name == "x"
    assert s.homography[0, 0] == 0.5
    grey = np.zeros((3, 3, 3), dtype=np.uint8)
    grey[0] = 128  # also the sidewalk colour: a pure palette picture wins only if all pixels are
    grey[1] = 40
    m = Scene.from_rgb(grey)
    assert not m.semantics_known and m.walkable.tolist() == [[True] * 3, [False] * 3, [False] * 3]
    bad = Scene.from_semantic(sem[:3, :3]).semantic_rgb().copy()
    bad[2, 1] = (1, 2, 3)
    with pytest.raises(DataFormatError, match=r"img.png: pixel \(row=2, col=1\) has colour \(1, 2, 3\)"):
        Scene.from_rgb(bad, source="img.png")
    with pytest.raises(SceneError, match=r"\(H, W, 3\) uint8"):
        Scene.from_rgb(np.zeros((3, 3), dtype=np.uint8))
