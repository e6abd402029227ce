"""The annotations drawn over rendered frames: type legend, clock, scale bar (Pillow)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from crowdes.scene import Scene

__all__ = ["TYPE_COLOURS", "TYPE_NAMES", "clock"]

TYPE_COLOURS = {0: (214, 39, 40), 1: (31, 119, 180), 2: (255, 127, 14)}
"""RGB per agent type: pedestrian red, rider blue, vehicle orange."""

TYPE_NAMES = {0: "pedestrian", 1: "rider", 2: "vehicle"}
"""Legend label per agent type."""

_INK = (25, 25, 25, 255)
_PAPER = (255, 255, 255, 200)


def _font(size: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # pragma: no cover - Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


def _font_size(width: int) -> int:
    return int(min(28, max(10, round(width / 55))))


def _metres_per_pixel(scene: Scene) -> float:
    """Metres per scene pixel at the image's scale (nadir approximation of the homography)."""
    return float(np.sqrt(abs(np.linalg.det(scene.homography[:2, :2])))) or 1.0


def _bar_metres(max_m: float) -> float:
    """The largest 1-2-5 x 10^k metres not over ``max_m``."""
    if not max_m > 0:
        return 0.0
    k = math.floor(math.log10(max_m))
    for m in (5, 2, 1):
        if m * 10**k <= max_m:
            return float(m * 10**k)
    return float(10**k)  # pragma: no cover


def clock(frame: int, fps: float) -> str:
    """``mm:ss`` (``h:mm:ss`` past an hour) of ``frame`` at ``fps``, from frame 0."""
    t = math.floor(frame / fps + 1e-9)
    h, rest = divmod(t, 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60:02d}:{rest % 60:02d}"


def _draw_scale_bar(dr: Any, size: tuple[int, int], m_per_px: float, font: Any) -> None:
    """A scale bar (1-2-5 metres, at most a quarter of the width) at the bottom left."""
    w, h = size
    metres = _bar_metres(0.25 * w * m_per_px)
    if metres <= 0:
        return
    length = metres / m_per_px
    pad = max(4, font.size // 2) if hasattr(font, "size") else 6
    label = f"{metres:g} m"
    tw = dr.textlength(label, font=font)
    x0, y1 = pad, h - pad
    thick = max(2, round(pad / 2))
    top = y1 - thick - pad - (font.size if hasattr(font, "size") else 11)
    dr.rectangle([x0 - pad / 2, top - pad / 2, x0 + max(length, tw) + pad / 2, y1 + pad / 2 - 1], fill=_PAPER)
    dr.rectangle([x0, y1 - thick, x0 + length, y1], fill=_INK)
    dr.text((x0, top), label, fill=_INK, font=font)


def _draw_legend(dr: Any, size: tuple[int, int], types: list[int], font: Any) -> None:
    """A legend of ``types`` (disc + name) at the bottom right."""
    if not types:
        return
    w, h = size
    fs = font.size if hasattr(font, "size") else 11
    pad, line = max(4, fs // 2), round(fs * 1.3)
    tw = max(dr.textlength(TYPE_NAMES.get(t, f"type {t}"), font=font) for t in types)
    bw, bh = tw + fs + 3 * pad, line * len(types) + pad
    x0, y0 = w - bw - pad, h - bh - pad
    dr.rectangle([x0, y0, x0 + bw, y0 + bh], fill=_PAPER)
    for i, t in enumerate(types):
        cy = y0 + pad / 2 + line * i + line / 2
        r = fs / 2.6
        dr.ellipse([x0 + pad, cy - r, x0 + pad + 2 * r, cy + r], fill=(*TYPE_COLOURS.get(t, (0, 0, 0)), 255),
                   outline=(30, 30, 30, 255))
        dr.text((x0 + 2 * pad + fs, cy), TYPE_NAMES.get(t, f"type {t}"), fill=_INK, font=font, anchor="lm")


def _draw_clock(dr: Any, size: tuple[int, int], text: str, font: Any) -> None:
    w, _ = size
    fs = font.size if hasattr(font, "size") else 11
    pad = max(4, fs // 2)
    tw = dr.textlength(text, font=font)
    dr.rectangle([w - tw - 2 * pad - pad, pad / 2, w - pad, pad / 2 + fs + pad], fill=_PAPER)
    dr.text((w - tw - 2 * pad, pad), text, fill=_INK, font=font)
