"""The arguments of ``Emitter.emit`` normalised: the window, the sampling options (and their old
keywords), the current crowd (and its old ``current_goals`` / ``current_paces`` keywords)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from crowdes.emitter._config import SamplingOptions
from crowdes.emitter._crowd import CurrentCrowd
from crowdes.errors import ValidationError

__all__ = ["check_window", "current_crowd", "sampling_options"]

_LEGACY_SAMPLING = ("diffusion", "num_inference_steps", "eta")
_LEGACY_CROWD = ("current_goals", "current_paces")


def check_window(window_start: Any, window_frames: Any, default: int) -> int:
    """The window's length in frames (``default`` for None), after checking both window arguments."""
    w = default if window_frames is None else window_frames
    if isinstance(w, bool) or int(w) != w or int(w) < 1:
        raise ValidationError(f"window_frames must be a positive integer, got {window_frames!r}")
    if isinstance(window_start, bool) or int(window_start) != window_start or window_start < 0:
        raise ValidationError(f"window_start must be an integer frame >= 0, got {window_start!r}")
    return int(w)


def sampling_options(sampling: SamplingOptions | None, legacy: dict[str, Any]) -> SamplingOptions:
    """The call's :class:`SamplingOptions` from ``sampling=`` or the old keywords (checks ``controls``)."""
    unknown = sorted(set(legacy) - {*_LEGACY_SAMPLING, *_LEGACY_CROWD, "controls"})
    if unknown:
        raise TypeError(f"Emitter.emit() got an unexpected keyword argument {unknown[0]!r}")
    if legacy.get("controls") is not None:
        raise ValidationError("Emitter.emit: controls are not supported; pass controls=None or leave it out "
                              "(the CrowdES facade applies Controls)")
    knobs: Mapping[str, Any] = {k: legacy[k] for k in _LEGACY_SAMPLING if k in legacy}
    if not knobs:
        return SamplingOptions() if sampling is None else sampling
    if sampling is not None:
        raise ValidationError(f"Emitter.emit: pass sampling= or the keywords {sorted(knobs)}, not both")
    return SamplingOptions(**knobs)


def current_crowd(crowd: Any, legacy: dict[str, Any]) -> CurrentCrowd:
    """``crowd`` as a :class:`CurrentCrowd` (positions plus the old ``current_goals`` / ``current_paces``)."""
    goals, paces = legacy.get("current_goals"), legacy.get("current_paces")
    if isinstance(crowd, CurrentCrowd):
        if goals is not None or paces is not None:
            raise ValidationError("Emitter.emit: with a CurrentCrowd give its goals and paces, "
                                  "not current_goals / current_paces")
        return crowd
    return CurrentCrowd(crowd, goals, paces)
