"""Column parsing of :meth:`crowdes.scenario.CrowdScenario.from_arrays`: shapes, types, values."""

from __future__ import annotations

from typing import Any

import numpy as np

from crowdes.errors import DataFormatError, ScenarioError
from crowdes.params import AgentType

__all__ = ["as_column", "check_fps", "first_nonnumeric", "gather_columns", "parse_columns"]


def as_column(values: Any, name: str) -> np.ndarray[Any, Any]:
    """``np.asarray(values)``, a ScenarioError naming the column when numpy cannot read it (ragged...)."""
    try:
        return np.asarray(values)
    except (ValueError, TypeError, OverflowError) as exc:
        raise ScenarioError(f"column {name!r} cannot be read as a 1-D array of values: {exc}") from None


def check_fps(fps: Any, what: str = "fps") -> float:
    """``fps`` as a positive finite float (numpy scalars accepted); ScenarioError otherwise."""
    if isinstance(fps, (bool, np.bool_)) or not isinstance(fps, (int, float, np.integer, np.floating)):
        raise ScenarioError(f"{what} must be a positive number of frames per second, got {fps!r} "
                            f"({type(fps).__name__})")
    f = float(fps)
    if not (np.isfinite(f) and f > 0):
        raise ScenarioError(f"{what} must be a positive number of frames per second, got {fps!r}")
    return f


def gather_columns(agent_id: Any, frame: Any, x: Any, y: Any, agent_type: Any) -> dict[str, np.ndarray[Any, Any]]:
    """The raw (R,) columns of :meth:`CrowdScenario.from_arrays`, checked for shape (agent_type broadcast)."""
    cols = {"agent_id": agent_id, "frame": frame, "x": x, "y": y}
    arrays: dict[str, np.ndarray[Any, Any]] = {}
    n = None
    for name, values in cols.items():
        arr = as_column(values, name)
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
        types_arr = as_column(agent_type, "agent_type")
        types = np.broadcast_to(types_arr, (n,)) if types_arr.ndim == 0 else types_arr
        if types.shape != (n,):
            raise ScenarioError(f"column 'agent_type' has {types.shape[0]} rows, expected {n}")
    arrays["agent_type"] = np.asarray(types)
    return arrays


_INT64_MAX = 2**63 - 1


def _float_column(values: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    """float64 of a numeric/str column; ValueError on a boolean column or an unreadable value."""
    if values.dtype == np.bool_:
        raise ValueError("boolean column")
    return values.astype(np.float64)


def _exact_int(v: Any) -> int | None:
    """An integral value as a Python int (exactly, any size), None if not integral or not a number."""
    if isinstance(v, (bool, np.bool_)):
        return None
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, str):
        try:
            return int(v.strip())
        except ValueError:
            pass
    try:
        f = float(v)
    except (TypeError, ValueError, OverflowError):
        return None
    return int(f) if np.isfinite(f) and f == round(f) else None


def _why_not_int(v: Any, what: str) -> str:
    if isinstance(v, (bool, np.bool_)):
        return f"{what} is not a number (a boolean)"
    try:
        f = float(v)
    except (TypeError, ValueError, OverflowError):
        return f"{what} is not a number"
    return f"{what} is NaN or infinite" if not np.isfinite(f) else f"{what} must be an integer"


def _int_column(values: np.ndarray[Any, Any], what: str) -> tuple[np.ndarray[Any, Any] | None, int, str]:
    """(int64 column, -1, "") or (None, first bad row, why): integral values within int64, read exactly."""
    if values.dtype.kind in "iu" and (values.dtype.kind == "i" or values.size == 0 or values.max() <= _INT64_MAX):
        return values.astype(np.int64), -1, ""
    if values.dtype.kind == "f":
        col = values.astype(np.float64)
        ok = np.isfinite(col) & (col == np.round(col)) & (np.abs(col) < 2.0**63)
        if ok.all():
            return col.astype(np.int64), -1, ""
        values = values.astype(object)
    if values.dtype.kind in "US":
        try:  # fast path: plain integers in range
            return values.astype(np.int64), -1, ""
        except (ValueError, OverflowError, TypeError):
            pass
    out = np.empty(values.shape[0], dtype=np.int64)
    for i, v in enumerate(values.tolist()):
        n = _exact_int(v)
        if n is None:
            return None, i, _why_not_int(v, what)
        if not -_INT64_MAX - 1 <= n <= _INT64_MAX:
            return None, i, f"{what} {n} is outside the 64-bit integer range"
        out[i] = n
    return out, -1, ""


def parse_columns(arrays: dict[str, np.ndarray[Any, Any]], source: str | None) -> dict[str, np.ndarray[Any, Any]]:
    """Typed columns (x, y float64; agent_id, frame, agent_type int64), each value checked.

    Integer columns are read exactly (no float round trip), within the 64-bit range;
    coordinates are finite and within ``crowdes.params.MAX_COORDINATE``.

    Raises:
        DataFormatError: naming the row (or the file's line), column and value.
    """
    from crowdes.params import MAX_COORDINATE  # read at call time (users may raise it)

    line_of = (lambda i: i + 2) if source is not None else (lambda i: None)

    def bad(name: str, i: int, why: str) -> DataFormatError:
        v = arrays[name][i]
        if source is None:
            return DataFormatError(f"row {i}: {why}", column=name, value=v)
        return DataFormatError(why, path=source, line=line_of(i), column=name, value=v)

    out: dict[str, np.ndarray[Any, Any]] = {}
    for name in ("x", "y"):
        try:
            col = _float_column(arrays[name])
        except (TypeError, ValueError, OverflowError):
            i = first_nonnumeric(arrays[name])
            raise bad(name, i, "not a number") from None
        badf = np.flatnonzero(~np.isfinite(col))
        if badf.size:
            raise bad(name, int(badf[0]), "NaN or infinite coordinate")
        far = np.flatnonzero(np.abs(col) > MAX_COORDINATE)
        if far.size:
            raise bad(name, int(far[0]), f"coordinate beyond +-{MAX_COORDINATE:g} "
                      "(crowdes.params.MAX_COORDINATE)")
        out[name] = col
    for name, what in (("agent_id", "agent id"), ("frame", "frame index"), ("agent_type", "agent type")):
        icol, i, why = _int_column(arrays[name], what)
        if icol is None:
            raise bad(name, i, why)
        out[name] = icol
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
        if isinstance(v, (bool, np.bool_)):
            return i
        try:
            float(v)
        except (TypeError, ValueError, OverflowError):
            return i
    return 0
