"""``crowdes._limits`` and the library checks built on it (issue 20): sizes checked before allocation,
strict numbers, physical ranges, strict JSON."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from crowdes import CrowdScenario
from crowdes._limits import (
    LimitError,
    as_int,
    as_number,
    check_cells,
    check_count,
    check_memory,
    check_range,
    limit,
    max_memory_bytes,
    memory_limit,
)
from crowdes.errors import DataFormatError, MetricError, SceneError, ValidationError
from crowdes.metrics import MetricReport, collision_rate, dtw_distance, evaluate
from crowdes.scene import Scene, read_image


def _walks(n: int = 3, shift: float = 0.0, scale: float = 1.0) -> CrowdScenario:
    ids = np.repeat(np.arange(n), 12)
    f = np.tile(np.arange(12), n)
    return CrowdScenario.from_arrays(ids, f, (f * 0.3 + shift) * scale, ids * 2.0 * scale + 1, fps=5)


# ------------------------------------------------------------------ numbers
@pytest.mark.parametrize("v", [3, 3.5, np.int64(3), np.float32(2.5), np.uint8(7), np.float64(1e300)])
def test_as_number_accepts_numbers_and_numpy_scalars(v: object) -> None:
    assert as_number(v, "x") == float(v)  # type: ignore[arg-type]


@pytest.mark.parametrize("v", [True, False, np.bool_(True), "5", b"5", None, [1], {"a": 1}, 1j])
def test_as_number_refuses_non_numbers(v: object) -> None:
    with pytest.raises(ValidationError, match=r"^x must be a number"):
        as_number(v, "x")


@pytest.mark.parametrize("v", [math.nan, math.inf, -math.inf, np.float64("nan")])
def test_as_number_refuses_non_finite(v: float) -> None:
    with pytest.raises(ValidationError, match=r"^x must be a finite number"):
        as_number(v, "x")


def test_as_int() -> None:
    assert as_int(np.int64(10), "n") == 10 and as_int(600.0, "n") == 600 and as_int(2**70, "n") == 2**70
    for bad in (2.5, True, "3", np.bool_(False)):
        with pytest.raises(ValidationError, match=r"^n must be"):
            as_int(bad, "n")


def test_check_range_names_the_range() -> None:
    assert check_range(np.float32(0.5), "mpp", 0.001, 100) == 0.5
    with pytest.raises(ValidationError, match=r"mpp must be in \[0.001, 100\] m/px, got 1000"):
        check_range(1000, "mpp", 0.001, 100, unit="m/px")
    with pytest.raises(ValidationError, match=r"\(0, inf\]"):
        check_range(0.0, "d", 0.0, None, lo_open=True)


# ------------------------------------------------------------------ budgets and overrides
def test_memory_limit_default_env_and_context(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("CROWDES_MAX_MEMORY", raising=False)
    assert max_memory_bytes() == 4_000_000_000
    monkeypatch.setenv("CROWDES_MAX_MEMORY", "0.5")
    assert max_memory_bytes() == 500_000_000
    with memory_limit(2):
        assert max_memory_bytes() == 2_000_000_000
        with memory_limit(None):
            assert max_memory_bytes() == 2_000_000_000
    assert max_memory_bytes() == 500_000_000
    for bad in ("lots", "-1", "nan", "0"):
        monkeypatch.setenv("CROWDES_MAX_MEMORY", bad)
        with pytest.raises(ValidationError, match="CROWDES_MAX_MEMORY"):
            max_memory_bytes()
    with pytest.raises(ValidationError, match="--max-memory"), memory_limit(0):
        pass


def test_check_memory_and_cells_name_value_and_limit() -> None:
    check_memory(1e9, "ok")
    with pytest.raises(LimitError, match=r"^big needs about 5 TB, over the memory limit 4 GB \(raise it with"):
        check_memory(5e12, "big")
    with pytest.raises(LimitError, match=r"grid \(1e\+12 cells\)"):
        check_cells(1e12, "grid")
    with pytest.raises(LimitError):
        check_memory(math.nan, "nan")


def test_check_count_env_override(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(LimitError, match=r"population is 5,000 agents, over the limit of 1,000 agents"):
        check_count(5000, "max_population", "population")
    monkeypatch.setenv("CROWDES_MAX_POPULATION", "10000")
    assert limit("max_population") == 10000
    check_count(5000, "max_population", "population")


# ------------------------------------------------------------------ Scene
@pytest.mark.parametrize(("kw", "needle"), [
    ({"fps": True}, "Scene.fps must be a number"), ({"fps": "5"}, "Scene.fps must be a number"),
    ({"fps": 0}, r"Scene.fps must be in \[0.001"), ({"height": "abc"}, "Scene.height must be a number"),
    ({"width": 10**12}, "CROWDES_MAX_SCENE_SIDE"), ({"length": True}, "Scene.length must be a number"),
    ({"length": -1}, "non-negative"), ({"height": 2.5}, "whole number"),
    ({"homography": [[1, 0], [0, 1, 0], [0, 0, 1]]}, "3x3 array of numbers"),
])
def test_scene_constructor_strict(kw: dict[str, object], needle: str) -> None:
    base: dict[str, object] = {"height": 10, "width": 20}
    base.update(kw)
    with pytest.raises(SceneError, match=needle):
        Scene(**base)  # type: ignore[arg-type]


def test_scene_accepts_numpy_scalars() -> None:
    s = Scene(height=np.int64(10), width=np.uint16(20), fps=np.float32(2.5), length=np.int32(7))
    assert (s.height, s.width, s.fps, s.length) == (10, 20, 2.5, 7)
    assert type(s.height) is int and type(s.fps) is float and type(s.length) is int


@pytest.mark.parametrize("mpp", [1000, 0.0001, 0, -1, math.nan, True, "0.1"])
def test_meters_per_pixel_range(mpp: object) -> None:
    with pytest.raises(SceneError, match="meters_per_pixel must be"):
        Scene.from_meters_per_pixel(10, 10, mpp)  # type: ignore[arg-type]
    with pytest.raises(SceneError, match="meters_per_pixel must be"):
        Scene.from_walkable(np.ones((4, 4), bool), meters_per_pixel=mpp)  # type: ignore[arg-type]


def test_meters_per_pixel_range_edges_accepted() -> None:
    assert Scene.from_meters_per_pixel(4, 4, 0.001).homography[0, 0] == 0.001
    assert Scene.from_meters_per_pixel(4, 4, np.float64(100)).homography[0, 0] == 100


def test_scene_json_round_trip_unchanged(tmp_path: Path) -> None:
    s = Scene.from_meters_per_pixel(40, 60, 0.05, fps=2.5, length=30, name="x")
    s.to_json(tmp_path / "s.json")
    t = Scene.from_json(tmp_path / "s.json")
    assert t.to_dict() == s.to_dict()


# ------------------------------------------------------------------ images
def test_image_pixel_limit_is_an_overridable_number(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = tmp_path / "m.png"
    Image.fromarray(np.zeros((30, 40), np.uint8)).save(p)
    monkeypatch.setenv("CROWDES_MAX_IMAGE_PIXELS", "1000")
    with pytest.raises(DataFormatError, match=r"m.png: image is 40 x 30 = 1,200 pixels, over the limit of 1,000"):
        read_image(p)
    monkeypatch.setenv("CROWDES_MAX_IMAGE_PIXELS", "2000")
    assert read_image(p).shape == (30, 40, 3)


# ------------------------------------------------------------------ metrics
def test_evaluate_length_over_the_budget_is_refused_before_allocation() -> None:
    g = _walks()
    with pytest.raises(LimitError, match="length 1000000000000 frames"):
        evaluate(g, g, extent=(0, 10, 0, 10), length=10**12)
    with pytest.raises(MetricError, match="length must be a number"):
        evaluate(g, g, extent=(0, 10, 0, 10), length=True)  # type: ignore[arg-type]
    assert evaluate(g, _walks(shift=0.5), extent=(0, 10, 0, 10), length=np.int64(12)).diversity > 0


def test_evaluate_resample_over_the_budget_is_refused() -> None:
    g = _walks()
    with memory_limit(1e-6):
        with pytest.raises(LimitError, match=r"resampling generated from 5 to 10000 fps \(6.6e\+04 rows\)"):
            evaluate(g, g, extent=(0, 10, 0, 10), resample_fps=10_000)
    with pytest.raises(MetricError, match="resample_fps must be in"):
        evaluate(g, g, extent=(0, 10, 0, 10), resample_fps=1e9)


def test_absurd_coordinates_are_refused_not_garbage() -> None:
    # records refuse |coordinate| > 1e8 m (crowdes.params.MAX_COORDINATE); the metrics refuse > 1e7 m
    bad = _walks(scale=5e6)
    with pytest.raises(MetricError, match=r"generated: agent \d+ at frame \d+ is at .* beyond the 1e\+07 m"):
        evaluate(bad, _walks(), extent=(0, 10, 0, 10))
    with pytest.raises(MetricError, match=r"generated: agent \d+ at frame"):
        dtw_distance(bad, _walks())
    with pytest.raises(MetricError, match="scenario: agent"):
        collision_rate(bad)


def test_outside_extent_warns_with_the_count() -> None:
    far = _walks(shift=1000.0)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        evaluate(far, _walks(), extent=(0, 10, 0, 10))
    msgs = [str(w.message) for w in rec]
    assert any("generated: 36 of 36 points (100.0%) lie outside the scene extent" in m for m in msgs), msgs
    assert not any(m.startswith("reference") for m in msgs)


def test_grid_bounded() -> None:
    g = _walks()
    for grid in (0, 1001, True, 2.5):
        with pytest.raises(MetricError, match="grid must be"):
            evaluate(g, g, extent=(0, 10, 0, 10), grid=grid)  # type: ignore[arg-type]


def test_report_json_is_strict() -> None:
    r = evaluate(_walks(), _walks(shift=0.4), extent=(0, 10, 0, 10))
    assert json.loads(r.to_json()) == r.to_dict()
    bad = MetricReport(**{**r.to_dict(), "dtw": math.inf})
    with pytest.raises(MetricError, match="dtw is inf"):
        bad.to_json()


# ------------------------------------------------------------------ render
def test_render_options_checked_before_work(tmp_path: Path) -> None:
    from crowdes.render import (
        background,
        check_animation_options,
        check_heatmap_options,
        save_animation,
        save_heatmap,
    )

    scene = Scene.from_walkable(np.ones((20, 30), bool), meters_per_pixel=0.5)
    tr = _walks()
    for kw, needle in (({"max_frames": 0}, "max_frames must be >= 1"), ({"scale": -1}, "scale must be a positive"),
                       ({"scale": 0}, "scale must be a positive"), ({"speed": 0}, "speed must be positive"),
                       ({"trail_s": -1}, "trail_s must be >= 0")):
        with pytest.raises(ValidationError, match=needle):
            save_animation(tr, scene, tmp_path / "a.gif", **kw)  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match=r"unknown heatmap image suffix '\.gifx'"):
        save_heatmap(tr, scene, tmp_path / "h.gifx")
    with pytest.raises(ValidationError, match="scale must be a positive"):
        background(scene, scale=0)
    with pytest.raises(LimitError, match="CROWDES_MAX_RENDER_PIXELS"):
        background(scene, scale=1000)
    check_animation_options("x.MP4")
    check_heatmap_options("x.TIFF")
    assert not list(tmp_path.iterdir())


def test_render_frame_limit_and_first_frames(tmp_path: Path) -> None:
    from crowdes.render import save_animation

    scene = Scene.from_walkable(np.ones((20, 30), bool), meters_per_pixel=0.5)
    far = CrowdScenario.from_arrays([0, 0], [0, 10_000_000], [1.0, 2.0], [1.0, 1.0], fps=5)
    with pytest.raises(LimitError, match="10000001 frames in the tracks"):
        save_animation(far, scene, tmp_path / "a.gif")
    out = save_animation(far, scene, tmp_path / "a.gif", max_frames=2)
    with Image.open(out) as im:
        assert im.n_frames == 2
