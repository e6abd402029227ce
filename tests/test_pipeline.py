"""``CrowdES`` facade: generation contract, determinism, inputs, checkpoints, CLI."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from crowdes import Controls, CrowdES, CrowdScenario, Scene, scenes
from crowdes.cli import main
from crowdes.errors import CheckpointError, CrowdESError, ValidationError


@pytest.fixture(scope="module")
def model() -> Iterator[CrowdES]:
    yield CrowdES.from_pretrained()


@pytest.fixture(scope="module")
def small(model: CrowdES) -> CrowdScenario:
    return model.generate("campus", 20, Controls(population=8), seed=3, progress=False)


def test_import_crowdes_does_not_import_torch() -> None:
    code = "import sys, crowdes; assert 'torch' not in sys.modules; print(crowdes.Controls.__name__)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "crowdes.CrowdES" not in out.stderr


def test_default_model_ships_small() -> None:
    d = CrowdES.default_path()
    size = sum(f.stat().st_size for f in d.rglob("*") if f.is_file())
    assert (d / "emitter").is_dir() and (d / "simulator").is_dir()
    assert size <= 5e6


def test_generate_frames_params_and_walkability(model: CrowdES, small: CrowdScenario) -> None:
    sc = small
    assert sc.fps == 5 and sc.coords == "world" and sc.scene == "campus"
    assert sc.frame.min() == 0 and sc.frame.max() == 99  # frames 0 .. duration x fps - 1
    assert np.bincount(sc.frame).min() > 0  # the warm-up fills frame 0 already
    assert set(sc.params) == set(sc.agent_ids.tolist())
    for tr in sc.agents():
        p = tr.params
        assert p is not None and p.agent_id == tr.agent_id and p.agent_type == tr.agent_type
        assert abs(p.start_time * sc.fps - tr.frames[0]) <= 1
    nav = model.navmesh(scenes.load("campus"))
    assert nav.contains(sc.xy).mean() > 0.99


def test_same_seed_identical_other_seed_differs(model: CrowdES, small: CrowdScenario) -> None:
    again = model.generate("campus", 20, Controls(population=8), seed=3, progress=False)
    assert np.array_equal(again.x, small.x) and np.array_equal(again.agent_id, small.agent_id)
    other = model.generate("campus", 20, Controls(population=8), seed=4, progress=False)
    assert other.n_rows != small.n_rows or not np.array_equal(other.x, small.x)


def test_output_fps_is_resampled(model: CrowdES) -> None:
    sc = model.generate("campus", 10, {"population": 5}, seed=0, fps=2.5, progress=False)
    assert sc.fps == 2.5 and sc.frame.max() == 24


def test_inputs_mask_array_png_and_calibration(model: CrowdES, tmp_path: Path) -> None:
    mask = np.zeros((60, 100), dtype=bool)
    mask[20:40, :] = True  # a 2 m wide, 50 m long corridor at 0.1 m/px... scaled below
    with pytest.raises(ValidationError, match="meters_per_pixel"):
        model.generate(mask, 5, progress=False)
    sc = model.generate(mask, 10, Controls(population=4, meters_per_pixel=0.2), seed=0, progress=False)
    assert sc.x.max() <= 100 * 0.2 + 1e-6 and sc.y.min() >= 20 * 0.2 - 0.3 and sc.y.max() <= 40 * 0.2 + 0.3
    png = tmp_path / "mask.png"
    from PIL import Image

    Image.fromarray((mask * 255).astype(np.uint8)).save(png)
    sc2 = model.generate(str(png), 10, Controls(population=4), seed=0, progress=False, meters_per_pixel=0.2)
    assert np.array_equal(sc2.x, sc.x)
    sem = tmp_path / "campus.png"
    scenes.load("campus").save_semantic_image(sem)
    s3 = model.generate(sem, 4, Controls(population=3), seed=1, progress=False, meters_per_pixel=0.16)
    ref = model.generate(scenes.load("campus"), 4, Controls(population=3), seed=1, progress=False)
    assert np.array_equal(s3.x, ref.x)


def test_bad_arguments_are_crowdes_errors(model: CrowdES, tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match="duration"):
        model.generate("campus", -1, progress=False)
    with pytest.raises(ValidationError, match="invalid controls"):
        model.generate("campus", 5, {"populaton": 3}, progress=False)
    bad = tmp_path / "rgb.png"
    from PIL import Image

    Image.fromarray(np.full((10, 10, 3), (12, 34, 56), np.uint8)).save(bad)
    with pytest.raises(CrowdESError, match=r"colour \(12, 34, 56\)"):
        model.generate(bad, 5, meters_per_pixel=0.1, progress=False)
    with pytest.raises(CheckpointError, match="not a CrowdES checkpoint"):
        CrowdES.from_pretrained(tmp_path)
    with pytest.raises(ValidationError, match="CUDA"):
        if not __import__("torch").cuda.is_available():
            model.to("cuda")
        else:  # pragma: no cover - a GPU machine
            raise ValidationError("CUDA available")


def test_save_and_load_round_trip(model: CrowdES, small: CrowdScenario, tmp_path: Path) -> None:
    model.save_pretrained(tmp_path / "m")
    back = CrowdES.from_pretrained(tmp_path / "m")
    sc = back.generate("campus", 20, Controls(population=8), seed=3, progress=False)
    assert np.array_equal(sc.x, small.x)


def test_cli_generate_byte_identical(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    args = ["generate", "--duration", "10", "--seed", "5", "--population", "6", "--quiet"]
    assert main([*args, "--out", str(a), "--scene-out", str(tmp_path / "s.json")]) == 0
    assert main([*args, "--out", str(b)]) == 0
    assert a.read_bytes() == b.read_bytes()
    back = CrowdScenario.from_csv(a, fps=5)
    assert back.frame.max() == 49 and back.scene == "campus"
    s = Scene.from_json(tmp_path / "s.json")
    assert (s.width, s.height, s.length) == (400, 280, 50)
    px = tmp_path / "p.csv"
    assert main([*args, "--out", str(px), "--coords", "pixel"]) == 0
    pix = CrowdScenario.from_csv(px, fps=5, coords="pixel")
    assert np.allclose(pix.x * 0.16, back.x)
    capsys.readouterr()
    assert main(["generate", "--out", str(a), "--scene", "nowhere.png"]) == 2
    assert "nowhere.png" in capsys.readouterr().err


@pytest.mark.parametrize(("text", "expected"), [
    ('{"population": -3}', "field 'population', value '-3'"),
    ('{"populaton": 3}', "field 'populaton', value '3': Extra inputs are not permitted"),
    ('{"population": 3,\n bad', "line 2: invalid JSON"),
    ('[1, 2]', "expected a JSON object of Controls fields"),
])
def test_cli_generate_bad_controls_file(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                        text: str, expected: str) -> None:
    bad = tmp_path / "controls.json"
    bad.write_text(text)
    out = tmp_path / "a.csv"
    assert main(["generate", "--duration", "10", "--controls", str(bad), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(bad) in err and expected in err
    assert not out.exists()  # nothing half-written


def test_scene_json_missing_key_names_the_field(tmp_path: Path) -> None:
    from crowdes.errors import DataFormatError

    p = tmp_path / "scene.json"
    p.write_text('{"height": 10, "width": 10, "fps": 5}')
    with pytest.raises(DataFormatError, match="field 'homography_pixel_xy_to_world': missing required key") as e:
        Scene.from_json(p)
    assert e.value.column == "homography_pixel_xy_to_world" and e.value.path == str(p)


def test_cli_warning_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ctl = tmp_path / "late.json"
    ctl.write_text('{"agents": [{"pace": 1.2, "start_time": 50, "start": [4.0, 28.5], "end": [62.0, 37.0]}]}')
    assert main(["generate", "--duration", "10", "--controls", str(ctl), "--out", str(tmp_path / "a.csv"),
                 "--quiet", "--population", "2"]) == 0
    err = capsys.readouterr().err
    assert err == ("crowdes: warning: Controls.agents[0]: start_time at or after the end of the 10 s scenario; "
                   "it does not appear\n")


def test_cli_bad_output_path_fails_before_the_work(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    gone = tmp_path / "no_such_folder" / "a.csv"
    assert main(["generate", "--duration", "10", "--out", str(gone), "--quiet"]) == 2
    assert capsys.readouterr().err.strip() == f"crowdes: error: --out {gone}: the folder {gone.parent} does not exist"
    assert main(["generate", "--duration", "10", "--out", str(tmp_path), "--quiet"]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert main(["scenes", "export", "campus", "--png", str(tmp_path / "x" / "y.png")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("crowdes: error: ") and "y.png" in err and err.count("\n") == 1  # an OSError, one line


def test_a_loaded_model_pickles_and_generates_the_same(model: CrowdES) -> None:
    import pickle

    model.generate("campus", duration=10, seed=3, progress=False)  # the caches are full when it is pickled
    copy = pickle.loads(pickle.dumps(model))
    # the copy starts with empty caches, like a freshly loaded model
    a = CrowdES.from_pretrained().generate("campus", duration=20, seed=4, progress=False)
    b = copy.generate("campus", duration=20, seed=4, progress=False)
    assert a.n_rows > 0
    for k in ("agent_id", "agent_type", "frame", "x", "y"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
