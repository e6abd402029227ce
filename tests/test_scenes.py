"""Built-in scenes: the campus plaza map, its regions and ``crowdes scenes``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from crowdes import Controls, Scene, SemanticClass, scenes
from crowdes.cli import main
from crowdes.errors import ValidationError
from crowdes.navmesh import NavMesh


def test_campus_has_all_classes_and_metres() -> None:
    s = scenes.load("campus")
    assert s.semantics_known and s.name == "campus"
    present = set(np.unique(s.semantic).tolist())
    assert present == {int(c) for c in SemanticClass}
    # 0.16 m/px: the image is 64 m x 44.8 m
    corner = s.pixels_to_world(np.array([[s.width, s.height]], dtype=float))[0]
    assert corner == pytest.approx([64.0, 44.8])
    assert scenes.load("campus") is s  # cached


def test_campus_is_one_connected_walkable_area() -> None:
    s = scenes.load("campus")
    nav = NavMesh.from_mask(s.walkable, homography=s.homography)
    assert nav.n_components == 1
    # buildings are not walkable, doors and gates are
    reg = scenes.regions("campus")
    lib = (10.0, 5.0)  # inside the library
    assert not nav.contains(np.array([lib]))[0]
    for name in ("library_door", "lab_door", "cafeteria_door", "lecture_hall_door"):
        poly = np.asarray(reg[name][0])
        assert nav.contains(poly.mean(axis=0, keepdims=True))[0], name
    # the door notch reaches into the building footprint
    assert s.semantic[int(11.5 / 0.16), int(12.0 / 0.16)] == SemanticClass.SIDEWALK


def test_scale_changes_resolution_not_layout() -> None:
    a = scenes.load("campus", meters_per_pixel=0.32)
    b = scenes.load("campus")
    assert (a.width, a.height) == (200, 140)
    pts = np.array([[32.0, 22.0], [10.0, 5.0], [5.0, 42.0], [32.0, 33.0]])
    pa = np.rint(a.world_to_pixels(pts)).astype(int)
    pb = np.rint(b.world_to_pixels(pts)).astype(int)
    assert a.semantic[pa[:, 1], pa[:, 0]].tolist() == b.semantic[pb[:, 1], pb[:, 0]].tolist()


def test_regions_feed_controls() -> None:
    c = Controls(spawn_region=scenes.regions("campus")["entrances"])
    assert c.spawn_region is not None and len(c.spawn_region.polygons) == 4
    assert c.spawn_region.contains([[12.0, 13.0], [32.0, 22.0]]).tolist() == [True, False]


def test_unknown_scene_and_bad_scale() -> None:
    with pytest.raises(ValidationError, match="unknown built-in scene 'moon'"):
        scenes.load("moon")
    with pytest.raises(ValidationError, match="meters_per_pixel"):
        scenes.load("campus", meters_per_pixel=-1)


def test_cli_list_and_export(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenes", "list"]) == 0
    assert "campus" in capsys.readouterr().out
    assert main(["scenes", "list", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows[0]["name"] == "campus" and "entrances" in rows[0]["regions"]
    png, sj = tmp_path / "c.png", tmp_path / "c.json"
    assert main(["scenes", "export", "campus", "--png", str(png), "--json", str(sj)]) == 0
    back = Scene.from_image(png, homography=Scene.from_json(sj).homography)
    assert np.array_equal(back.semantic, scenes.load("campus").semantic)
    assert main(["scenes", "export", "mars", "--png", str(png)]) == 2


def test_resolve_scene_inputs(tmp_path: Path) -> None:
    from PIL import Image

    from crowdes.errors import DataFormatError, SceneError
    from crowdes.scenes import resolve_scene

    campus = scenes.load("campus")
    assert resolve_scene("campus") is campus
    assert resolve_scene(campus) is campus
    assert resolve_scene(campus, meters_per_pixel=0.2).homography[0, 0] == 0.2
    png = tmp_path / "map.png"
    Image.fromarray(campus.semantic_rgb()).save(png)
    s = resolve_scene(png, meters_per_pixel=0.16)
    assert s.name == "map" and np.array_equal(s.semantic, campus.semantic) and s.semantics_known
    mask = np.zeros((6, 8), dtype=np.uint8)
    mask[1:4, 2:6] = 255
    Image.fromarray(mask).save(tmp_path / "mask.png")
    m = resolve_scene(str(tmp_path / "mask.png"), homography=np.diag([0.1, 0.1, 1.0]), fps=10)
    assert not m.semantics_known and int(m.walkable.sum()) == 12 and m.fps == 10.0
    assert resolve_scene(mask > 0, meters_per_pixel=1.0).walkable.sum() == 12
    assert resolve_scene(campus.semantic, meters_per_pixel=0.16).semantics_known
    assert np.array_equal(resolve_scene(campus.semantic_rgb(), meters_per_pixel=0.16).semantic, campus.semantic)
    with pytest.raises(ValidationError, match="needs its scale"):
        resolve_scene(png)
    with pytest.raises(ValidationError, match="array map needs its scale"):
        resolve_scene(mask)
    with pytest.raises(DataFormatError, match="image file not found"):
        resolve_scene(tmp_path / "nope.png", meters_per_pixel=1.0)
    with pytest.raises(SceneError, match="no walkable pixel"):
        resolve_scene(np.zeros((3, 3), dtype=bool), meters_per_pixel=1.0)
    with pytest.raises(SceneError, match="shape"):
        resolve_scene(np.zeros((2, 2, 2, 2)), meters_per_pixel=1.0)
    with pytest.raises(SceneError, match="no walkable/semantic map"):
        resolve_scene(Scene(height=4, width=4))


def test_scene_resolution_imports_no_torch() -> None:
    import subprocess
    import sys

    code = ("import sys\nfrom crowdes.scenes import resolve_scene\nresolve_scene('campus')\n"
            "print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
