"""Rendering crowds: animations (GIF / MP4) over the scene map, and occupancy heatmaps.

Frames are drawn with Pillow (fast, one image per frame); encoding uses
``imageio`` (GIF through Pillow, MP4 through ``imageio-ffmpeg``) and the heatmap
colour map comes from ``matplotlib``: ``pip install 'crowdes[viz]'``.

Agents are discs coloured by type (pedestrian, rider, vehicle) with fading
trails; the background is the scene's semantic map in soft colours (or a
binary walkable map, or plain grey without maps). Every frame carries a legend
of the agent types present (bottom right), a clock ``mm:ss`` from frame 0 (top
right) and a scale bar in metres (bottom left); ``annotate=False`` draws none.
The heatmap has a colour bar under the map, in agent-seconds per m^2 over the
tracks' duration (log scale), and the same scale bar.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from crowdes._limits import LimitError, as_int, as_number, check_count, check_memory
from crowdes._overlay import (
    TYPE_COLOURS,
    TYPE_NAMES,
    _draw_clock,
    _draw_legend,
    _draw_scale_bar,
    _font,
    _font_size,
    _metres_per_pixel,
    clock,
)
from crowdes.errors import CrowdESError, ValidationError
from crowdes.scenario import CrowdScenario
from crowdes.scene import Scene, SemanticClass

__all__ = [
    "ANIMATION_SUFFIXES",
    "DISPLAY_PALETTE",
    "HEATMAP_FORMATS",
    "TYPE_COLOURS",
    "TYPE_NAMES",
    "VizDependencyError",
    "background",
    "check_animation_options",
    "check_heatmap_options",
    "clock",
    "heatmap",
    "render_frames",
    "save_animation",
    "save_heatmap",
]


class VizDependencyError(CrowdESError, ImportError):
    """An optional rendering dependency is missing (``pip install 'crowdes[viz]'``)."""


DISPLAY_PALETTE: dict[SemanticClass, tuple[int, int, int]] = {
    SemanticClass.BUILDING: (176, 164, 148),
    SemanticClass.STRUCTURE: (120, 132, 150),
    SemanticClass.BUSH: (92, 140, 84),
    SemanticClass.GRASS: (178, 214, 150),
    SemanticClass.TREE: (120, 180, 104),
    SemanticClass.SIDEWALK: (232, 228, 218),
    SemanticClass.ROAD: (150, 150, 156),
}
"""Soft display colours of the semantic classes (not the colour-coded input palette)."""



ANIMATION_SUFFIXES = (".gif", ".mp4")
"""File suffixes :func:`save_animation` writes (the format follows the suffix)."""

HEATMAP_FORMATS = {".png": "PNG", ".jpg": "JPEG", ".jpeg": "JPEG", ".bmp": "BMP", ".tif": "TIFF", ".tiff": "TIFF"}
"""File suffix -> Pillow format of :func:`save_heatmap` (the format follows the suffix)."""

# bytes per output pixel of one drawn frame (the background copy, the RGBA draw, the RGB result)
_FRAME_BYTES_PER_PIXEL = 16
# bytes per scene pixel of a heatmap (counts, the smoothed map, log scale, RGBA colours, blend)
_HEATMAP_BYTES_PER_PIXEL = 120


def _check_scale(scale: float | None) -> float | None:
    if scale is None:
        return None
    v = as_number(scale, "scale")
    if not v > 0:
        raise ValidationError(f"scale must be a positive number of output pixels per scene pixel, got {scale!r}")
    return v


def check_animation_options(path: str | Path, *, max_frames: int | None = None, scale: float | None = None,
                            trail_s: float = 2.0, speed: float = 1.0) -> Path:
    """Validate :func:`save_animation`'s options before any work (the CLI calls it before reading the tracks).

    Raises:
        ValidationError: a suffix other than .gif / .mp4, ``max_frames`` < 1 or not a
            whole number, ``scale`` or ``speed`` not positive, ``trail_s`` negative
            (each names the option and the value).
    """
    p = Path(path)
    if p.suffix.lower() not in ANIMATION_SUFFIXES:
        raise ValidationError(f"{p}: the animation must be a .gif or .mp4 file (got suffix {p.suffix!r})")
    if max_frames is not None and as_int(max_frames, "max_frames") < 1:
        raise ValidationError(f"max_frames must be >= 1 frame, got {max_frames!r}")
    _check_scale(scale)
    if not as_number(trail_s, "trail_s") >= 0:
        raise ValidationError(f"trail_s must be >= 0 seconds, got {trail_s!r}")
    if not as_number(speed, "speed") > 0:
        raise ValidationError(f"speed must be positive, got {speed!r}")
    return p


def check_heatmap_options(path: str | Path, *, scale: float | None = None) -> Path:
    """Validate :func:`save_heatmap`'s path (suffix in :data:`HEATMAP_FORMATS`) and ``scale`` before any work.

    Raises:
        ValidationError: an unknown suffix or a non-positive ``scale``.
    """
    p = Path(path)
    if p.suffix.lower() not in HEATMAP_FORMATS:
        raise ValidationError(
            f"{p}: unknown heatmap image suffix {p.suffix!r}; expected one of {', '.join(HEATMAP_FORMATS)}"
        )
    _check_scale(scale)
    return p


def _out_size(scene: Scene, scale: float) -> tuple[int, int]:
    """(height, width) of a frame at ``scale``, checked against the render pixel limit."""
    h, w = max(1, round(scene.height * scale)), max(1, round(scene.width * scale))
    check_count(float(h) * float(w), "max_render_pixels",
                f"a {w} x {h} output frame (scene {scene.width} x {scene.height} px at scale {scale:g})")
    return h, w


def _need(module: str) -> Any:
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise VizDependencyError(
            f"rendering needs {module.split('.')[0]!r}: pip install 'crowdes[viz]'"
        ) from None


def background(scene: Scene, *, scale: float = 1.0) -> np.ndarray[Any, np.dtype[np.uint8]]:
    """(H', W', 3) uint8 map image of ``scene`` (nearest-neighbour upscaled by ``scale``).

    Raises:
        ValidationError: ``scale`` not positive; LimitError: the output over the
            render pixel limit (``CROWDES_MAX_RENDER_PIXELS``, 16.8 Mpx) or the memory limit.
    """
    if scene.semantic is not None and scene.semantics_known:
        lut = np.zeros((256, 3), np.uint8)
        for k, v in DISPLAY_PALETTE.items():
            lut[int(k)] = v
        img = lut[scene.semantic]
    elif scene.walkable is not None:
        img = np.where(scene.walkable[..., None], np.uint8(235), np.uint8(120)).repeat(3, axis=2).astype(np.uint8)
    else:
        img = np.full((scene.height, scene.width, 3), 220, np.uint8)
    scale = float(_check_scale(scale) or 1.0)
    if scale != 1.0:
        h, w = _out_size(scene, scale)
        check_memory(3.0 * h * w, f"a {w} x {h} background")
        rows = np.minimum((np.arange(h) / scale).astype(np.int64), scene.height - 1)
        cols = np.minimum((np.arange(w) / scale).astype(np.int64), scene.width - 1)
        img = img[rows][:, cols]
    return np.ascontiguousarray(img)


def _default_scale(scene: Scene) -> float:
    return float(min(2.0, max(1.0, 800.0 / scene.width)))


def _pixel_tracks(tracks: CrowdScenario, scene: Scene) -> CrowdScenario:
    return tracks.to_pixels(scene) if tracks.coords == "world" else tracks


def render_frames(
    tracks: CrowdScenario,
    scene: Scene,
    *,
    trail_s: float = 2.0,
    scale: float | None = None,
    radius_m: float = 0.35,
    frames: range | None = None,
    annotate: bool = True,
) -> Iterator[np.ndarray[Any, np.dtype[np.uint8]]]:
    """Yield one (H', W', 3) uint8 image per frame of ``tracks``.

    Args:
        tracks: World-metre or pixel tracks of the scene.
        scene: The scene (calibration and map).
        trail_s: Length of the fading trails in seconds (0: none).
        scale: Output pixels per scene pixel (default: about 800 px wide at most 2x).
        radius_m: Agent disc radius in metres (at least 2 output pixels).
        frames: Frames to draw (default ``range(tracks.n_frames)``).
        annotate: Draw the legend (agent types present), the clock (``mm:ss``
            from frame 0 at ``tracks.fps``) and the scale bar (metres).
    """
    from PIL import Image, ImageDraw

    px = _pixel_tracks(tracks, scene)
    scale = _default_scale(scene) if scale is None else float(_check_scale(scale) or 1.0)
    oh, ow = _out_size(scene, scale)
    check_memory(float(oh) * ow * _FRAME_BYTES_PER_PIXEL, f"drawing {ow} x {oh} frames")
    bg = background(scene, scale=scale)
    mpp = _metres_per_pixel(scene)
    font = _font(_font_size(ow))
    if annotate:  # the static parts once, into the background
        base = Image.fromarray(bg).convert("RGBA")
        layer = Image.new("RGBA", base.size, (0, 0, 0, 0))
        ld = ImageDraw.Draw(layer, "RGBA")
        _draw_scale_bar(ld, (ow, oh), mpp / scale, font)
        _draw_legend(ld, (ow, oh), sorted(int(t) for t in np.unique(px.agent_type)), font)
        bg = np.asarray(Image.alpha_composite(base, layer).convert("RGB"))
    rad = max(2.0, radius_m / mpp * scale)
    trail = max(0, round(trail_s * tracks.fps))
    order = np.argsort(px.frame, kind="stable")
    fr_sorted = px.frame[order]
    xy = np.column_stack([px.x, px.y])[order] * scale
    ids = px.agent_id[order]
    types = px.agent_type[order]
    rng = frames if frames is not None else range(px.n_frames)
    for f in rng:
        im = Image.fromarray(bg.copy())
        dr = ImageDraw.Draw(im, "RGBA")
        if trail:
            a, b = np.searchsorted(fr_sorted, [f - trail, f + 1])
            seg_ids = ids[a:b]
            seg_xy = xy[a:b]
            seg_fr = fr_sorted[a:b]
            seg_ty = types[a:b]
            o = np.lexsort((seg_fr, seg_ids))
            seg_ids, seg_xy, seg_fr, seg_ty = seg_ids[o], seg_xy[o], seg_fr[o], seg_ty[o]
            same = (seg_ids[1:] == seg_ids[:-1]) & (seg_fr[1:] == seg_fr[:-1] + 1)
            for k in np.flatnonzero(same).tolist():
                age = (f - seg_fr[k + 1]) / max(trail, 1)
                col = (*TYPE_COLOURS.get(int(seg_ty[k]), (0, 0, 0)), int(200 * (1 - age)))
                dr.line([tuple(seg_xy[k]), tuple(seg_xy[k + 1])], fill=col, width=max(1, round(rad / 2)))
        a, b = np.searchsorted(fr_sorted, [f, f + 1])
        for (x, y), t in zip(xy[a:b].tolist(), types[a:b].tolist(), strict=True):
            dr.ellipse([x - rad, y - rad, x + rad, y + rad], fill=(*TYPE_COLOURS.get(int(t), (0, 0, 0)), 255),
                       outline=(30, 30, 30, 255))
        if annotate:
            _draw_clock(dr, (ow, oh), clock(f, tracks.fps), font)
        yield np.asarray(im.convert("RGB"))


def save_animation(
    tracks: CrowdScenario,
    scene: Scene,
    path: str | Path,
    *,
    trail_s: float = 2.0,
    speed: float = 1.0,
    max_frames: int | None = None,
    scale: float | None = None,
    progress: bool = False,
    annotate: bool = True,
) -> Path:
    """Write an animated GIF or an MP4 (by the file suffix) of ``tracks`` over the scene.

    Args:
        tracks: World-metre or pixel tracks.
        scene: The scene.
        path: ``*.gif`` or ``*.mp4``.
        trail_s: Trail length in seconds.
        speed: Playback speed (1 = real time; GIF frame delays are 10 ms steps).
        max_frames: Draw at most this many frames from frame 0 (>= 1).
        scale: Output pixels per scene pixel (> 0).
        progress: Show a progress bar.
        annotate: Legend, clock and scale bar on every frame (see :func:`render_frames`).

    Raises:
        VizDependencyError: imageio (or imageio-ffmpeg for MP4) missing.
        ValidationError: unknown suffix, empty tracks, a bad option (see
            :func:`check_animation_options`).
        LimitError: more frames than ``CROWDES_MAX_RENDER_FRAMES`` (100,000), an
            output frame over ``CROWDES_MAX_RENDER_PIXELS``, or a GIF over the
            memory limit (the GIF writer holds every frame), all before drawing.
    """
    p = check_animation_options(path, max_frames=max_frames, scale=scale, trail_s=trail_s, speed=speed)
    suffix = p.suffix.lower()
    if tracks.n_rows == 0:
        raise ValidationError("nothing to render: the tracks are empty")
    n = tracks.n_frames if max_frames is None else min(tracks.n_frames, int(max_frames))
    try:
        check_count(n, "max_render_frames", f"the animation ({tracks.n_frames} frames in the tracks)")
    except LimitError as exc:
        raise LimitError(f"{exc}; or render the first N frames with max_frames (--max-frames N)") from None
    oh, ow = _out_size(scene, _default_scale(scene) if scale is None else float(scale))
    if suffix == ".gif":  # the GIF writer holds every frame until it closes the file
        check_memory(float(n) * oh * ow * 3, f"a GIF of {n} frames of {ow} x {oh} px")
    iio = _need("imageio.v2")
    frames = render_frames(tracks, scene, trail_s=trail_s, scale=scale, frames=range(n), annotate=annotate)
    from tqdm import tqdm

    it = tqdm(frames, total=n, desc="render", unit="frame", disable=not progress, mininterval=0.5)
    play_fps = tracks.fps * speed
    if suffix == ".gif":
        duration_ms = max(20, round(1000.0 / play_fps / 10) * 10)
        with iio.get_writer(p, mode="I", duration=duration_ms, loop=0) as wr:
            for im in it:
                wr.append_data(im)
    else:
        _need("imageio_ffmpeg")
        with iio.get_writer(p, fps=play_fps, codec="libx264", quality=7, macro_block_size=16) as wr:
            for im in it:
                wr.append_data(_pad16(im))
    return p


def _pad16(im: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    h, w = im.shape[:2]
    ph, pw = (-h) % 16, (-w) % 16
    return np.pad(im, ((0, ph), (0, pw), (0, 0)), mode="edge") if ph or pw else im


def heatmap(tracks: CrowdScenario, scene: Scene, *, sigma_m: float = 0.5) -> np.ndarray[Any, np.dtype[np.float64]]:
    """(H, W) occupancy density: agent-seconds per square metre, Gaussian-smoothed.

    Each row of ``tracks`` counts ``1 / fps`` seconds at its pixel; the map is
    divided by the pixel area so that it integrates (over m^2) to the total
    agent-seconds inside the image.
    """
    from scipy.ndimage import gaussian_filter

    check_memory(float(scene.height) * scene.width * _HEATMAP_BYTES_PER_PIXEL,
                 f"a heatmap of the {scene.width} x {scene.height} px scene")
    px = _pixel_tracks(tracks, scene)
    col = np.floor(px.x + 0.5).astype(np.int64)
    row = np.floor(px.y + 0.5).astype(np.int64)
    ok = (col >= 0) & (row >= 0) & (col < scene.width) & (row < scene.height)
    counts = np.zeros((scene.height, scene.width))
    np.add.at(counts, (row[ok], col[ok]), 1.0 / tracks.fps)
    area = float(abs(np.linalg.det(scene.homography[:2, :2]))) or 1.0  # m^2 per pixel (nadir)
    mpp = math.sqrt(area)
    if sigma_m > 0:
        counts = gaussian_filter(counts, sigma_m / mpp, mode="constant")
    out: np.ndarray[Any, np.dtype[np.float64]] = counts / area
    return out


def _tick(v: float) -> str:
    return "0" if v == 0 else f"{v:.2g}" if v < 1000 else f"{v:.3g}"


def _colour_bar(width: int, cmap: Any, to_value: Any, title: str, font: Any) -> Any:
    """A strip ``width`` px wide: the colour map left to right, 5 ticks labelled by ``to_value(v)``, a title."""
    from PIL import Image, ImageDraw

    fs = font.size if hasattr(font, "size") else 11
    pad = max(4, fs // 2)
    bar_h = max(6, fs)
    strip = Image.new("RGB", (width, 3 * pad + bar_h + 2 * fs + pad), (255, 255, 255))
    x0, x1 = 2 * pad, width - 2 * pad
    n = max(1, x1 - x0)
    ramp = (np.asarray(cmap(np.linspace(0.0, 1.0, n)))[:, :3] * 255).astype(np.uint8)
    strip.paste(Image.fromarray(np.repeat(ramp[None], bar_h, axis=0)), (x0, pad))
    dr = ImageDraw.Draw(strip)
    dr.rectangle([x0, pad, x0 + n, pad + bar_h], outline=(25, 25, 25))
    y = pad + bar_h
    for k, v in enumerate((0.0, 0.25, 0.5, 0.75, 1.0)):
        x = x0 + v * n
        dr.line([(x, y), (x, y + pad // 2 + 1)], fill=(25, 25, 25))
        anchor = "la" if k == 0 else "ra" if k == 4 else "ma"
        dr.text((x, y + pad // 2 + 2), _tick(float(to_value(v))), fill=(25, 25, 25), font=font, anchor=anchor)
    dr.text((width / 2, y + pad + fs + 2), title, fill=(25, 25, 25), font=font, anchor="ma")
    return strip


def save_heatmap(tracks: CrowdScenario, scene: Scene, path: str | Path, *, sigma_m: float = 0.5,
                 scale: float | None = None, annotate: bool = True) -> Path:
    """Write an image of the occupancy density (``magma`` colour map, log scale) over the map.

    The format follows the suffix (:data:`HEATMAP_FORMATS`: .png, .jpg, .bmp, .tif). With
    ``annotate`` (default) the map has a scale bar (metres) and a colour bar under it whose ticks are
    the density of :func:`heatmap`: agent-seconds spent per m^2 over the tracks' duration (the time
    the agents spent there; divided by the duration it is the mean number of agents per m^2).

    Raises:
        ValidationError: an unknown suffix or a non-positive ``scale`` (before any work).
        LimitError: the output over the render pixel limit or the memory limit.
    """
    p = check_heatmap_options(path, scale=scale)
    scale = _default_scale(scene) if scale is None else float(scale)
    oh, ow = _out_size(scene, scale)
    mpl = _need("matplotlib")
    from PIL import Image, ImageDraw

    d = heatmap(tracks, scene, sigma_m=sigma_m)
    ref = max(float(np.percentile(d[d > 0], 50)) if (d > 0).any() else 1.0, 1e-12)
    v = np.log1p(d / ref)
    top = max(float(v.max()), 1e-12)
    v = v / top
    cmap = mpl.colormaps["magma"]
    rgba = cmap(v)
    bg = background(scene).astype(np.float64) / 255.0
    alpha = np.clip(v * 1.5, 0.0, 0.85)[..., None]
    img = (1 - alpha) * bg + alpha * rgba[..., :3]
    out = Image.fromarray((img * 255).astype(np.uint8))
    if scale != 1.0:
        out = out.resize((ow, oh), Image.Resampling.NEAREST)
    if annotate:
        font = _font(_font_size(ow))
        dr = ImageDraw.Draw(out, "RGBA")
        _draw_scale_bar(dr, (ow, oh), _metres_per_pixel(scene) / scale, font)
        secs = tracks.n_frames / tracks.fps if tracks.n_rows else 0.0
        title = f"occupancy: agent-seconds per m^2 over {secs:.4g} s (log scale)"
        bar = _colour_bar(ow, cmap, lambda x: ref * math.expm1(x * top) if top > 1e-12 else 0.0, title, font)
        full = Image.new("RGB", (ow, oh + bar.height), (255, 255, 255))
        full.paste(out, (0, 0))
        full.paste(bar, (0, oh))
        out = full
    out.save(p, format=HEATMAP_FORMATS[p.suffix.lower()])
    return p
