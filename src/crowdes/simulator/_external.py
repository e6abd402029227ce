"""Argument checks of the external agents (a robot, players) placed in a rollout."""

from __future__ import annotations

from typing import Any

import numpy as np

from crowdes.errors import ValidationError

__all__ = ["MAX_EXTERNAL", "MAX_EXTERNAL_SPEED", "external_arrays"]


MAX_EXTERNAL = 10_000
"""Most external agents one :meth:`~crowdes.simulator.SimulationState.set_external` call may place."""
MAX_EXTERNAL_SPEED = 100.0
"""Fastest external agent (m/s): a car on a campus is ~15 m/s; faster is a unit error."""


def _xy_array(value: Any, name: str) -> np.ndarray[Any, Any]:
    """A finite (M, 2) float64 array from ``value`` (``name`` in the errors)."""
    if value is None or isinstance(value, (str, bytes, dict)):
        raise ValidationError(f"external {name} must be an (M, 2) array of numbers, got {type(value).__name__}")
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise ValidationError(f"external {name} must be numeric (M, 2) arrays in m, m/s "
                              f"(ragged or non-numeric rows), got {value!r:.60}") from None
    if a.size == 0:
        return np.zeros((0, 2))
    if a.ndim != 2 or a.shape[1] != 2:
        unit = "m/s" if name == "velocities" else "m"
        raise ValidationError(f"external {name} must be an (M, 2) array in {unit}, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValidationError(f"external {name} must be finite (M, 2) arrays in m, m/s: "
                              f"{int((~np.isfinite(a)).any(axis=1).sum())} rows hold NaN or inf")
    return a


def external_arrays(positions: Any, velocities: Any) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]]:
    """Validated (M, 2) positions and velocities of :meth:`~crowdes.simulator.SimulationState.set_external`."""
    p = _xy_array(positions, "positions")
    if p.shape[0] > MAX_EXTERNAL:
        raise ValidationError(f"external positions: {p.shape[0]} agents, over the limit of {MAX_EXTERNAL}")
    v = np.zeros_like(p) if velocities is None else _xy_array(velocities, "velocities")
    if v.shape != p.shape:
        raise ValidationError(
            f"external positions {p.shape} and velocities {v.shape} must be finite (M, 2) arrays in m, m/s"
        )
    speed = np.linalg.norm(v, axis=1)
    if (speed > MAX_EXTERNAL_SPEED).any():
        raise ValidationError(f"external velocities: {speed.max():.4g} m/s is over the limit of "
                              f"{MAX_EXTERNAL_SPEED:g} m/s")
    return p, v
