"""The documented limits on sizes a user controls, and the checks made before work is allocated.

Layer 0 (stdlib and numpy only). Every size a user controls (frames compared,
resampled rows, image pixels, render frames and scale, population, scene
sides) is checked here against what it will cost *before* the arrays are
made, so an absurd value is one :class:`LimitError` naming the value and the
limit (one ``crowdes: error:`` line, exit code 2, at once) rather than a
``MemoryError``, a kill or a hang.

Limits with an override (a big job can be legitimate), each also read from its
environment variable (see docs/pipeline.md, "Limits"):

=========================  ====================  =====================================
limit                      default               override
=========================  ====================  =====================================
memory of one job          4 GB                  ``--max-memory GB`` / ``CROWDES_MAX_MEMORY``
pixels of an input image   100,000,000           ``CROWDES_MAX_IMAGE_PIXELS``
frames of one render       100,000               ``CROWDES_MAX_RENDER_FRAMES``
pixels of a render frame   16,777,216            ``CROWDES_MAX_RENDER_PIXELS``
CLI ``--population``       1,000 agents          ``CROWDES_MAX_POPULATION``
scene width / height       100,000 px            ``CROWDES_MAX_SCENE_SIDE``
=========================  ====================  =====================================

Physical ranges (no override; values outside are not a crowd): meters per
pixel :data:`METERS_PER_PIXEL_RANGE`, frame rates :data:`FPS_RANGE`,
``min_distance`` up to :data:`MAX_MIN_DISTANCE_M`, track coordinates within
:data:`MAX_COORDINATE_M` of the origin.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Any

import numpy as np

from crowdes.errors import ValidationError

__all__ = [
    "FPS_RANGE",
    "LIMITS",
    "MAX_COORDINATE_M",
    "MAX_MIN_DISTANCE_M",
    "METERS_PER_PIXEL_RANGE",
    "LimitError",
    "as_int",
    "as_number",
    "check_cells",
    "check_count",
    "check_memory",
    "check_range",
    "limit",
    "max_memory_bytes",
    "memory_limit",
]


class LimitError(ValidationError):
    """A requested size is over a documented limit (the message names the value, the limit and its override)."""


#: name -> (default, environment variable, unit); read through :func:`limit`.
LIMITS: dict[str, tuple[float, str, str]] = {
    "max_memory_gb": (4.0, "CROWDES_MAX_MEMORY", "GB"),
    "max_image_pixels": (100_000_000, "CROWDES_MAX_IMAGE_PIXELS", "pixels"),
    "max_render_frames": (100_000, "CROWDES_MAX_RENDER_FRAMES", "frames"),
    "max_render_pixels": (16_777_216, "CROWDES_MAX_RENDER_PIXELS", "pixels per frame"),
    "max_population": (1_000, "CROWDES_MAX_POPULATION", "agents"),
    "max_scene_side": (100_000, "CROWDES_MAX_SCENE_SIDE", "pixels"),
}

METERS_PER_PIXEL_RANGE = (0.001, 100.0)
"""Accepted scale of an uncalibrated map, metres per pixel (inclusive)."""

FPS_RANGE = (0.001, 10_000.0)
"""Accepted frame rates, frames per second (inclusive)."""

MAX_MIN_DISTANCE_M = 2.0
"""Largest ``min_distance`` (m) the generator can honour (a pedestrian's personal space is ~0.5 m)."""

MAX_COORDINATE_M = 1e7
"""Largest |coordinate| (m, world) of a track the metrics accept (the Earth's radius is 6.4e6 m)."""

_MEMORY_OVERRIDE: ContextVar[float | None] = ContextVar("crowdes_max_memory_gb", default=None)


def limit(name: str) -> float:
    """The current value of limit ``name`` (a key of :data:`LIMITS`): its environment variable, else the default.

    Raises:
        ValidationError: the environment variable is not a positive number.
    """
    default, env, _ = LIMITS[name]
    if name == "max_memory_gb":
        over = _MEMORY_OVERRIDE.get()
        if over is not None:
            return over
    text = os.environ.get(env)
    if text is None or not text.strip():
        return float(default)
    try:
        value = float(text)
    except ValueError:
        raise ValidationError(f"{env}={text!r}: expected a positive number") from None
    if not (math.isfinite(value) and value > 0):
        raise ValidationError(f"{env}={text!r}: expected a positive number")
    return value


def max_memory_bytes() -> int:
    """The memory budget of one job in bytes (``--max-memory`` / ``CROWDES_MAX_MEMORY``, default 4 GB)."""
    return int(limit("max_memory_gb") * 1e9)


@contextmanager
def memory_limit(gb: float | None) -> Iterator[None]:
    """Within the block, the memory budget is ``gb`` gigabytes (``None``: unchanged).

    Raises:
        ValidationError: ``gb`` is not a positive finite number.
    """
    if gb is None:
        yield
        return
    value = as_number(gb, "--max-memory")
    if not value > 0:
        raise ValidationError(f"--max-memory must be a positive number of GB, got {gb!r}")
    token = _MEMORY_OVERRIDE.set(value)
    try:
        yield
    finally:
        _MEMORY_OVERRIDE.reset(token)


def _fmt_bytes(n: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} B"


def check_memory(n_bytes: float, what: str) -> None:
    """Raise if ``what`` would take more than the memory budget.

    Args:
        n_bytes: Estimated peak bytes of the work.
        what: What is being made, with its size (named in the message).

    Raises:
        LimitError: over the budget (names ``what``, the estimate and the limit).
    """
    budget = max_memory_bytes()
    if not n_bytes <= budget:  # NaN too
        raise LimitError(
            f"{what} needs about {_fmt_bytes(float(n_bytes))}, over the memory limit {_fmt_bytes(budget)} "
            "(raise it with --max-memory GB or CROWDES_MAX_MEMORY)"
        )


def check_cells(n: float, what: str, *, bytes_per_cell: float = 8.0) -> None:
    """:func:`check_memory` for ``n`` cells of ``bytes_per_cell`` bytes each (names ``n`` in the message)."""
    check_memory(float(n) * bytes_per_cell, f"{what} ({float(n):.4g} cells)")


def check_count(n: float, name: str, what: str) -> None:
    """Raise if ``n`` is over the limit ``name`` of :data:`LIMITS`.

    Raises:
        LimitError: naming ``what``, ``n``, the limit and its environment variable.
    """
    top = limit(name)
    if not n <= top:
        _, env, unit = LIMITS[name]
        raise LimitError(f"{what} is {_fmt_count(n)} {unit}, over the limit of {_fmt_count(top)} {unit} "
                         f"(raise it with {env})")


def _fmt_count(n: float) -> str:
    return f"{int(n):,}" if float(n).is_integer() and abs(n) < 1e18 else f"{n:.4g}"


def as_number(value: Any, name: str) -> float:
    """``value`` as a finite float: ints, floats and numpy scalars are numbers; bools and strings are not.

    Raises:
        ValidationError: not a real number, or NaN / infinite (names ``name`` and the value).
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, np.integer, np.floating)):
        raise ValidationError(f"{name} must be a number, got {_short(value)} ({type(value).__name__})")
    out = float(value)
    if not math.isfinite(out):
        raise ValidationError(f"{name} must be a finite number, got {_short(value)}")
    return out


def as_int(value: Any, name: str) -> int:
    """``value`` as an int: ints, numpy integers and integral floats; not bools, strings or 2.5.

    Raises:
        ValidationError: naming ``name`` and the value.
    """
    if isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)):
        return int(value)
    v = as_number(value, name)
    if v != int(v):
        raise ValidationError(f"{name} must be a whole number, got {_short(value)}")
    return int(v)


def check_range(value: Any, name: str, lo: float | None, hi: float | None, *, unit: str = "",
                lo_open: bool = False) -> float:
    """``value`` as a finite float within ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``; ``None`` = unbounded).

    Raises:
        ValidationError: not a number or out of range (names ``name``, the value and the range).
    """
    v = as_number(value, name)
    low_ok = lo is None or (v > lo if lo_open else v >= lo)
    if not (low_ok and (hi is None or v <= hi)):
        left = "(" if lo_open else "["
        rng = f"{left}{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}]"
        raise ValidationError(f"{name} must be in {rng}{' ' + unit if unit else ''}, got {_short(value)}")
    return v


def _short(value: Any, n: int = 60) -> str:
    text = repr(value.item() if isinstance(value, np.generic) else value)
    return text if len(text) <= n else text[: n - 3] + "..."
