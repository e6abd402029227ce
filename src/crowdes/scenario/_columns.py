"""Column parsing of :meth:`crowdes.scenario.CrowdScenario.from_arrays`: shapes, types, values."""

from __future__ import annotations

from typing import Any

import numpy as np

from crowdes.errors import DataFormatError, ScenarioError
from crowdes.params import AgentType

__all__ = ["first_nonnumeric", "gather_columns", "parse_columns"]

def gather_columns(agent_id: Any, frame: Any, x: Any, y: Any, agent_type: Any) -> dict[str, np.ndarray[Any, Any]]:
    """The raw (R,) columns of :meth:`CrowdScenario.from_arrays`, checked for shape (agent_type broadcast)."""
    cols = {"agent_id": agent_id, "frame": frame, "x": x, "y": y}
    arrays: dict[str, np.ndarray[Any, Any]] = {}
    n = None
    for name, values in cols.items():
        arr = np.asarray(values)
        if arr.ndim != 1:
            arr = arr.reshape(-1) if arr.ndim == 0 else arr
            if arr.ndim != 1:
                raise ScenarioError(f"column {name!r} must be 1-D, got shape {arr.shape}")
        if n is None:
            n = arr.shape[0]
        elif arr.shape[0] != n:
            raise ScenarioError(
                f"column {name!r} has {arr.shape[0]} rows, expected {n} (like 'agent_id')"
            )
        arrays[name] = arr
    assert n is not None
    if agent_type is None:
        types = np.zeros(n, dtype=np.int64)
    else:
        types_arr = np.asarray(agent_type)
        types = np.broadcast_to(types_arr, (n,)) if types_arr.ndim == 0 else types_arr
        if types.shape != (n,):
            raise ScenarioError(f"column 'agent_type' has {types.shape[0]} rows, expected {n}")
    arrays["agent_type"] = np.asarray(types)
    return arrays


def parse_columns(arrays: dict[str, np.ndarray[Any, Any]], source: str | None) -> dict[str, np.ndarray[Any, Any]]:
    """Typed columns (x, y float64; agent_id, frame, agent_type int64), each value checked.

    Raises:
        DataFormatError: naming the row (or the file's line), column and value.
    """
    line_of = (lambda i: i + 2) if source is not None else (lambda i: None)

    def bad(name: str, i: int, why: str) -> DataFormatError:
        v = arrays[name][i]
        if source is None:
            return DataFormatError(f"row {i}: {why}", column=name, value=v)
        return DataFormatError(why, path=source, line=line_of(i), column=name, value=v)

    out: dict[str, np.ndarray[Any, Any]] = {}
    for name in ("x", "y"):
        try:
            col = arrays[name].astype(np.float64)
        except (TypeError, ValueError):
            i = first_nonnumeric(arrays[name])
            raise bad(name, i, "not a number") from None
        badf = np.flatnonzero(~np.isfinite(col))
        if badf.size:
            raise bad(name, int(badf[0]), "NaN or infinite coordinate")
        out[name] = col
    for name, what in (("agent_id", "agent id"), ("frame", "frame index"), ("agent_type", "agent type")):
        try:
            col = arrays[name].astype(np.float64)
        except (TypeError, ValueError):
            i = first_nonnumeric(arrays[name])
            raise bad(name, i, f"{what} is not a number") from None
        badf = np.flatnonzero(~np.isfinite(col))
        if badf.size:
            raise bad(name, int(badf[0]), f"{what} is NaN or infinite")
        nonint = np.flatnonzero(col != np.round(col))
        if nonint.size:
            raise bad(name, int(nonint[0]), f"{what} must be an integer")
        out[name] = col.astype(np.int64)
    neg = np.flatnonzero(out["frame"] < 0)
    if neg.size:
        raise bad("frame", int(neg[0]), "frame index must be >= 0")
    valid_types = np.isin(out["agent_type"], [t.value for t in AgentType])
    if not valid_types.all():
        i = int(np.flatnonzero(~valid_types)[0])
        raise bad("agent_type", i, "agent type must be 0 (pedestrian), 1 (rider) or 2 (vehicle)")
    return out


def first_nonnumeric(values: np.ndarray[Any, Any]) -> int:
    """Index of the first value ``float()`` cannot read (0 if none)."""
    for i, v in enumerate(values.tolist()):
        try:
            float(v)
        except (TypeError, ValueError):
            return i
    return 0
