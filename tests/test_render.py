"""Rendering: frames, GIF/MP4 encoding, occupancy heatmaps, ``crowdes render``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from crowdes import CrowdScenario, Scene, SemanticClass, scenes
from crowdes.cli import main
from crowdes.errors import ValidationError
from crowdes.render import (
    DISPLAY_PALETTE,
    TYPE_COLOURS,
    background,
    heatmap,
    render_frames,
    save_animation,
    save_heatmap,
)


def _tracks() -> CrowdScenario:
    f = np.arange(20)
    return CrowdScenario.from_arrays(
        agent_id=np.r_[np.zeros(20), np.ones(20)], frame=np.r_[f, f],
        x=np.r_[5.0 + 0.2 * f, 40.0 - 0.3 * f], y=np.r_[np.full(20, 22.4), np.full(20, 37.0)],
        agent_type=np.r_[np.zeros(20), np.full(20, 2)], fps=5, scene="campus",
    )


def test_background_uses_display_palette() -> None:
    s = scenes.load("campus")
    img = background(s)
    assert img.shape == (s.height, s.width, 3)
    r, c = int(5 / 0.16), int(10 / 0.16)  # inside the library
    assert tuple(img[r, c]) == DISPLAY_PALETTE[SemanticClass.BUILDING]
    big = background(s, scale=2.0)
    assert big.shape == (2 * s.height, 2 * s.width, 3) and tuple(big[2 * r, 2 * c]) == tuple(img[r, c])
    mask = Scene.from_walkable(np.eye(4, dtype=bool), meters_per_pixel=1.0)
    assert tuple(background(mask)[0, 0]) == (235, 235, 235) and tuple(background(mask)[0, 1]) == (120, 120, 120)


def test_frames_draw_agents_in_type_colours() -> None:
    s = scenes.load("campus")
    frames = list(render_frames(_tracks(), s, scale=1.0, frames=range(3)))
    assert len(frames) == 3 and frames[0].shape == (s.height, s.width, 3)
    # agent 0 (pedestrian) at (5.4 m, 22.4 m) in frame 2; agent 1 (vehicle) at (39.4, 37)
    assert tuple(frames[2][round(22.4 / 0.16), round(5.4 / 0.16)]) == TYPE_COLOURS[0]
    assert tuple(frames[2][round(37.0 / 0.16), round(39.4 / 0.16)]) == TYPE_COLOURS[2]
    # nothing drawn where no agent is
    assert tuple(frames[2][10, 10]) == tuple(background(s, scale=1.0)[10, 10])


def test_gif_and_mp4(tmp_path: Path) -> None:
    import imageio.v2 as iio

    s = scenes.load("campus")
    gif = save_animation(_tracks(), s, tmp_path / "c.gif", scale=0.5)
    back = iio.mimread(gif)
    assert len(back) == 20 and back[0].shape[:2] == (140, 200)
    mp4 = save_animation(_tracks(), s, tmp_path / "c.mp4", max_frames=10)
    assert mp4.stat().st_size > 1000
    with pytest.raises(ValidationError, match=r"\.gif or \.mp4"):
        save_animation(_tracks(), s, tmp_path / "c.avi")


def test_heatmap_is_a_density_in_agent_seconds_per_m2() -> None:
    s = scenes.load("campus")
    t = _tracks()
    d = heatmap(t, s, sigma_m=0.0)
    assert d.sum() * 0.16**2 == pytest.approx(t.n_rows / t.fps)
    smooth = heatmap(t, s, sigma_m=0.5)
    assert smooth.sum() * 0.16**2 == pytest.approx(t.n_rows / t.fps, rel=1e-3)
    assert smooth[round(22.4 / 0.16), round(6.0 / 0.16)] > 0 and smooth[5, 5] == 0


def test_cli_render(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv = tmp_path / "t.csv"
    _tracks().to_csv(csv)
    gif, png = tmp_path / "o.gif", tmp_path / "h.png"
    assert main(["render", str(csv), "--scene", "campus", "--out", str(gif), "--heatmap", str(png),
                 "--quiet", "--scale", "0.5"]) == 0
    assert gif.stat().st_size > 0 and png.stat().st_size > 0
    from PIL import Image

    w, h = Image.open(png).size
    assert w == 200 and h > 140  # the map, then its colour bar
    assert main(["render", str(csv), "--scene", "campus"]) == 2
    assert "--out" in capsys.readouterr().err
    save_heatmap(_tracks(), scenes.load("campus"), tmp_path / "h2.png")


def test_clock_and_scale_bar_lengths() -> None:
    from crowdes._overlay import _bar_metres, clock

    assert (clock(0, 5), clock(149, 5), clock(300, 5), clock(5 * 3600 + 5 * 61, 5)) == (
        "00:00", "00:29", "01:00", "1:01:01")
    assert clock(25, 25) == "00:01"
    assert (_bar_metres(16.0), _bar_metres(3.0), _bar_metres(0.7), _bar_metres(100.0)) == (10.0, 2.0, 0.5, 100.0)


def test_frames_carry_a_legend_a_clock_and_a_scale_bar() -> None:
    s = scenes.load("campus")
    on = next(iter(render_frames(_tracks(), s, scale=1.0, frames=range(2, 3))))
    off = next(iter(render_frames(_tracks(), s, scale=1.0, frames=range(2, 3), annotate=False)))
    h, w = on.shape[:2]
    diff = (on != off).any(axis=2)
    assert diff.any()
    assert not diff[h // 4: 3 * h // 4, w // 4: 3 * w // 4].any()  # the middle of the map is untouched
    ink = (on < 90).all(axis=2) & ~(off < 90).all(axis=2)  # dark text and bars drawn over the map
    assert ink[h - h // 5:, : w // 3].any()  # the scale bar (and its label), bottom left
    assert ink[: h // 5, w - w // 3:].any()  # the clock, top right
    legend = on[h - h // 4:, w - w // 3:].reshape(-1, 3)
    colours = {tuple(int(v) for v in c) for c in legend}
    assert TYPE_COLOURS[0] in colours and TYPE_COLOURS[2] in colours  # the types present ...
    assert TYPE_COLOURS[1] not in colours  # ... only


def test_heatmap_has_a_colour_bar_under_the_map(tmp_path: Path) -> None:
    import matplotlib
    from PIL import Image

    s = scenes.load("campus")
    p = save_heatmap(_tracks(), s, tmp_path / "h.png", scale=1.0)
    plain = save_heatmap(_tracks(), s, tmp_path / "p.png", scale=1.0, annotate=False)
    im = np.asarray(Image.open(p).convert("RGB"))
    assert np.asarray(Image.open(plain)).shape[:2] == (s.height, s.width)
    assert im.shape[1] == s.width and im.shape[0] > s.height + 20
    strip = im[s.height:]
    cmap = matplotlib.colormaps["magma"]
    lo = tuple(int(v) for v in (np.asarray(cmap(0.0))[:3] * 255).astype(np.uint8))
    hi = tuple(int(v) for v in (np.asarray(cmap(1.0))[:3] * 255).astype(np.uint8))
    row = strip[strip.shape[0] // 6 + 2]  # a row through the ramp
    found = {tuple(int(v) for v in c) for c in row}
    assert lo in found and hi in found
